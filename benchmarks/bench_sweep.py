"""Sweeps at scale: throughput against a lean scipy loop, accuracy against DOP853, the share
of the machine's arithmetic peak, memory, float32, devices, batch size, the cost of a
sensitivity Jacobian and the model fit.

    .venv/bin/python benchmarks/bench_sweep.py                 # everything (~10 min here)
    .venv/bin/python benchmarks/bench_sweep.py --only throughput,memory
    .venv/bin/python benchmarks/bench_sweep.py --samples 100000 --quick

Sections (``--only``): throughput, arithmetic, memory, float32, devices, batch, sensitivity,
fit. Figures are medians of ``--repeat`` runs; this machine is shared (2 cores, several
engineers at once), so each section also prints the load average it ran under.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import textwrap
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CORES = os.cpu_count() or 1
# kickopt sweep's own start-up: one XLA host device per core and the fast-compiling emitters.
os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={CORES} "
                                   "--xla_cpu_use_fusion_emitters=false")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import kickopt as ko  # noqa: E402
from kickopt import _sweep  # noqa: E402

# 10^6 corner kicks: a spread of in-swinging corners from the left (speed, elevation,
# azimuth, sidespin, topspin; user units), as a Monte Carlo sweep draws them.
CORNER_MEAN = {"speed": 30.0, "elevation": 14.0, "azimuth": 10.0, "sidespin": 7.0,
               "topspin": 0.0}
CORNER_SIGMA = {"speed": 4.0, "elevation": 5.0, "azimuth": 4.0, "sidespin": 3.0,
                "topspin": 2.0}
# AVX-512: 8 float64 lanes (16 float32), 2 flops per fused multiply-add, 2 FMA units a core.
VECTOR_LANES_F64, FMA_FLOPS, FMA_UNITS = 8, 2, 2


def load() -> str:
    return "load average " + " ".join(f"{v:.1f}" for v in os.getloadavg())


def clock_hz() -> float:
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("cpu MHz"):
                return float(line.split(":")[1]) * 1e6
    return math.nan


def corner_sweep():
    scenario = ko.corner()
    sampler = _sweep.NormalSampler.build(CORNER_MEAN, CORNER_SIGMA, seed=0)
    kick = ko.Kick.from_cli_units(*(CORNER_MEAN[k] for k in ("speed", "elevation", "azimuth",
                                                             "sidespin", "topspin")))
    return scenario, sampler, kick


def lean_rhs(model: ko.Aero):
    """The aero model's vector field as a competent scipy user writes it: plain Python
    floats and the math module, the same equations and constants as kickopt's."""
    r, k = float(model.radius_m), float(model.drag_factor_per_m)
    g, tau = float(model.gravity_mps2), float(model.spin_decay_s)
    crisis = float(model.drag.crisis_speed_mps)
    sqrt, exp = math.sqrt, math.exp

    def rhs(t, y):
        _, _, _, vx, vy, vz, wx, wy, wz = y
        speed = sqrt(vx * vx + vy * vy + vz * vz + 1e-18)
        ux, uy, uz = vx / speed, vy / speed, vz / speed
        d = wx * ux + wy * uy + wz * uz
        px, py, pz = wx - d * ux, wy - d * uy, wz - d * uz
        pn = sqrt(px * px + py * py + pz * pz + 1e-18)
        s = r * pn / speed
        no_spin = 0.155 + 0.346 / (1.0 + exp((speed - crisis) / 1.309))
        spinning = 0.4127 * max(s, 1e-3) ** 0.3056
        weight = 1.0 / ((1.0 + exp(-(s - 0.05) / 0.01)) * (1.0 + exp(-(speed - crisis) / 0.5)))
        c_d = no_spin + weight * (spinning - no_spin)
        c_l = 0.375 * s / (0.102 + s)
        a, b = -k * c_d * speed, k * c_l * speed / pn
        return [vx, vy, vz, a * vx + b * (py * vz - pz * vy), a * vy + b * (pz * vx - px * vz),
                a * vz + b * (px * vy - py * vx) - g, -wx / tau, -wy / tau, -wz / tau]

    return rhs


