"""What each part of the whole flight's step costs in the sweep's lanes: the step
(:meth:`kickopt.RK4.world_step`, ``candidates_only=True``, under ``vmap`` over 256 lanes, as
the second pass runs it) timed in a loop of its own, then again with one part at a time
replaced by a stub of the same shapes that costs next to nothing. A part's cost is what its
stub saves. The stubbed steps compute nonsense (no contact is ever met, say); only their
CPU time is of use.

    .venv/bin/python benchmarks/bench_step_parts.py
    .venv/bin/python benchmarks/bench_step_parts.py --only full,act --repeat 9

The lanes start at the corner kicks of bench_sweep.py's spread (the first ``--lanes`` of its
samples) and take ``--iterations`` steps of 182 ms, a whole flight's worth (18.8 iterations
a flight in the second pass), without refills: the queue's own cost (records, selects,
refills) is the whole pass's iteration (bench_whole_pass.py) less this loop's.
"""

from __future__ import annotations

import argparse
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
from kickopt import _integrate, _world  # noqa: E402
from kickopt._flight import world_for  # noqa: E402
from kickopt._integrate import Events  # noqa: E402
from kickopt._kick import launch_state  # noqa: E402
from kickopt._lanes import _record  # noqa: E402
from kickopt._parameters import apply  # noqa: E402

_REAL = {name: getattr(_integrate, name) for name in (
    "world_field", "act", "piece_values", "piece_probe", "prism_distance", "affine_linear",
    "affine_active", "_interior_max")}
_REAL_GROUND = _world.ground_field


class _Lax:
    """jax.lax as kickopt._integrate sees it while a variant is traced: its scan and
    fori_loop written out (``unroll``), its while_loop replaced."""

    def __init__(self, unroll: bool, while_loop):
        self.unroll, self.replaced = unroll, while_loop

    def __getattr__(self, name):
        return getattr(jax.lax, name)

    def scan(self, *args, **kwargs):
        return jax.lax.scan(*args, unroll=self.unroll, **kwargs)

    def fori_loop(self, *args, **kwargs):
        return jax.lax.fori_loop(*args, unroll=self.unroll, **kwargs)

    def while_loop(self, *args, **kwargs):
        return (self.replaced or jax.lax.while_loop)(*args, **kwargs)


class _Jax:
    def __init__(self, lax):
        self.lax = lax

    def __getattr__(self, name):
        return getattr(jax, name)


def _stub_act(world, planes, d, event, t, y, rate, normal):
    # The shapes of act's outputs, from its inputs (so that nothing upstream is dropped).
    new = y + 1e-9 * (normal[0] + t)
    logged = _world.Logged(acted=jnp.asarray(True), event=event, t=t, state=y, rate=rate,
                           after=new, surface=jnp.asarray(-1), reason=jnp.asarray(-1))
    return new, d._replace(max_y=jnp.maximum(d.max_y, y[1])), logged


def _stub_piece_values(world, points, prisms=None):
    q = prisms.centre.shape[0]
    points = jnp.broadcast_to(points, (q, 3))
    return points[:, 0] - 100.0, points


def _stub_probe(world, p0, p1, prisms=None):
    return jnp.broadcast_to(jnp.clip(p0[0] - p1[0], 0.0, 1.0), prisms.centre.shape[:1])


def _stub_prism_distance(point, centre, basis, half_section, half_length, kind,
                         ellipses=False):
    return point[0] - centre[0], point


def _stub_ground_field(rate, state, mode, direction, *args, **kwargs):
    return rate


def _stub_field(model, world, state, mode, direction):
    # One cheap elementwise map in place of the model and the ground's regimes.
    return state * 1e-3 + direction[0]


