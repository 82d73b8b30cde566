"""Inverse-solve benchmark: `top-corner` from a corner with `aero`.

In-process solve after compilation (median of 7), whole `kickopt solve` processes with an
empty and a warm persistent compilation cache, and scipy `least_squares` over `solve_ivp`
(goal-plane event) from the same 8 starts, on the target alone (scipy has no clean-entry
constraint, so kickopt is timed both ways).

Run: .venv/bin/python benchmarks/bench_solve.py
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import kickopt as k  # noqa: E402
from kickopt import _solve  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from bench_integrators import numpy_aero  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

TARGET = (3.5, 2.28)


def in_process(entry, repeats: int = 7):
    scenario, model = k.corner(), k.Aero.for_ball(k.FOOTBALL.ball)
    res = k.solve(scenario, TARGET, model, entry_clearance_m=entry)  # compile
    res.miss_m.block_until_ready()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        res = k.solve(scenario, TARGET, model, entry_clearance_m=entry)
        res.miss_m.block_until_ready()
        times.append(time.perf_counter() - t)
    return statistics.median(times), int(res.iterations), float(res.miss_m)


def whole_process(cache_dir: str):
    env = dict(os.environ, KICKOPT_CACHE_DIR=cache_dir)
    t = time.perf_counter()
    p = subprocess.run([os.path.join(os.path.dirname(sys.executable), "kickopt"), "solve",
                        "--target", "top-corner", "--json"], env=env, capture_output=True)
    return time.perf_counter() - t, p.returncode


def scipy_solve():
    scenario, model = k.corner(), k.Aero.for_ball(k.FOOTBALL.ball)
    field = numpy_aero(model)
    bounds = _solve.default_bounds()
    free = np.array([True, True, True, True, False])
    starts = _solve._starts(scenario, np.asarray(TARGET), np.zeros(5), free, bounds, 8)
    ball = np.asarray(scenario.ball_position_m)

    def plane(t, y):
        return y[1]

    plane.terminal, plane.direction = True, 1.0

    def residual(q):
        kick = k.Kick(*(float(v) for v in q), 0.0, 0.0)
        y0 = np.asarray(k.launch_state(kick, scenario.ball_position_m)) if hasattr(
            k, "launch_state") else np.asarray(_solve.launch_state(kick, ball))
        sol = solve_ivp(field, (0.0, 4.0), y0, events=plane, rtol=1e-8, atol=1e-10)
        if sol.t_events[0].size:
            y = sol.y_events[0][0]
            return np.array([y[0] - TARGET[0], y[2] - TARGET[1]])
        y = sol.y[:, -1]
        return np.array([y[0] - TARGET[0], y[2] - TARGET[1] + y[1]])

    lo, hi = np.asarray(bounds.lo)[:4], np.asarray(bounds.hi)[:4]
    t = time.perf_counter()
    nfev, njev, best = 0, 0, np.inf
    for s in starts:
        r = least_squares(residual, s[:4], bounds=(lo, hi), xtol=1e-12, ftol=1e-12)
        nfev, njev = nfev + r.nfev, njev + (r.njev or 0)
        best = min(best, float(np.linalg.norm(r.fun)))
    return time.perf_counter() - t, nfev, njev, best


if __name__ == "__main__":
    t0, it0, m0 = in_process(None)
    t1, it1, m1 = in_process(0.025)
    print(f"in-process solve, target only (median of 7, after compile): {t0 * 1e3:.1f} ms, "
          f"{it0} iterations, miss {m0:.1e} m")
    print(f"in-process solve, with clean entry (infeasible here): {t1 * 1e3:.1f} ms, "
          f"{it1} iterations")
    ts, nfev, njev, best = scipy_solve()
    print(f"scipy least_squares over solve_ivp, 8 starts: {ts:.2f} s, {nfev} residual "
          f"evaluations, {njev} Jacobians (finite differences), best miss {best:.1e} m")
    print(f"ratio scipy / kickopt (target only): {ts / t0:.0f}x")
    with tempfile.TemporaryDirectory() as cache:
        cold, rc = whole_process(cache)
        print(f"kickopt solve --target top-corner, cold cache: {cold:.1f} s (exit {rc})")
        warm, rc = whole_process(cache)
        print(f"kickopt solve --target top-corner, warm cache: {warm:.1f} s (exit {rc})")
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import kickopt"], check=True)
    print(f"python -c 'import kickopt': {time.perf_counter() - t:.1f} s")