def scipy_crossings(rhs, y0s, ground_z, method, rtol, atol):
    """Goal-plane crossings (x, z) by solve_ivp with terminal plane and ground events."""
    def plane(t, y):
        return y[1]

    def ground(t, y):
        return y[2] - ground_z

    plane.terminal, plane.direction = True, 1.0
    ground.terminal, ground.direction = True, -1.0
    out = np.full((len(y0s), 2), np.nan)
    for i, y0 in enumerate(y0s):
        sol = solve_ivp(rhs, (0.0, 5.0), y0, method=method, rtol=rtol, atol=atol,
                        events=(plane, ground))
        if sol.t_events[0].size:
            out[i] = sol.y_events[0][0][[0, 2]]
    return out


def launch_states(values, scenario):
    kicks = ko.Kick.from_cli_units(values[:, 0], values[:, 1], values[:, 2], values[:, 3],
                                   values[:, 4], np.zeros(len(values)))
    pos = scenario.ball_position_m
    return np.asarray(jax.vmap(lambda k: ko.launch_state(k, pos))(kicks))


def crossing_errors(result, reference, rows):
    got = np.stack([result.outputs["crossing_x_m"][rows], result.outputs["crossing_z_m"][rows]],
                   axis=1)
    both = np.isfinite(got[:, 0]) & np.isfinite(reference[:, 0])
    return np.hypot(*(got[both] - reference[both]).T), int(both.sum()), int(
        np.sum(np.isfinite(got[:, 0]) != np.isfinite(reference[:, 0])))


