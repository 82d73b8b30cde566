"""The RK4 step of the Monte Carlo P(goal) and tolerance evaluations (kickopt._evaluate).

For the default answers of `kickopt solve --scenario free-kick --target top-corner` and
`kickopt solve` (corner), 4096 noisy copies (the default noise) are judged at several steps
and at 5 ms; printed: outcomes that differ from 5 ms, the largest crossing and wall-gap
differences, and the time of 10^4 kicks (median of 5, after compilation) with its ratio to
the 50 ms step's.

Run: .venv/bin/python benchmarks/bench_evaluation.py
"""

import statistics
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import kickopt as k  # noqa: E402
from kickopt._evaluate import EVALUATION_STEP_S, _outcomes  # noqa: E402

# The default answers (speed m/s, elevation deg, azimuth deg, sidespin rev/s, topspin rev/s),
# rounded from `kickopt solve ... --json` on main, 2026-12-15.
KICKS = {
    "free-kick": (k.free_kick, (29.08, 12.54, -16.55, -8.19, 0.0)),
    "corner": (k.corner, (37.64, 13.22, 14.76, 10.66, 0.0)),
}
STEPS_S = (0.025, 0.05, 0.1, 0.15, 0.2)


def main():
    print(f"evaluation step in kickopt: {EVALUATION_STEP_S * 1e3:.0f} ms")
    for name, (make, cli_kick) in KICKS.items():
        scenario = make()
        model = k.default_model(scenario)
        kick = k.Kick.from_cli_units(*cli_kick)
        p = np.asarray([float(v) for v in tuple(kick)[:5]])
        sigma = np.asarray(k.Noise().sigma())[:5]
        noisy = p + np.random.default_rng(0).normal(size=(4096, 5)) * sigma
        many = p + np.random.default_rng(1).normal(size=(10_000, 5)) * sigma
        ref = _outcomes(noisy, scenario, model, k.RK4(step_s=0.005, t_max_s=4.0))
        has_gap = ref[1] < 5.0
        times = {}
        for step in STEPS_S:
            integrator = k.RK4(step_s=step, t_max_s=4.0)
            codes, gaps, crossings = _outcomes(noisy, scenario, model, integrator)
            runs = []
            for _ in range(5):
                t = time.perf_counter()
                _outcomes(many, scenario, model, integrator)
                runs.append(time.perf_counter() - t)
            times[step] = statistics.median(runs)
            crossing = np.nanmax(np.abs(crossings - ref[2])) * 1e3
            gap = (np.max(np.abs(gaps[has_gap] - ref[1][has_gap])) * 1e3 if has_gap.any()
                   else float("nan"))
            ratio = f" ({times[step] / times[0.05]:.2f}x the 50 ms step)" if 0.05 in times else ""
            print(f"{name:9s} step {step * 1e3:4.0f} ms: outcomes differing from 5 ms "
                  f"{int(np.sum(codes != ref[0]))}/4096, crossing max {crossing:.4f} mm, "
                  f"wall gap max {gap:.4f} mm; 10^4 kicks {times[step]:.3f} s{ratio}")


if __name__ == "__main__":
    main()