def _componentwise_field(model, world, state, mode, direction):
    # Aero.vector_field written on the state's components (the same equations; the
    # 3-element sums and dots rounded in another order: not the same bits).
    dtype = state.dtype
    vx, vy, vz, wx, wy, wz = (state[i] for i in range(3, 9))
    wind = model.wind_mps.astype(dtype)
    ux, uy, uz = vx - wind[0], vy - wind[1], vz - wind[2]
    speed = jnp.sqrt(ux * ux + uy * uy + uz * uz + 1e-18)
    hx, hy, hz = ux / speed, uy / speed, uz / speed
    along = wx * hx + wy * hy + wz * hz
    px, py, pz = wx - along * hx, wy - along * hy, wz - along * hz
    perp = jnp.sqrt(px * px + py * py + pz * pz + 1e-18)
    spin_ratio = model.radius_m * perp / speed
    k = model.drag_factor_per_m
    dk = -k * (model.cd_scale.astype(dtype) * model.drag(speed, spin_ratio)) * speed
    mk = k * (model.cl_scale.astype(dtype) * model.lift(spin_ratio)) * speed
    ax, ay, az = px / perp, py / perp, pz / perp
    rate = jnp.stack([vx, vy, vz, dk * ux + mk * (ay * uz - az * uy),
                      dk * uy + mk * (az * ux - ax * uz),
                      dk * uz + mk * (ax * uy - ay * ux) - model.gravity_mps2,
                      -wx / model.spin_decay_s, -wy / model.spin_decay_s,
                      -wz / model.spin_decay_s])
    return _REAL_GROUND(rate, state, mode, direction, world.ball_radius_m,
                        world.surface.friction, world.surface.rolling_deceleration_mps2,
                        world.gravity_mps2)


STUBS = {
    "full": {},
    "no act": {"act": _stub_act},
    "no solids at 3 points": {"piece_values": _stub_piece_values, "piece_probe": _stub_probe},
    "no solid distance in the root": {"prism_distance": _stub_prism_distance},
    "no ground regimes in the field": {"ground_field": _stub_ground_field},
    "no vector field": {"world_field": _stub_field},
    "componentwise field (other bits)": {"world_field": _componentwise_field},
    # (The step's one while_loop: the candidates' roots; the estimates stay the chords'.)
    "no candidates' refinement": {"while_loop": lambda cond, body, init: init},
    "no interior max": {"_interior_max": lambda c0, c1, c2, c3, upper: c0},
}
STUBS["no act, solids, solid distance, interior max"] = {
    **STUBS["no act"], **STUBS["no solids at 3 points"],
    **STUBS["no solid distance in the root"], **STUBS["no interior max"]}


