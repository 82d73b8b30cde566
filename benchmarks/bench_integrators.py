"""Integrator speed and accuracy: kickopt RK4 / diffrax against a scipy solve_ivp loop.

Prints compile time and per-trajectory latency for both integrators; then, for a batch of
kicks, trajectories per second at <= 1 mm error at the goal plane (error measured on a
random subset against scipy DOP853 at rtol 1e-12), against a scipy ``solve_ivp`` loop (numpy
vector field, goal-plane event) at the loosest tolerance that still gives 1 mm, and the ratio.

    .venv/bin/python benchmarks/bench_integrators.py [--batch 100000] [--check 100]
    .venv/bin/python benchmarks/bench_integrators.py --contacts [--batch 20000]

The single-trajectory figures are ``simulate``'s program (the whole flight, compiled with
the single-flight options); the batch figures are contact-free flights (``simulate_batch(...,
whole_flight=False)``: to the first ground contact, as the peer stops at the goal plane).
``--contacts`` prints the cost of the whole flight (bounces, the frame, the net, the wall:
what ``simulate`` and ``simulate_batch`` integrate by default) against the contact-free
flight: compile time of one flight, and batch throughput on the same kicks, step and
``t_max``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

# One XLA host device per core, so that simulate_batch shards the batch over both cores.
os.environ.setdefault(
    "XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}"
)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import kickopt as ko  # noqa: E402
from kickopt._flight import SINGLE_FLIGHT_COMPILER_OPTIONS, simulate_unjitted  # noqa: E402

SPOT = (-5.0, -22.0)


def random_kicks(n: int, seed: int = 0) -> ko.Kick:
    rng = np.random.default_rng(seed)
    return ko.Kick(
        jnp.asarray(rng.uniform(22.0, 34.0, n)),
        jnp.deg2rad(jnp.asarray(rng.uniform(8.0, 22.0, n))),
        jnp.deg2rad(jnp.asarray(rng.uniform(-15.0, 15.0, n))),
        2 * jnp.pi * jnp.asarray(rng.uniform(-10.0, 10.0, n)),
        2 * jnp.pi * jnp.asarray(rng.uniform(-3.0, 3.0, n)),
        jnp.zeros(n),
    )


def numpy_aero(model: ko.Aero):
    """The aero vector field in plain numpy, as a scipy user would write it."""
    r, k = float(model.radius_m), float(model.drag_factor_per_m)
    g, tau = float(model.gravity_mps2), float(model.spin_decay_s)

    def field(t, y):
        v, w = y[3:6], y[6:9]
        speed = math.sqrt(v @ v)
        vh = v / speed
        wp = w - (w @ vh) * vh
        wn = math.sqrt(wp @ wp + 1e-18)
        s = r * wn / speed
        cd0 = 0.155 + 0.346 / (1.0 + math.exp((speed - 12.19) / 1.309))
        cds = 0.4127 * max(s, 1e-3) ** 0.3056
        wgt = 1 / (1 + math.exp(-(s - 0.05) / 0.01)) / (1 + math.exp(-(speed - 12.19) / 0.5))
        cd = cd0 + wgt * (cds - cd0)
        cl = 0.375 * s / (0.102 + s)
        a = -k * cd * speed * v + k * cl * speed * np.cross(wp / wn, v)
        a[2] -= g
        return np.concatenate([v, a, -w / tau])

    return field


def scipy_crossings(field, y0s, rtol, method="RK45"):
    def plane(t, y):
        return y[1]

    plane.terminal, plane.direction = True, 1.0
    out = np.full((len(y0s), 3), np.nan)
    for i, y0 in enumerate(y0s):
        sol = solve_ivp(field, (0.0, 5.0), y0, method=method, rtol=rtol, atol=rtol * 1e-3,
                        events=plane)
        if sol.t_events[0].size:
            out[i] = sol.y_events[0][0][:3]
    return out


def median_time(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def contacts(args) -> None:
    from kickopt._config import FAST_COMPILE_FLAGS
    from kickopt._flight import SINGLE_FLIGHT_COMPILER_OPTIONS, simulate_unjitted

    scenario = ko.spot("football", SPOT)
    model = ko.default_model(scenario)
    kicks = random_kicks(args.batch)
    one = jax.tree.map(lambda a: a[0], kicks)
    print(f"XLA_FLAGS: {os.environ.get('XLA_FLAGS')} (the CLI adds {FAST_COMPILE_FLAGS})")
    print("\n== compile time of one flight, RK4 10 ms (median of 3 fresh compiles) ==")
    for whole in (True, False):
        for options, label in ((None, "full optimisation"),
                               (SINGLE_FLIGHT_COMPILER_OPTIONS, "single-flight options")):
            times = []
            for _ in range(3):
                jitted = jax.jit(lambda k, whole=whole: simulate_unjitted(
                    k, scenario, model, ko.RK4(), False, whole).outcome,
                    compiler_options=options)
                t0 = time.perf_counter()
                jitted.lower(one).compile()
                times.append(time.perf_counter() - t0)
            name = "whole flight" if whole else "contact-free"
            print(f"{name:12s} {label:22s}: {statistics.median(times):5.2f} s")
    print(f"\n== throughput, {args.batch} kicks, simulate_batch's chunks of 256 over "
          f"{len(jax.devices())} devices (median of 3) ==")
    n = args.batch // 256 * 256
    sub = jax.tree.map(lambda a: a[:n], kicks)
    for step, t_max in ((0.01, 5.0), (0.05, 3.0)):
        integ = ko.RK4(step_s=step, t_max_s=t_max)
        rates = {}
        for whole in (True, False):
            fn = lambda k, i=integ, w=whole: ko.simulate_batch(  # noqa: E731
                k, scenario, model, i, whole_flight=w)
            jax.block_until_ready(fn(sub))
            rates[whole] = n / median_time(lambda fn=fn, sub=sub: fn(sub), repeats=3)
        print(f"rk4 step {step * 1e3:3.0f} ms t_max {t_max:g} s: whole flight "
              f"{rates[True]:9,.0f}/s, contact-free {rates[False]:9,.0f}/s, ratio "
              f"{rates[False] / rates[True]:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=100_000)
    parser.add_argument("--check", type=int, default=100, help="kicks checked against DOP853")
    parser.add_argument("--scipy-kicks", type=int, default=1000)
    parser.add_argument("--contacts", action="store_true",
                        help="only the cost of contacts (whole flight against plane-only)")
    args = parser.parse_args()
    if args.contacts:
        contacts(args)
        return

    scenario = ko.spot("football", SPOT)
    model = ko.default_model(scenario)
    field = numpy_aero(model)
    kicks = random_kicks(args.batch)
    y0s = np.asarray(jax.vmap(lambda k: ko.launch_state(k, scenario.ball_position_m))(kicks))
    check = slice(0, args.check)
    ref = scipy_crossings(field, y0s[check], 1e-12, method="DOP853")
    crossed = np.isfinite(ref[:, 0])
    print(f"kicks: {args.batch}; {crossed.sum()}/{args.check} of the checked subset cross the "
          "goal plane")

    def batched(integ):
        # Contact-free flights, as the peer integrates them (to the goal plane): the cost of
        # the whole flight is --contacts's.
        return lambda k: ko.simulate_batch(k, scenario, model, integ, whole_flight=False)

    def error_mm(pos):
        return 1e3 * float(np.nanmax(np.linalg.norm(np.asarray(pos)[crossed] - ref[crossed],
                                                    axis=1)))

    print("\n== single trajectory ==")
    one = jax.tree.map(lambda a: a[0], kicks)
    for integ in (ko.RK4(), ko.Diffrax()):
        fn = jax.jit(lambda k, integ=integ: simulate_unjitted(k, scenario, model, integ, False),
                     compiler_options=SINGLE_FLIGHT_COMPILER_OPTIONS)
        t0 = time.perf_counter()
        fn.lower(one).compile()
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(fn(one))
        latency = median_time(lambda fn=fn: fn(one), repeats=20)
        print(f"{integ.name:8s} compile {compile_s:6.2f} s   latency {latency * 1e3:8.3f} ms")

    print("\n== loosest settings with <= 1 mm error at the goal plane ==")
    sub = jax.tree.map(lambda a: a[check], kicks)
    chosen = None
    for step in (0.16, 0.12, 0.1, 0.08, 0.06, 0.04, 0.02, 0.01):
        integ = ko.RK4(step_s=step, t_max_s=3.0)
        err = error_mm(batched(integ)(sub).crossing_position_m)
        print(f"rk4 step {step * 1e3:5.1f} ms: max error {err:9.4f} mm")
        if err <= 1.0:
            chosen = integ
            break
    dchosen = None
    for tol in (1e-4, 1e-5, 1e-6, 1e-7):
        integ = ko.Diffrax(rtol=tol, atol=tol, t_max_s=3.0)
        err = error_mm(batched(integ)(sub).crossing_position_m)
        print(f"diffrax rtol {tol:g}: max error {err:9.4f} mm")
        if err <= 1.0:
            dchosen = integ
            break
    scipy_sub = slice(0, args.scipy_kicks)
    scipy_rtol = None
    for tol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
        pos = scipy_crossings(field, y0s[check], tol)
        err = 1e3 * float(np.nanmax(np.linalg.norm(pos[crossed] - ref[crossed], axis=1)))
        print(f"scipy RK45 rtol {tol:g}: max error {err:9.4f} mm")
        if err <= 1.0:
            scipy_rtol = tol
            break

    print("\n== throughput ==")
    fn = batched(chosen)
    jax.block_until_ready(fn(kicks))
    t_rk4 = median_time(lambda: fn(kicks), repeats=3)
    rate_rk4 = args.batch / t_rk4
    print(f"kickopt rk4 (step {chosen.step_s * 1e3:g} ms, simulate_batch over "
          f"{len(jax.devices())} devices), batch {args.batch}: {t_rk4:.2f} s "
          f"-> {rate_rk4:,.0f} trajectories/s")
    dbatch = min(args.batch, 10_000)
    dkicks = jax.tree.map(lambda a: a[:dbatch], kicks)
    dfn = batched(dchosen)
    jax.block_until_ready(dfn(dkicks))
    t_dfx = median_time(lambda: dfn(dkicks), repeats=3)
    print(f"kickopt diffrax (rtol {dchosen.rtol:g}), batch {dbatch}: {t_dfx:.2f} s -> "
          f"{dbatch / t_dfx:,.0f} trajectories/s")
    t0 = time.perf_counter()
    scipy_crossings(field, y0s[scipy_sub], scipy_rtol)
    t_scipy = time.perf_counter() - t0
    rate_scipy = args.scipy_kicks / t_scipy
    print(f"scipy solve_ivp RK45 loop (rtol {scipy_rtol:g}), {args.scipy_kicks} kicks: "
          f"{t_scipy:.2f} s -> {rate_scipy:,.0f} trajectories/s")
    cores = len(jax.devices())
    print(f"\nratio kickopt rk4 / scipy: {rate_rk4 / rate_scipy:,.0f}x "
          f"({rate_rk4 / rate_scipy / cores:,.0f}x per core; kickopt on {cores} cores, "
          "scipy on one)")
    print(f"ratio kickopt diffrax / scipy: {dbatch / t_dfx / rate_scipy:,.0f}x")


if __name__ == "__main__":
    main()
