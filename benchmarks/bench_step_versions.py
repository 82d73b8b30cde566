"""Two versions of the whole flight's step (kickopt/_integrate.py, RK4.world_step) side by
side in the sweep's second pass (kickopt._lanes.integrate_whole_queue, 256 lanes,
``candidates_only=True`` as kickopt sweep runs it): every WholeEnds field compared bit for
bit, and CPU time per flight, both programs compiled in one process and timed interleaved
(the machine's load moves them alike).

    git show main:kickopt/_integrate.py > /tmp/integrate_main.py
    .venv/bin/python benchmarks/bench_step_versions.py --old /tmp/integrate_main.py

The flights are the first ``--flights`` corner kicks of bench_sweep.py's spread, whole, at
each step of ``--steps`` (ms); one XLA device.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1 "
                                   "--xla_cpu_use_fusion_emitters=false")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_sweep import corner_sweep, load  # noqa: E402

import kickopt as ko  # noqa: E402
from kickopt import _integrate  # noqa: E402
from kickopt._flight import world_for  # noqa: E402
from kickopt._kick import launch_state  # noqa: E402
from kickopt._lanes import WholeEnds, integrate_whole_queue  # noqa: E402
from kickopt._parameters import apply  # noqa: E402
from kickopt._sweep import WHOLE_LANES  # noqa: E402


def integrate_module(path: str):
    """The integrators of another version, imported as a module of the kickopt package
    (its relative imports resolve to this checkout's other modules)."""
    spec = importlib.util.spec_from_file_location("kickopt._integrate_other", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


def whole_pass(module, step_s: float, flights: int):
    """The second pass over ``flights`` corner kicks with ``module``'s RK4, compiled."""
    scenario, sampler, kick = corner_sweep()
    model = ko.default_model(scenario)
    kick = ko.Kick(*(jnp.asarray(v, dtype=float) for v in kick))
    integrator = module.RK4(step_s=step_s, t_max_s=5.0)
    world = world_for(scenario, model, integrator.max_contacts)
    events = module.Events(planes=scenario.planes, ground_z_m=scenario.ball_radius_m,
                           world=world)

    def run(indices):
        values = jax.vmap(sampler)(indices)
        y0 = jax.vmap(lambda v: launch_state(apply(kick, model, sampler.names, v)[0],
                                             scenario.ball_position_m))(values)

        def step_for(v):
            return integrator.world_step(apply(kick, model, sampler.names, v)[1], events,
                                         y0.dtype, candidates_only=True)

        return integrate_whole_queue(step_for, y0, indices.shape[0], events, integrator,
                                     WHOLE_LANES, values)

    indices = jnp.arange(flights)
    return jax.jit(run).lower(indices).compile(), indices


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="another version's _integrate.py")
    parser.add_argument("--flights", type=int, default=8192)
    parser.add_argument("--steps", default="182,50", help="RK4 steps, ms")
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    versions = {"old": integrate_module(args.old), "this checkout": _integrate}
    for step_ms in map(float, args.steps.split(",")):
        programs = {}
        for name, module in versions.items():
            t = time.perf_counter()
            programs[name] = whole_pass(module, step_ms / 1000.0, args.flights)
            print(f"{name} at {step_ms:g} ms: compiled in {time.perf_counter() - t:.1f} s",
                  flush=True)
        outs = {name: jax.block_until_ready(f(i)) for name, (f, i) in programs.items()}
        a, b = outs["old"], outs["this checkout"]
        differ = [field for field in WholeEnds._fields if not np.array_equal(
            np.asarray(getattr(a, field)), np.asarray(getattr(b, field)), equal_nan=True)]
        print(f"{args.flights:,} whole corner flights at {step_ms:g} ms: "
              f"{float(np.mean(a.iterations)):.2f} iterations a flight; every WholeEnds field "
              + ("bit-identical" if not differ else f"DIFFERS: {', '.join(differ)}"))
        times = {name: [] for name in programs}
        for _ in range(args.repeat):
            for name, (f, i) in programs.items():
                c = time.process_time()
                jax.block_until_ready(f(i))
                times[name].append(time.process_time() - c)
        print(f"== {step_ms:g} ms, medians of {args.repeat} interleaved runs ({load()}) ==")
        for name, runs in times.items():
            cpu = statistics.median(runs)
            print(f"{name}: {cpu / args.flights * 1e6:.2f} us of CPU a flight (runs "
                  f"{', '.join(f'{x:.3f}' for x in runs)} s)")
    print(f"({load()} at the end)")


if __name__ == "__main__":
    main()
