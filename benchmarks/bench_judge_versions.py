"""The whole judge pipeline's throughput, this checkout's ``vision`` against another version's,
measured interleaved on the same kept clips (a shared machine's load moves both alike).

Each clip is judged by each version in its own process, as ``bench_judge.py`` judges it
(``judge_clip``: PyAV decoding threads included, the fits compiled beforehand); the versions
take turns clip by clip, their order swapped every round. Printed: each run's instants per
second, CPU per instant (all threads, and the judging thread alone), and at the end the
medians of both versions and their ratio (paired, clip by clip), with a check that both
judged every clip alike (verdict, margin, crossing, decision frame).

    mkdir -p /tmp/base && git archive main vision | tar -x -C /tmp/base
    .venv/bin/python benchmarks/bench_judge_versions.py --base /tmp/base --rounds 3 \\
        $(ls -d /tmp/rig/line/2cam-240-* | sed 's/^/--clip /')

``--base`` is a folder holding the other version's ``vision`` package (an export of it).

``--alone``: the judging thread alone instead, which a loaded machine moves less: both versions
in one process (the other's ``vision`` imported as a package of another name) judge each
clip's frames, decoded beforehand, instant by instant in turn (their order swapped every
instant); printed are each version's CPU per instant of the judging thread (``Judge.feed``,
``finish``) and of the process within those calls, their ratio, and whether every observation
of every track (its blobs and 3D point) and every decision came out the same.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def worker(clip: Path) -> dict:
    """Judge one clip with the ``vision`` this process imports; one JSON line."""
    sys.path.insert(0, str(HERE))
    import bench_judge  # (sets up JAX as bench_judge.py runs it)

    decisions, instants, wall, judge = bench_judge.judge_clip(clip)
    final = [d.to_json() for d in decisions if d.verdict.value in ("goal", "no_goal",
                                                                   "uncertain")]
    return {"instants": instants, "instants_per_s": instants / wall,
            "steady_instants_per_s": judge.steady_per_s,
            "cpu_ms": 1000.0 * judge.cpu_s / instants,
            "main_cpu_ms": 1000.0 * judge.main_cpu_s / instants,
            "decisions": final, "load": os.getloadavg()[0]}


def _timed(decisions: list, cpu: list[float], call, *args) -> None:
    # One call of a judge: its decisions kept, its CPU (the thread's, the process's) added.
    t0, p0, w0 = time.thread_time(), time.process_time(), time.perf_counter()
    decisions.extend(call(*args))
    cpu[0] += time.thread_time() - t0
    cpu[1] += time.process_time() - p0
    cpu[2] += time.perf_counter() - w0


def alone(base: Path, clips: list[Path]) -> None:
    """``--alone``: the judging threads of both versions on the same decoded frames."""
    import importlib
    import shutil
    import tempfile

    sys.path.insert(0, str(HERE))
    import bench_judge  # noqa: F401  (JAX set up as bench_judge.py runs it)

    tmp = Path(tempfile.mkdtemp(prefix="judge-versions-"))
    shutil.copytree(base / "vision", tmp / "vision_base",
                    ignore=shutil.ignore_patterns("__pycache__"))
    sys.path[:0] = [str(tmp), str(HERE.parent)]  # (this checkout's vision, the other's)
    modules = {}
    for name, package in (("base", "vision_base"), ("this", "vision")):
        modules[name] = (importlib.import_module(package),
                         importlib.import_module(package + "._judge"),
                         importlib.import_module(package + "._video"))

    def judged(judge, decisions):
        obs = [(tr.id, o.t_s, o.segment, o.point.position_m.tolist(),
                o.point.covariance.ravel().tolist(),
                sorted((k, b.u, b.v, b.radius_px, b.length_px, b.sigma_px, b.colour, b.edge_fit)
                       for k, b in o.blobs.items()))
               for tr in judge.tracker.history for o in tr.observations]
        return [d.to_json() for d in decisions], obs

    totals = {name: [0.0, 0.0, 0.0] for name in modules}
    instants = same = 0
    for clip in clips:
        vision, _, video = modules["this"]
        calib = vision.load_calibration(clip / "calib.json")
        sources = [video.FileSource(clip / f"{c.name}.mp4", c, k)
                   for k, c in enumerate(calib.cameras)]
        groups = list(video.synchronised(sources))
        for src in sources:
            src.close()
        judges, decisions, cpu = {}, {}, {}
        for name, (package, judge_module, _) in modules.items():
            judges[name] = judge_module.Judge(package.load_calibration(clip / "calib.json"))
            judges[name].fitter.warm_up()
            decisions[name], cpu[name] = [], [0.0, 0.0, 0.0]

        for i, group in enumerate(groups):
            for name in (("base", "this") if i % 2 == 0 else ("this", "base")):
                _timed(decisions[name], cpu[name], judges[name].feed, group)
        for name in modules:
            _timed(decisions[name], cpu[name], judges[name].finish)
            for i in range(3):
                totals[name][i] += cpu[name][i]
        alike = judged(judges["base"], decisions["base"]) == \
            judged(judges["this"], decisions["this"])
        same += alike
        n = len(groups)
        instants += n
        print(f"{clip.name:30s} judging thread base {1000 * cpu['base'][0] / n:.3f} this "
              f"{1000 * cpu['this'][0] / n:.3f} ms/instant (ratio "
              f"{cpu['this'][0] / cpu['base'][0]:.3f}); process {1000 * cpu['base'][1] / n:.3f}"
              f" / {1000 * cpu['this'][1] / n:.3f}; wall {1000 * cpu['base'][2] / n:.3f} / "
              f"{1000 * cpu['this'][2] / n:.3f}; {'the same' if alike else 'DIFFERENT'} "
              f"(load {os.getloadavg()[0]:.1f})", flush=True)
        del groups
    b, t = totals["base"], totals["this"]
    print(f"\n== {len(clips)} clips, {instants} instants ==\njudging thread: base "
          f"{1000 * b[0] / instants:.3f}, this {1000 * t[0] / instants:.3f} ms CPU per instant, "
          f"ratio {t[0] / b[0]:.3f}; the process within those calls: {1000 * b[1] / instants:.3f}"
          f" / {1000 * t[1] / instants:.3f} ms, ratio {t[1] / b[1]:.3f}; wall "
          f"{1000 * b[2] / instants:.3f} / {1000 * t[2] / instants:.3f} ms, ratio "
          f"{t[2] / b[2]:.3f}; every observation and "
          f"decision the same on {same}/{len(clips)} clips")


def run(root: Path, clip: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, __file__, "--worker", str(clip)], env=env,
                         capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{root}: judging {clip} failed: "
                         f"{(out.stderr.strip().splitlines() or ['?'])[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, help="folder holding the other version's vision")
    ap.add_argument("--clip", type=Path, action="append", default=[],
                    help="a kept clip (calib.json and the videos); repeatable")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="write every run's figures here")
    ap.add_argument("--alone", action="store_true",
                    help="the judging thread alone, both versions in one process instant by "
                         "instant on frames decoded beforehand (see above)")
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        print(json.dumps(worker(args.worker)))
        return 0
    if args.base is None or not (args.base / "vision").is_dir():
        print("bench_judge_versions: --base must name a folder holding a vision package",
              file=sys.stderr)
        return 2
    if not args.clip:
        print("bench_judge_versions: no --clip given", file=sys.stderr)
        return 2
    if args.alone:
        alone(args.base.resolve(), args.clip)
        return 0
    versions = {"base": args.base.resolve(), "this": HERE.parent}
    runs: list[dict] = []
    for rnd in range(args.rounds):
        for i, clip in enumerate(args.clip):
            order = list(versions) if (rnd + i) % 2 == 0 else list(versions)[::-1]
            for name in order:
                r = run(versions[name], clip)
                r.update(version=name, clip=clip.name, round=rnd)
                runs.append(r)
                print(f"round {rnd} {clip.name:30s} {name:4s} {r['instants_per_s']:6.1f} inst/s "
                      f"(after 0.5 s {r['steady_instants_per_s']:6.1f}) cpu "
                      f"{r['cpu_ms']:.2f} ms all threads, {r['main_cpu_ms']:.2f} judging "
                      f"(load {r['load']:.1f})", flush=True)
    report(runs, args.clip)
    if args.json:
        args.json.write_text(json.dumps(runs, indent=1))
    return 0


def report(runs: list[dict], clips: list[Path]) -> None:
    def of(name: str, clip: str, key: str) -> float:
        # A clip's figure for one version: the median over its rounds.
        vals = [r[key] for r in runs if r["version"] == name and r["clip"] == clip]
        vals = [v for v in vals if v is not None and math.isfinite(v)]
        return statistics.median(vals) if vals else math.nan

    names = [c.name for c in clips]
    print(f"\n== {len(names)} clips, {len(runs) // (2 * len(names))} rounds, interleaved ==")
    for key, label in (("instants_per_s", "instants/s"),
                       ("steady_instants_per_s", "instants/s after the first 0.5 s"),
                       ("cpu_ms", "CPU ms per instant, all threads"),
                       ("main_cpu_ms", "CPU ms per instant, the judging thread")):
        base = [of("base", c, key) for c in names]
        this = [of("this", c, key) for c in names]
        ratios = [t / b for t, b in zip(this, base, strict=True) if b > 0 and math.isfinite(t)]
        mb, mt = statistics.median(base), statistics.median(this)
        print(f"{label:40s} base median {mb:7.2f} (min {min(base):7.2f})"
              f"  this {mt:7.2f} (min {min(this):7.2f})"
              f"  ratio this/base: of the medians {mt / mb:.3f},"
              f" median per clip {statistics.median(ratios):.3f}")
    differ = []
    for c in names:
        seen = {json.dumps(r["decisions"], sort_keys=True) for r in runs if r["clip"] == c}
        if len(seen) > 1:
            differ.append(c)
    print(f"decisions (verdict, margin, crossing, frames) alike in every run: "
          f"{len(names) - len(differ)}/{len(names)} clips"
          + (f"; differ: {', '.join(differ)}" if differ else ""))


if __name__ == "__main__":
    sys.exit(main())