def section_throughput(args, report):
    print(f"== throughput: {args.samples:,} corner kicks at kickopt sweep's defaults "
          f"(tolerance 1 mm, float64, {CORES} devices) ({load()}) ==")
    scenario, sampler, kick = corner_sweep()
    model = ko.default_model(scenario)
    t = time.perf_counter()
    cold = _sweep.sweep(sampler, args.samples, kick, scenario, model)
    cold_s = time.perf_counter() - t
    integrator = cold.integrator
    print(f"step chosen: {integrator.step_s * 1e3:g} ms (pilot estimate "
          f"{cold.pilot_error_m * 1e3:.3f} mm); first run {cold_s:.2f} s with the step "
          "choice and compilation")
    # The defaults (outcomes of the whole flight: a second pass integrates the kicks that may
    # meet something before they are decided) and the contact-free flight alone (--flight
    # contact-free: one pass, what the scipy peer below computes), interleaved.
    kw = dict(integrator=integrator)
    _sweep.sweep(sampler, min(args.samples, 65536), kick, scenario, model, whole_flight=False,
                 **kw)
    walls, cpus, free_walls, free_cpus = [], [], [], []
    for _ in range(args.repeat):  # the defaults' step, without choosing it again
        for whole, w, cp in ((True, walls, cpus), (False, free_walls, free_cpus)):
            c = time.process_time()
            r = _sweep.sweep(sampler, args.samples, kick, scenario, model, whole_flight=whole,
                             **kw)
            cp.append(time.process_time() - c)
            w.append(r.wall_time_s)
    share = float(np.mean(cold.outputs["whole_flight"]))
    free_wall, free_cpu = statistics.median(free_walls), statistics.median(free_cpus)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    rate, rate_cpu = args.samples / wall, args.samples / cpu
    free_rate, free_rate_cpu = args.samples / free_wall, args.samples / free_cpu
    print(f"kickopt sweep (defaults: whole-flight outcomes, {share * 100:.1f} % of the kicks "
          f"integrated whole in the second pass): {wall:.3f} s median of {args.repeat} -> "
          f"{rate:,.0f} kicks/s (runs {', '.join(f'{w:.2f}' for w in walls)} s); {cpu:.2f} s "
          f"of CPU (both cores) -> {rate_cpu:,.0f} kicks per CPU-second")
    print(f"kickopt sweep --flight contact-free (one pass): {free_wall:.3f} s median -> "
          f"{free_rate:,.0f} kicks/s (runs {', '.join(f'{w:.2f}' for w in free_walls)} s); "
          f"{free_cpu:.2f} s of CPU -> {free_rate_cpu:,.0f} kicks per CPU-second")
    print(f"cost of whole-flight outcomes: x{wall / free_wall:.2f} wall, x{cpu / free_cpu:.2f} "
          "CPU")
    # Accuracy on a subsample against DOP853 at 1e-11 (an independent integrator, the
    # kickopt vector field itself as its right-hand side).
    rows = np.random.default_rng(1).choice(args.samples, args.check, replace=False)
    y0s = launch_states(cold.values[rows], scenario)
    field = jax.jit(lambda y: model.vector_field(0.0, y))
    reference = scipy_crossings(lambda t, y: np.asarray(field(y)), y0s,
                                float(scenario.ball_radius_m), "DOP853", 1e-11, 1e-11)
    # (The crossings of the contact-free flight: the defaults' too, where it decided.)
    errors, compared, flips = crossing_errors(r, reference, rows)
    print(f"crossing error vs DOP853 (rtol 1e-11) on {compared} of {args.check} kicks: max "
          f"{errors.max() * 1e3:.4f} mm, median {np.median(errors) * 1e3:.4f} mm; "
          f"{flips} kicks cross in one and not the other")

    # The defaults' outcomes against kickopt.simulate's whole flights (simulate_batch) on a
    # subsample: the second pass integrates them as lanes, and must give the same ones.
    rows = np.random.default_rng(3).choice(args.samples, args.check_whole, replace=False)
    whole = ko.simulate_batch(ko.Kick.from_cli_units(*cold.values[rows].T), scenario, model,
                              integrator=integrator)
    differ = int(np.sum(np.asarray(whole.outcome) != cold.outputs["outcome"][rows]))
    gap = np.abs(np.asarray(whole.margin_m) - cold.outputs["margin_m"][rows])
    again = cold.outputs["whole_flight"][rows] == 1
    print(f"outcomes against simulate_batch's whole flights on {args.check_whole} of the "
          f"kicks: {differ} differ; margins within {gap[again].max():.1e} m where the second "
          f"pass integrated the whole flight, {gap[~again].max():.1e} m where the contact-free "
          "flight decided (its crossing, located on its own steps)")

    # The lean scipy loop on a subsample, on one core.
    rhs = lean_rhs(model)
    y_check = np.asarray(y0s[: min(20, len(y0s))])
    gap = max(abs(a - b) for y in y_check for a, b in zip(rhs(0.0, y), np.asarray(field(y)),
                                                           strict=True))
    peer_rows = np.random.default_rng(2).choice(args.samples, args.peer_kicks, replace=False)
    peer_y0 = [list(map(float, y)) for y in launch_states(cold.values[peer_rows], scenario)]
    t, c = time.perf_counter(), time.process_time()
    peer = scipy_crossings(rhs, peer_y0, float(scenario.ball_radius_m), "RK45", 1e-4, 1e-7)
    peer_s, peer_wall = time.process_time() - c, time.perf_counter() - t
    peer_rate = args.peer_kicks / peer_s
    peer_reference = scipy_crossings(lambda t, y: np.asarray(field(y)),
                                     np.asarray(peer_y0[: args.check]),
                                     float(scenario.ball_radius_m), "DOP853", 1e-11, 1e-11)
    both = np.isfinite(peer[: args.check, 0]) & np.isfinite(peer_reference[:, 0])
    peer_err = np.hypot(*(peer[: args.check][both] - peer_reference[both]).T)
    print(f"lean scipy loop (plain-Python RHS, RK45 rtol 1e-4, terminal plane and ground "
          f"events; RHS equals kickopt's to {gap:.1e}): {args.peer_kicks} kicks in "
          f"{peer_s:.2f} s of CPU ({peer_wall:.2f} s wall) -> {peer_rate:,.0f} kicks per "
          f"CPU-second on one core; max error vs DOP853 {peer_err.max() * 1e3:.4f} mm")
    peer_wall_rate = args.peer_kicks / peer_wall
    ratio_wall, ratio_cpu = rate / peer_wall_rate, rate_cpu / peer_rate
    free_ratio_wall, free_ratio_cpu = free_rate / peer_wall_rate, free_rate_cpu / peer_rate
    for what, rw, rc in (("defaults (whole-flight outcomes)", ratio_wall, ratio_cpu),
                         ("--flight contact-free", free_ratio_wall, free_ratio_cpu)):
        print(f"ratio, {what}: wall clock (kickopt on {CORES} cores, the loop on one, same "
              f"load) {rw:,.0f}x; per CPU-second (load-independent) {rc:,.0f}x per core -> "
              f"{rc * CORES:,.0f}x for kickopt's {CORES} cores against the loop's one")
    # RK4 steps per trajectory: a flight takes the steps to its deciding step (crossing the
    # goal plane or landing), then about one more to locate the event on that step.
    taken = np.minimum(np.floor(r.outputs["flight_time_s"] / integrator.step_s) + 1,
                       integrator.num_steps)
    steps = float(np.mean(taken)) + 1.5
    print(f"{steps:.1f} RK4 steps per trajectory (to the deciding step, and its location)")
    report["throughput"] = {"kicks_per_s": rate, "kicks_per_cpu_s": rate_cpu, "wall_s": wall,
                            "outcomes_differing_from_simulate": differ,
                            "step_s": integrator.step_s, "steps_per_trajectory": steps,
                            "max_error_m": float(errors.max()), "peer_kicks_per_s": peer_rate,
                            "peer_max_error_m": float(peer_err.max()),
                            "ratio_wall": ratio_wall, "ratio_cpu_per_core": ratio_cpu,
                            "first_run_s": cold_s, "whole_flight_share": share,
                            "contact_free_kicks_per_s": free_rate,
                            "contact_free_kicks_per_cpu_s": free_rate_cpu,
                            "contact_free_ratio_wall": free_ratio_wall,
                            "contact_free_ratio_cpu_per_core": free_ratio_cpu}
    return integrator


