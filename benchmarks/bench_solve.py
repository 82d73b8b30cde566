"""Inverse-solve benchmark: in-process solve after compile, and whole `kickopt solve` processes.

Run: .venv/bin/python benchmarks/bench_solve.py  (prints medians; the scipy comparison is
not implemented yet.)
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)

import kickopt as k  # noqa: E402


def in_process(repeats: int = 7) -> float:
    scenario = k.corner()
    model = k.Aero.for_ball(k.FOOTBALL.ball)
    target = (3.5, 2.28)
    k.solve(scenario, target, model).miss_m.block_until_ready()  # compile
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        k.solve(scenario, target, model).miss_m.block_until_ready()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def whole_process(cache_dir: str) -> float:
    env = dict(os.environ, KICKOPT_CACHE_DIR=cache_dir)
    t = time.perf_counter()
    subprocess.run([os.path.join(os.path.dirname(sys.executable), "kickopt"), "solve",
                    "--target", "top-corner", "--json"], env=env, check=True,
                   capture_output=True)
    return time.perf_counter() - t


if __name__ == "__main__":
    print(f"in-process solve (median, after compile): {in_process() * 1e3:.1f} ms")
    with tempfile.TemporaryDirectory() as cache:
        print(f"kickopt solve, cold cache: {whole_process(cache):.1f} s")
        print(f"kickopt solve, warm cache: {whole_process(cache):.1f} s")
