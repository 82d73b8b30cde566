"""Two versions of the sweep's queues (kickopt/_lanes.py) side by side: CPU time per kick of
the contact-free pass and per flight of the whole-flight pass, each version's program
compiled in one process and timed interleaved (the machine's load moves them alike), and
whether their outputs are bit-identical.

    git show main:kickopt/_lanes.py > /tmp/lanes_main.py
    .venv/bin/python benchmarks/bench_queue_versions.py --old /tmp/lanes_main.py

The kicks are bench_sweep.py's corner spread at its 182 ms step, on one XLA device: the
contact-free pass over ``--kicks`` of them (as ``kickopt sweep`` runs it, the touch-line
stop included), the whole-flight pass over ``--flights`` of those it hands on.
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

import equinox as eqx  # noqa: E402
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_sweep import corner_sweep, load  # noqa: E402

import kickopt as ko  # noqa: E402
from kickopt import _lanes, _sweep  # noqa: E402
from kickopt._scenario import program_key  # noqa: E402


def lanes_module(path: str):
    """The queues of another version, imported as a module of the kickopt package (its
    relative imports resolve to this checkout's other modules)."""
    spec = importlib.util.spec_from_file_location("kickopt._lanes_other", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def programs(module, integrator, indices, whole_indices, sampler, low):
    """The contact-free and whole-flight programs with ``module``'s queues, compiled."""
    saved = (_sweep.integrate_queue, _sweep.decided_solution, _sweep.integrate_whole_queue)
    _sweep.integrate_queue = module.integrate_queue
    _sweep.decided_solution = module.decided_solution
    _sweep.integrate_whole_queue = module.integrate_whole_queue
    try:
        free = eqx.filter_jit(lambda i, s, k, m, sc: _sweep._evaluate(
            i, s, k, m, sc, integrator, True)[0]).lower(indices, sampler, *low).compile()
        whole = eqx.filter_jit(lambda i, s, k, m, sc: _sweep._whole_evaluate(
            i, s, k, m, sc, integrator)).lower(whole_indices, sampler, *low).compile()
    finally:
        _sweep.integrate_queue, _sweep.decided_solution, _sweep.integrate_whole_queue = saved
    return free, whole


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="the other version's kickopt/_lanes.py")
    parser.add_argument("--kicks", type=int, default=65536)
    parser.add_argument("--flights", type=int, default=8192)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    scenario, sampler, kick = corner_sweep()
    model = ko.default_model(scenario)
    integrator = ko.RK4(step_s=0.182, t_max_s=5.0)
    first = _sweep.sweep(sampler, 2 * args.flights, kick, scenario, model,
                         integrator=integrator)
    whole_indices = jnp.asarray(np.nonzero(first.outputs["whole_flight"])[0][:args.flights])
    indices = jnp.arange(args.kicks)
    kick = ko.Kick(*(jnp.asarray(v, dtype=float) for v in kick))
    low = (_sweep.cast(kick, "float64"), _sweep.cast(model, "float64"),
           _sweep.cast(program_key(scenario), "float64"))
    versions = {"old": lanes_module(args.old), "this checkout": _lanes}
    compiled = {name: programs(m, integrator, indices, whole_indices, sampler, low)
                for name, m in versions.items()}
    print(f"== the queues of two versions: {args.kicks:,} corner kicks contact-free, "
          f"{whole_indices.size:,} whole flights, 182 ms, one device, medians of "
          f"{args.repeat} interleaved runs ({load()}) ==")
    for p, (label, count, unit) in enumerate((("contact-free pass", args.kicks, "kick"),
                                               ("whole-flight pass", whole_indices.size,
                                                "flight"))):
        arguments = (indices if p == 0 else whole_indices, sampler, *low)
        outputs = {n: jax.block_until_ready(c[p](*arguments)) for n, c in compiled.items()}
        times = {n: [] for n in compiled}
        for _ in range(args.repeat):
            for n, c in compiled.items():
                t = time.process_time()
                jax.block_until_ready(c[p](*arguments))
                times[n].append(time.process_time() - t)
        same = all(np.array_equal(np.asarray(outputs["old"][k]),
                                  np.asarray(outputs["this checkout"][k]), equal_nan=True)
                   for k in outputs["old"])
        for n in compiled:
            cpu = statistics.median(times[n])
            print(f"{label}, {n}: {cpu / count * 1e6:.2f} us of CPU a {unit} (runs "
                  f"{', '.join(f'{x:.3f}' for x in times[n])})")
        print(f"{label}: outputs {'bit-identical' if same else 'DIFFER'}")
    print(f"({load()} at the end)")


if __name__ == "__main__":
    main()