def section_arithmetic(args, report, integrator):
    print(f"== arithmetic: flops per trajectory against the peak ({load()}) ==")
    model = ko.default_model(ko.corner())
    y = jax.numpy.asarray([0.0, -20.0, 1.0, 3.0, 24.0, 6.0, 0.0, 0.0, 40.0])
    cost = jax.jit(lambda y: model.vector_field(0.0, y)).lower(y).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    flops = float(cost.get("flops", 0.0))
    transcendental = float(cost.get("transcendentals", 0.0))
    # An exp or a log costs about 20 flops in a vectorised polynomial.
    per_field = flops + 20.0 * transcendental
    steps = report.get("throughput", {}).get("steps_per_trajectory", integrator.num_steps)
    per_step = 4 * per_field + 9 * 4 * 2  # four stages and the RK4 combination
    per_trajectory = steps * per_step
    # The contact-free pass: its steps are the ones counted (the whole flights' events are not).
    rate = report.get("throughput", {}).get("contact_free_kicks_per_cpu_s")
    # Per core: the rate per CPU-second against one core's peak (load-independent).
    peak = VECTOR_LANES_F64 * FMA_FLOPS * FMA_UNITS * clock_hz()
    print(f"vector field: {flops:.0f} flops + {transcendental:.0f} transcendentals (XLA's count)"
          f" ~ {per_field:.0f} flop-equivalents; RK4 step ~ {per_step:.0f}; {steps:.1f} steps of "
          f"{integrator.step_s * 1e3:g} ms -> {per_trajectory:,.0f} per trajectory (events and "
          "the Law 10 judgement not counted)")
    print(f"peak of one core: {VECTOR_LANES_F64} float64 lanes x {FMA_FLOPS} (FMA) x "
          f"{FMA_UNITS} FMA units x {clock_hz() / 1e9:.2f} GHz = {peak:.3g} flop/s "
          f"({CORES} cores: {CORES * peak:.3g})")
    if rate:
        achieved = rate * per_trajectory
        print(f"achieved: {rate:,.0f} trajectories per CPU-second x {per_trajectory:,.0f} = "
              f"{achieved:.3g} flop/s per core = {100 * achieved / peak:.1f} % of peak")
        report["arithmetic"] = {"flops_per_trajectory": per_trajectory, "peak": peak,
                                "fraction": achieved / peak}


