"""Inverse-solve benchmark: `top-corner` from a corner with `aero` (and the free kick).

In-process solve after compilation (median of 7); whole `kickopt solve` processes with an
empty and a warm persistent cache (medians of 3 empty-cache and 5 warm runs); and two peers
from the same 8 starts on the target alone (no clean-entry constraint, no preference: the
peers only hit the target): scipy `least_squares` over `solve_ivp` with a goal-plane event,
and optax L-BFGS (zoom line search, in one `jit`, `lax.while_loop`, vmapped over the starts)
on the squared miss through RK4 at the solver's step.

Run: .venv/bin/python benchmarks/bench_solve.py
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import optax  # noqa: E402

import kickopt as k  # noqa: E402
from kickopt import _solve  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from bench_integrators import numpy_aero  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

TARGET = (3.5, 2.28)
KICKOPT = os.path.join(os.path.dirname(sys.executable), "kickopt")


def in_process(scenario, target, entry, repeats: int = 7):
    model = k.default_model(scenario)
    res = k.solve(scenario, target, model, entry_clearance_m=entry)  # compile
    res.miss_m.block_until_ready()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        res = k.solve(scenario, target, model, entry_clearance_m=entry)
        res.miss_m.block_until_ready()
        times.append(time.perf_counter() - t)
    flight = k.simulate(res.kick, scenario, model)
    x, _, z = (float(v) for v in flight.crossing_position_m)
    return (statistics.median(times), int(res.iterations), float(np.hypot(x - target[0],
            z - target[1])), k.Outcome(int(flight.outcome)).label)


def whole_process(cache_dir: str, args):
    env = dict(os.environ, KICKOPT_CACHE_DIR=cache_dir)
    t = time.perf_counter()
    p = subprocess.run([KICKOPT, "solve", *args, "--json"], env=env, capture_output=True)
    elapsed = time.perf_counter() - t
    try:
        report = json.loads(p.stdout)
    except ValueError:
        report = {}
    return elapsed, p.returncode, report


def optax_lbfgs(max_iterations: int = 200):
    """optax L-BFGS on 0.5 |miss|^2 (m^2), the same 8 starts, logistic bounds, one jit."""
    scenario, model = k.corner(), k.Aero.for_ball(k.FOOTBALL.ball)
    bounds = _solve.default_bounds()
    free = np.array([True, True, True, True, False])
    starts = _solve.starting_kicks(scenario, np.asarray(TARGET), np.zeros(5), free, bounds, 8)
    integrator = k.RK4(step_s=_solve.SEARCH_STEP_S)
    target = jnp.asarray(TARGET)

    def miss(u, scenario, model):
        p = _solve.params_of(u, jnp.asarray(free), jnp.zeros(5), bounds)
        f = k.simulate_unjitted(_solve.kick_from_parameters(p), scenario, model, integrator,
                                whole_flight=False)
        state = jnp.where(f.crossed, f.solution.plane_state[0], f.solution.end_state)
        short = jnp.where(f.crossed, 0.0, state[1])
        return 0.5 * ((state[0] - target[0]) ** 2 + (state[2] - target[1]) ** 2 + short**2)

    @eqx.filter_jit
    def run(u0, scenario, model):
        def one(u0):
            fn = lambda u: miss(u, scenario, model)  # noqa: E731
            opt = optax.lbfgs()
            value_and_grad = optax.value_and_grad_from_state(fn)

            def step(carry):
                u, state, _, i = carry
                value, grad = value_and_grad(u, state=state)
                updates, state = opt.update(grad, state, u, value=value, grad=grad,
                                            value_fn=fn)
                return optax.apply_updates(u, updates), state, value, i + 1

            def cond(carry):
                _, _, value, i = carry
                return (i < max_iterations) & (value > 0.5e-12)  # miss above 1 µm

            init = (u0, opt.init(u0), jnp.asarray(jnp.inf), jnp.asarray(0))
            u, _, value, i = jax.lax.while_loop(cond, step, init)
            return jnp.sqrt(2.0 * fn(u)), i

        return jax.vmap(one)(u0)

    u0 = jax.vmap(lambda p: _solve.unbounded(p, bounds))(jnp.asarray(starts))
    t = time.perf_counter()
    misses, iterations = run(u0, scenario, model)
    misses.block_until_ready()
    first = time.perf_counter() - t
    times = []
    for _ in range(3):
        t = time.perf_counter()
        misses, iterations = run(u0, scenario, model)
        misses.block_until_ready()
        times.append(time.perf_counter() - t)
    return first, statistics.median(times), np.asarray(iterations), float(jnp.min(misses))


def scipy_solve():
    scenario, model = k.corner(), k.Aero.for_ball(k.FOOTBALL.ball)
    field = numpy_aero(model)
    bounds = _solve.default_bounds()
    free = np.array([True, True, True, True, False])
    starts = _solve.starting_kicks(scenario, np.asarray(TARGET), np.zeros(5), free, bounds, 8)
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
    corner, free_kick = k.corner(), k.free_kick()
    t0, it0, m0, o0 = in_process(corner, TARGET, None)
    print(f"in-process, corner -> top-corner, target only (median of 7, after compile): "
          f"{t0 * 1e3:.1f} ms, {it0} iterations, simulated miss {m0:.1e} m ({o0})")
    t1, it1, m1, o1 = in_process(corner, TARGET, 0.0)
    print(f"in-process, corner -> top-corner, clean entry (no clean goal exists): "
          f"{t1 * 1e3:.1f} ms, {it1} iterations ({o1})")
    fk_target = (-3.5, 2.28)
    t2, it2, m2, o2 = in_process(free_kick, fk_target, 0.0)
    print(f"in-process, free kick -> top-corner, clean entry: {t2 * 1e3:.1f} ms, {it2} "
          f"iterations, simulated miss {m2:.1e} m ({o2})")
    ts, nfev, njev, best = scipy_solve()
    print(f"scipy least_squares over solve_ivp, 8 starts: {ts:.2f} s, {nfev} residual "
          f"evaluations, {njev} Jacobians (finite differences), best miss {best:.1e} m")
    print(f"ratio scipy / kickopt (target only): {ts / t0:.0f}x")
    first, lt, lit, lbest = optax_lbfgs()
    print(f"optax L-BFGS (zoom line search), 8 starts, one jit: compile+run {first:.1f} s, "
          f"run {lt * 1e3:.0f} ms, iterations per start {lit.tolist()}, best miss {lbest:.1e} m")
    for label, args in (("corner --target top-corner", ["--target", "top-corner"]),
                        ("--scenario free-kick --target top-corner",
                         ["--scenario", "free-kick", "--target", "top-corner"]),
                        ("--scenario free-kick --target top-corner --prefer effort",
                         ["--scenario", "free-kick", "--target", "top-corner", "--prefer",
                          "effort"])):
        colds = []
        with tempfile.TemporaryDirectory() as root:
            for i in range(3):  # each in an empty cache directory
                cold, rc, report = whole_process(os.path.join(root, str(i)), args)
                colds.append(cold)
            warm = [whole_process(os.path.join(root, "2"), args) for _ in range(5)]
        kick = report.get("kick", {})
        print(f"kickopt solve {label}: empty cache median {statistics.median(colds):.2f} s "
              f"({', '.join(f'{c:.2f}' for c in colds)}), warm median "
              f"{statistics.median(w for w, _, _ in warm):.2f} s (exit {rc}, "
              f"{report.get('status')}, {report.get('prefer')}, P(goal) "
              f"{report.get('p_goal')}, {kick.get('speed_mps', float('nan')):.1f} m/s, "
              f"sidespin {kick.get('sidespin_rps', float('nan')):+.1f} rev/s, "
              f"{report.get('distance_m', float('nan')):.3f} m from the exact point)")
    times = []
    for _ in range(3):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import kickopt"], check=True)
        times.append(time.perf_counter() - t)
    print(f"python -c 'import kickopt': median {statistics.median(times):.2f} s")
