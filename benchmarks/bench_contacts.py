"""The cost of contacts, against a peer checkout (e.g. main before contacts), in one run.

Runs the same measurements on this tree and on ``--peer`` (another checkout of kickopt, its
own code imported from its own directory), interleaved, and prints medians and ratios:

- ``kickopt simulate --scenario free-kick`` wall time, cold (empty ``KICKOPT_CACHE_DIR``)
  and warm (the same cache again);
- the simulate program's compile time (first ``kickopt.simulate`` call minus the second, in
  a fresh process with the CLI's XLA flags);
- ``kickopt solve --scenario free-kick --target top-corner`` wall time, cold and warm;
- ``simulate_batch`` throughput on random free kicks (``--batch``, 2 XLA host devices), at
  160 ms steps (bench_integrators.py's chosen step) and at the 10 ms default; this tree both
  with whole flights (the default) and contact-free (``whole_flight=False``, what sweeps,
  sensitivities and the solver's Monte Carlo run).

    .venv/bin/python benchmarks/bench_contacts.py --peer /path/to/main [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
FAST = "--xla_cpu_use_fusion_emitters=false"

COMPILE = """
import json, time, jax
jax.config.update("jax_enable_x64", True)
import kickopt as ko
sc = ko.free_kick()
def one(speed):
    ko.simulate(ko.Kick.from_cli_units(speed, 20.0, 0.0), sc).outcome.block_until_ready()
t0 = time.perf_counter(); one(27.0)
t1 = time.perf_counter(); one(26.0)
t2 = time.perf_counter()
print(json.dumps({"compile_s": (t1 - t0) - (t2 - t1), "run_s": t2 - t1}))
"""

THROUGHPUT = """
import json, statistics, sys, time, jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
import kickopt as ko
n, step, t_max, whole = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
rng = np.random.default_rng(0)
kicks = ko.Kick(jnp.asarray(rng.uniform(22, 34, n)),
                jnp.deg2rad(jnp.asarray(rng.uniform(8, 22, n))),
                jnp.deg2rad(jnp.asarray(rng.uniform(-15, 15, n))),
                2 * jnp.pi * jnp.asarray(rng.uniform(-10, 10, n)),
                2 * jnp.pi * jnp.asarray(rng.uniform(-3, 3, n)), jnp.zeros(n))
sc = ko.spot("football", (-5.0, -22.0))
model = ko.default_model(sc)
integ = ko.RK4(step_s=step, t_max_s=t_max)
kw = {} if whole == "default" else {"whole_flight": False}
fn = lambda: jax.block_until_ready(ko.simulate_batch(kicks, sc, model, integ, **kw).outcome)
fn()
times = []
for _ in range(3):
    t0 = time.perf_counter(); fn(); times.append(time.perf_counter() - t0)
print(json.dumps({"rate": n / statistics.median(times)}))
"""


def run(tree: Path, argv: list[str], env: dict | None = None) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(argv, cwd=tree, env={**os.environ, **(env or {})}, check=True,
                         capture_output=True, text=True)
    return time.perf_counter() - t0, out.stdout


def cli(tree: Path, args: list[str], cache: str) -> float:
    # Exit 0 (a goal) and 3 (no clean goal) are both answers.
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "kickopt", *args], cwd=tree,
                   env={**os.environ, "KICKOPT_CACHE_DIR": cache}, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peer", type=Path, required=True, help="another kickopt checkout")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=20480)
    args = parser.parse_args()
    trees = {"this": HERE, "peer": args.peer.resolve()}
    results: dict[str, dict[str, list[float]]] = {name: {} for name in trees}

    def note(name, key, value):
        results[name].setdefault(key, []).append(value)

    commands = {"simulate": ["simulate", "--scenario", "free-kick"],
                "solve": ["solve", "--scenario", "free-kick", "--target", "top-corner"]}
    for _ in range(args.repeats):
        for name, tree in trees.items():
            for label, command in commands.items():
                with tempfile.TemporaryDirectory() as cache:
                    note(name, f"{label} cold s", cli(tree, command, cache))
                    note(name, f"{label} warm s", cli(tree, command, cache))
            _, out = run(tree, [sys.executable, "-c", COMPILE], {"XLA_FLAGS": FAST})
            for key, value in json.loads(out).items():
                note(name, f"simulate program {key}", value)
    devices = {"XLA_FLAGS": f"--xla_force_host_platform_device_count={os.cpu_count() or 1}"}
    for step, t_max in ((0.16, 3.0), (0.01, 5.0)):
        for name, tree in trees.items():
            for whole in ("default", "contact-free") if name == "this" else ("default",):
                kind = "whole" if whole == "default" and name == "this" else whole
                _, out = run(tree, [sys.executable, "-c", THROUGHPUT, str(args.batch),
                                    str(step), str(t_max), "free" if whole != "default"
                                    else "default"], devices)
                note(name, f"batch {step * 1e3:g} ms {kind} /s", json.loads(out)["rate"])
    print(f"load average at the end: {os.getloadavg()[0]:.1f} (2-core machine, shared)")
    keys = list(results["this"])
    width = max(len(k) for k in keys)
    print(f"{'':{width}}  {'this':>10}  {'peer':>10}  this/peer")
    for key in keys:
        mine = statistics.median(results["this"][key])
        peer_key = key.replace(" whole ", " default ").replace(" contact-free ", " default ")
        theirs = results["peer"].get(peer_key)
        theirs = statistics.median(theirs) if theirs else float("nan")
        print(f"{key:{width}}  {mine:10.3f}  {theirs:10.3f}  {mine / theirs:6.2f}")


if __name__ == "__main__":
    main()