CHILD = textwrap.dedent("""
    import json, os, resource, sys, time
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import kickopt as ko
    from kickopt import _sweep
    sys.path.insert(0, {here!r})
    from bench_sweep import corner_sweep
    scenario, sampler, kick = corner_sweep()
    n, step, dtype, repeat = {n}, {step}, {dtype!r}, {repeat}
    integrator = ko.RK4(step_s=step)
    kw = dict(integrator=integrator, dtype=dtype)
    _sweep.sweep(sampler, min(n, 65536), kick, scenario, **kw)
    walls = []
    for _ in range(repeat):
        r = _sweep.sweep(sampler, n, kick, scenario, **kw)
        walls.append(r.wall_time_s)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({{"walls": walls, "rss": rss, "devices": r.devices}}))
""")


def child(n, step, devices, dtype="float64", repeat=1):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices} "
                                     "--xla_cpu_use_fusion_emitters=false")
    code = CHILD.format(here=HERE, n=n, step=step, dtype=dtype, repeat=repeat)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=3600)
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def section_memory(args, report, integrator):
    print(f"== memory: peak resident set of a {args.samples:,}-kick sweep ({load()}) ==")
    got = child(args.samples, integrator.step_s, CORES)
    print(f"peak RSS {got['rss'] / 2**20:.0f} MiB (limit 2048 MiB), the whole process: JAX, "
          "the compiled programs and the outputs")
    report["memory"] = {"peak_rss_bytes": got["rss"]}


def section_float32(args, report, integrator):
    n = min(args.samples, 200_000)
    print(f"== float32 against float64: {n:,} corner kicks at {integrator.step_s * 1e3:g} ms "
          f"({load()}) ==")
    scenario, sampler, kick = corner_sweep()
    out = {}
    for dtype in ("float64", "float32"):
        kw = dict(integrator=integrator, dtype=dtype)
        _sweep.sweep(sampler, n, kick, scenario, **kw)
        walls = [_sweep.sweep(sampler, n, kick, scenario, **kw).wall_time_s
                 for _ in range(args.repeat)]
        out[dtype] = (_sweep.sweep(sampler, n, kick, scenario, **kw), statistics.median(walls))
    f64, f32 = out["float64"][0], out["float32"][0]
    both = np.isfinite(f64.outputs["crossing_x_m"]) & np.isfinite(f32.outputs["crossing_x_m"])
    diff = np.hypot(f64.outputs["crossing_x_m"][both] - f32.outputs["crossing_x_m"][both],
                    f64.outputs["crossing_z_m"][both] - f32.outputs["crossing_z_m"][both])
    changed = int(np.sum(f64.outputs["outcome"] != f32.outputs["outcome"]))
    print(f"float32 - float64 at the goal plane: max {diff.max() * 1e3:.4f} mm, median "
          f"{np.median(diff) * 1e3:.5f} mm; outcome differs for {changed} of {n} kicks")
    for dtype, (_, wall) in out.items():
        print(f"{dtype}: {n / wall:,.0f} kicks/s")
    report["float32"] = {"max_diff_m": float(diff.max()), "outcomes_changed": changed,
                         "speedup": out["float64"][1] / out["float32"][1]}