def program(stubs: dict, integrator, events, model_of, lanes: int, iterations: int,
            candidates_only: bool, record: bool, unroll: bool, args):
    """The loop of ``iterations`` vmapped steps, compiled with ``stubs`` in place (traced
    here, while they are)."""
    for name, real in _REAL.items():
        setattr(_integrate, name, stubs.get(name, real))
    _world.ground_field = stubs.get("ground_field", _REAL_GROUND)
    _integrate.jax = _Jax(_Lax(unroll, stubs.get("while_loop")))
    try:
        def run(y0, data, ends):
            step = jax.vmap(lambda v, c: integrator.world_step(
                model_of(v), events, y0.dtype, candidates_only)(c)[:2])
            num_planes = events.planes.shape[0]
            d0 = jax.vmap(lambda y: _world.initial_discrete(events.world, y, num_planes))(y0)

            def body(_, carry):
                c, acc, ends = carry
                new, logged = step(data, c)
                acc = acc + jnp.sum(jnp.where(logged.acted, logged.t, 0.0))
                if record:
                    ends = _record(ends, logged, num_planes)
                return new, acc, ends

            c = (jnp.zeros(lanes, y0.dtype), y0, d0)
            return jax.lax.fori_loop(0, iterations, body, (c, jnp.zeros((), y0.dtype), ends))

        return jax.jit(run).lower(*args).compile()
    finally:
        for name, real in _REAL.items():
            setattr(_integrate, name, real)
        _world.ground_field = _REAL_GROUND
        _integrate.jax = jax


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, default=256)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--calls", type=int, default=10, help="loop calls a timed run")
    parser.add_argument("--only", default="", help="comma-separated variant names (prefixes)")
    args = parser.parse_args()
    scenario, sampler, kick = corner_sweep()
    model = ko.default_model(scenario)
    integrator = ko.RK4(step_s=0.182, t_max_s=5.0)
    kick = ko.Kick(*(jnp.asarray(v, dtype=float) for v in kick))
    values = jax.vmap(sampler)(jnp.arange(args.lanes))
    world = world_for(scenario, model, integrator.max_contacts)
    events = Events(planes=scenario.planes, ground_z_m=scenario.ball_radius_m, world=world)
    y0 = jax.vmap(lambda v: launch_state(apply(kick, model, sampler.names, v)[0],
                                         scenario.ball_position_m))(values)

    def model_of(v):
        return apply(kick, model, sampler.names, v)[1]

    from kickopt._lanes import WholeEnds
    num_planes = scenario.planes.shape[0]
    n = args.lanes
    ends = WholeEnds(
        t_s=jnp.zeros(n), state=jnp.zeros((n, 9)), decision=jnp.zeros(n, jnp.int32),
        max_y_m=jnp.zeros(n), plane_found=jnp.zeros((n, num_planes), bool),
        plane_t_s=jnp.zeros((n, num_planes)), plane_state=jnp.zeros((n, num_planes, 9)),
        line_x_m=jnp.full(n, jnp.nan), met_wall=jnp.zeros(n, bool),
        met_woodwork=jnp.zeros(n, bool), met_side_netting=jnp.zeros(n, bool),
        wall_point_m=jnp.zeros((n, 3)), iterations=jnp.zeros(n, jnp.int32))

    variants = {name: (stubs, True, False, False) for name, stubs in STUBS.items()}
    variants["all fifteen cubics refined"] = ({}, False, False, False)
    variants["with the queue's records"] = ({}, True, True, False)
    variants["stages' and root's loops unrolled"] = ({}, True, False, True)
    variants["no vector field, loops unrolled"] = (STUBS["no vector field"], True, False, True)
    if args.only:
        wanted = args.only.split(",")
        variants = {k: v for k, v in variants.items() if any(k.startswith(w) for w in wanted)}
    compiled = {}
    for name, (stubs, cand, rec, unroll) in variants.items():
        t = time.perf_counter()
        f = program(stubs, integrator, events, model_of, args.lanes, args.iterations, cand,
                    rec, unroll, (y0, values, ends))
        jax.block_until_ready(f(y0, values, ends))
        compiled[name] = f
        print(f"{name}: compiled in {time.perf_counter() - t:.1f} s", flush=True)
    print(f"== the whole flight's step, {args.lanes} lanes x {args.iterations} iterations of "
          f"182 ms, {args.calls} calls a run, medians of {args.repeat} interleaved runs "
          f"({load()}) ==")
    times = {name: [] for name in compiled}
    walls = {name: [] for name in compiled}
    scale = 1e9 / (args.calls * args.iterations * args.lanes)
    for _ in range(args.repeat):
        for name, f in compiled.items():
            c, w = time.process_time(), time.perf_counter()
            for _ in range(args.calls):
                jax.block_until_ready(f(y0, values, ends))
            times[name].append((time.process_time() - c) * scale)
            walls[name].append((time.perf_counter() - w) * scale)
    full = statistics.median(times["full"]) if "full" in times else np.nan
    for name, runs in times.items():
        ns = statistics.median(runs)
        wall = statistics.median(walls[name])
        print(f"{name:34s} {ns:7.1f} ns of CPU a lane-iteration, {wall:7.1f} wall  "
              f"(saves {full - ns:7.1f}; runs "
              f"{', '.join(f'{x:.0f}' for x in runs)})")
    print(f"({load()} at the end)")


if __name__ == "__main__":
    main()