def section_devices(args, report, integrator):
    n = min(args.samples, 200_000)
    print(f"== devices: {n:,} kicks on 1, 2 and 4 simulated CPU devices ({CORES} cores) "
          f"({load()}) ==")
    rows = {}
    for d in (1, 2, 4):
        got = child(n, integrator.step_s, d, repeat=args.repeat)
        wall = statistics.median(got["walls"])
        rows[d] = n / wall
        print(f"{d} device(s): {wall:.3f} s -> {n / wall:,.0f} kicks/s "
              f"(x{rows[d] / rows[1]:.2f} of one device)")
    report["devices"] = rows


def section_batch(args, report, integrator):
    print(f"== wall time against batch size ({CORES} devices) ({load()}) ==")
    scenario, sampler, kick = corner_sweep()
    sizes = [10**k for k in range(2, 7) if 10**k <= max(args.samples, 100)]
    rows = []
    for n in sizes:
        kw = dict(integrator=integrator)
        _sweep.sweep(sampler, n, kick, scenario, **kw)  # compile this size
        walls = [_sweep.sweep(sampler, n, kick, scenario, **kw).wall_time_s
                 for _ in range(args.repeat)]
        wall = statistics.median(walls)
        rows.append((n, wall))
        print(f"{n:>9,} kicks: {wall * 1e3:10.2f} ms  ({n / wall:,.0f} kicks/s)")
    (n1, w1), (n2, w2) = rows[-2], rows[-1]
    per = (w2 - w1) / (n2 - n1)
    fixed = w1 - per * n1
    print(f"fit: {max(fixed, 0) * 1e3:.2f} ms fixed + {per * 1e6:.3f} us per kick")
    report["batch"] = {"sizes": [r[0] for r in rows], "wall_s": [r[1] for r in rows]}
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
        ns = np.array([r[0] for r in rows], float)
        ws = np.array([r[1] for r in rows])
        a.loglog(ns, ws, "o-")
        a.set_xlabel("kicks in the sweep")
        a.set_ylabel("wall time (s)")
        a.set_title("kickopt sweep: wall time against batch size")
        a.grid(alpha=0.3, which="both")
        b.semilogx(ns, ns / ws, "o-")
        if "devices" in report:
            d = report["devices"]
            b.axhline(d[1], color="gray", ls=":", label="1 device (2x10^5)")
        b.set_xlabel("kicks in the sweep")
        b.set_ylabel("kicks per second")
        b.set_title(f"throughput ({CORES} devices, RK4 {integrator.step_s * 1e3:g} ms)")
        b.grid(alpha=0.3, which="both")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"plot written to {args.plot}")


def section_sensitivity(args, report):
    print(f"== sensitivity: a full Jacobian against one forward solve ({load()}) ==")
    from kickopt import _sensitivity
    from kickopt._parameters import values as parameter_values

    scenario = ko.free_kick()
    model = ko.default_model(scenario)
    kick = ko.Kick.from_cli_units(25.0, 17.0, -10.0, -4.0, 0.0)
    names = _sensitivity.default_parameters(model)
    flight = ko.simulate(kick, scenario, model)
    integrator = _sensitivity.truncated(ko.RK4(), float(flight.crossing_t_s))
    v = jax.device_put(np.asarray(parameter_values(kick, model, names)))

    # The whole flight compiled as the Jacobian is (ko.simulate's own program compiles with
    # LLVM's optimisations off, for a single call's compile time).
    rk4 = ko.RK4()

    def forward():
        flight = _sensitivity._simulate_jitted(kick, scenario, model, rk4)
        return flight.margin_m.block_until_ready()

    def jac():
        return jax.block_until_ready(
            _sensitivity._jacobian(v, kick, model, scenario, integrator, names))

    forward(), jac()
    times = {"forward": [], "jacobian": []}
    for _ in range(args.repeat * 20):  # interleaved, so that the load hits both alike
        for name, fn in (("forward", forward), ("jacobian", jac)):
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    f, j = statistics.median(times["forward"]), statistics.median(times["jacobian"])
    print(f"forward solve (the whole flight, RK4 10 ms, t_max 5 s): {f * 1e3:.3f} ms; Jacobian "
          f"of 4 outputs in {len(names)} parameters (jacfwd, the flight cut {integrator.t_max_s}"
          f" s after launch): {j * 1e3:.3f} ms -> {j / f:.2f}x")
    report["sensitivity"] = {"forward_s": f, "jacobian_s": j, "ratio": j / f}


def _fit_tracks(rng, model, kicks, scenario, noise_h, noise_v, duration=1.0):
    from kickopt import _fit

    tracks = []
    for i, kick in enumerate(kicks):
        flight = ko.simulate(kick, scenario, model, save_samples=True)
        t = np.asarray(flight.solution.sample_t_s)
        st = np.asarray(flight.solution.samples)
        keep = np.isfinite(t) & (t <= min(duration, float(flight.end_t_s)))
        t = np.concatenate([[0.0], t[keep]])
        p = np.concatenate([np.asarray(scenario.ball_position_m)[None], st[keep, :3]])
        noise = rng.normal(0.0, 1.0, p.shape) * np.array([noise_h, noise_h, noise_v])
        tracks.append(_fit.Track(t, p + noise, None, f"kick {i}"))
    return tracks


def section_fit(args, report):
    print(f"== model fit ({load()}) ==")
    from kickopt import _fit

    scenario = ko.free_kick(position_m=(-5.0, -24.0))
    kicks = (ko.Kick.from_cli_units(26.0, 16.0, 6.0, -10.0, 1.0),
             ko.Kick.from_cli_units(22.0, 21.0, -3.0, 4.0, -2.0),
             ko.Kick.from_cli_units(30.0, 12.0, 2.0, 1.0, 8.0))
    truth = ko.Aero(cd_scale=1.12, cl_scale=0.9)
    rng = np.random.default_rng(0)
    tracks = _fit_tracks(rng, truth, kicks, scenario, 0.015, 0.015)
    rows = {}
    for method in _fit.METHODS:
        t = time.perf_counter()
        _fit.fit(tracks, ko.Aero(), method=method)
        cold = time.perf_counter() - t
        walls = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            r = _fit.fit(tracks, ko.Aero(), method=method)
            walls.append(time.perf_counter() - t)
        rows[method] = {"cold_s": cold, "warm_s": statistics.median(walls),
                        "iterations": r.iterations, "rms_m": r.residual_rms_m}
        print(f"{method:6s}: 3 flights x 101 samples, 26 parameters: {r.iterations} iterations,"
              f" {statistics.median(walls):.3f} s warm, {cold:.1f} s with compilation; "
              f"residual RMS {r.residual_rms_m * 100:.4f} cm; cd_scale "
              f"{r.shared['cd_scale']['value']:.4f} ± {r.shared['cd_scale']['sigma']:.4f}, "
              f"cl_scale {r.shared['cl_scale']['value']:.4f} ± "
              f"{r.shared['cl_scale']['sigma']:.4f} (true 1.12, 0.9)")
    report["fit_methods"] = rows

    # Goff et al. (2017): 2.8 cm horizontal and 3.4 cm vertical RMS in their fits of measured
    # kicks. Tracks with that noise, 1 s at 100 Hz:
    out = []
    for seed in range(args.fit_seeds):
        rng = np.random.default_rng(100 + seed)
        tracks = _fit_tracks(rng, truth, kicks, scenario, 0.028, 0.034)
        r = _fit.fit(tracks, ko.Aero())
        out.append(r)
    cd = np.array([r.shared["cd_scale"]["value"] for r in out])
    cl = np.array([r.shared["cl_scale"]["value"] for r in out])
    sig_cd = np.median([r.shared["cd_scale"]["sigma"] for r in out])
    sig_cl = np.median([r.shared["cl_scale"]["sigma"] for r in out])
    side = np.array([[t["sidespin_rps"]["value"] for t in r.tracks] for r in out])
    sig_side = np.median([[t["sidespin_rps"]["sigma"] for t in r.tracks] for r in out], axis=0)
    speed_sig = np.median([[t["speed_mps"]["sigma"] for t in r.tracks] for r in out])
    print(f"Goff et al. (2017) noise (2.8 cm horizontal, 3.4 cm vertical), 3 flights, "
          f"{args.fit_seeds} noise draws: cd_scale {cd.mean():.3f} (spread {cd.std():.3f}, "
          f"reported sigma {sig_cd:.3f}; true 1.12), cl_scale {cl.mean():.3f} (spread "
          f"{cl.std():.3f}, sigma {sig_cl:.3f}; true 0.9); sidespin sigma "
          f"{', '.join(f'{s:.2f}' for s in sig_side)} rev/s (true -10, 4, 1; spread "
          f"{', '.join(f'{s:.2f}' for s in side.std(axis=0))}); speed sigma {speed_sig:.3f} m/s;"
          f" residual RMS horizontal "
          f"{100 * np.mean([r.residual_rms_horizontal_m for r in out]):.2f} cm, vertical "
          f"{100 * np.mean([r.residual_rms_vertical_m for r in out]):.2f} cm")
    report["goff_noise"] = {"cd_mean": float(cd.mean()), "cd_spread": float(cd.std()),
                            "cd_sigma": float(sig_cd), "cl_mean": float(cl.mean()),
                            "cl_spread": float(cl.std()), "cl_sigma": float(sig_cl)}

    # A track from a different model than the one fitted.
    rng = np.random.default_rng(7)
    for name, other in (("seed-corner (the paper's K: four times the drag)", ko.SeedCorner()),
                        ("aero with spin decaying in 0.5 s", ko.Aero(spin_decay_s=0.5)),
                        ("aero, the fitted model itself", ko.Aero())):
        for noise in (0.005, 0.02):
            tracks = _fit_tracks(rng, other, kicks[:1], scenario, noise, noise)
            r = _fit.fit(tracks, ko.Aero(), noise_m=noise)
            from kickopt._cli._fit import verdict

            print(f"track from {name}, {noise * 100:g} cm noise: residual RMS "
                  f"{r.residual_rms_m * 100:.2f} cm, chi2/dof {r.chi2_per_dof:.2f}, runs z "
                  f"{r.runs_z:+.1f}, cd_scale {r.shared['cd_scale']['value']:.3f}: "
                  f"{verdict(r, True)}")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=1_000_000)
    p.add_argument("--peer-kicks", type=int, default=2000)
    p.add_argument("--check", type=int, default=200, help="kicks checked against DOP853")
    p.add_argument("--check-whole", type=int, default=4096,
                   help="kicks whose outcomes are checked against simulate_batch")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--fit-seeds", type=int, default=5)
    p.add_argument("--only", default=None, help="comma-separated sections")
    p.add_argument("--plot", default=os.path.join(HERE, "sweep_scaling.png"))
    p.add_argument("--json", default=None, help="write the figures to this file")
    p.add_argument("--quick", action="store_true", help="fewer kicks and repeats")
    args = p.parse_args()
    if args.quick:
        args.peer_kicks, args.check, args.repeat, args.fit_seeds = 300, 50, 1, 2
    sections = (args.only.split(",") if args.only else
                ["throughput", "arithmetic", "memory", "float32", "devices", "batch",
                 "sensitivity", "fit"])
    report = {}
    integrator = None
    if any(s in sections for s in ("throughput", "arithmetic", "memory", "float32", "devices",
                                   "batch")):
        if "throughput" in sections:
            integrator = section_throughput(args, report)
        else:
            scenario, sampler, kick = corner_sweep()
            integrator, _ = _sweep.choose_integrator(
                sampler, args.samples, kick, scenario, ko.default_model(scenario), 1e-3)
    for name in sections:
        if name in ("arithmetic", "memory", "float32", "devices", "batch"):
            globals()[f"section_{name}"](args, report, integrator)
        elif name == "sensitivity":
            section_sensitivity(args, report)
        elif name == "fit":
            section_fit(args, report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1, default=float)


if __name__ == "__main__":
    main()
