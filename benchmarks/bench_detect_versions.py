"""The detector's calls, this checkout's ``vision`` against another version's, call by call on
the same state: each kept clip is judged by the other version, and at every call of the named
``BallDetector`` methods or ``vision._detect`` functions the call is made by both versions
with the same arguments on the same detector (its background and masks as the judge has them
then), in turn (their order swapped every call), each timed by ``time.thread_time``; their
results are compared exactly (every value and its type, arrays byte for byte).

    mkdir -p /tmp/base && git archive main vision | tar -x -C /tmp/base
    .venv/bin/python benchmarks/bench_detect_versions.py --base /tmp/base \\
        --calls BallDetector.measure,enclosing_fit \\
        $(ls -d /tmp/rig/line/2cam-240-* | awk 'NR%8==1' | sed 's/^/--clip /')

Printed: each call's count, its CPU per call with either version, their ratio and how many
results differ; ``BallDetector.measure`` is told apart by kind (``search``: a search
candidate, no expected radius; ``coarse``; ``precise``: near the goal). Only calls without
side effects on the detector compare fairly (``measure``, ``search``, ``_visible_edges``,
the module's functions; not ``update_background``, which would blend each frame twice); a
call that makes other named calls inside it counts their doubled work too.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _flat(value):
    # A result as comparable data: arrays by dtype, shape and bytes, everything else by repr
    # (so that a float where numpy's float64 was counts as a difference).
    import numpy as np

    if value is None:
        return None
    if isinstance(value, (tuple, list)):
        return tuple(_flat(v) for v in value)
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if dataclasses.is_dataclass(value):
        return _flat(dataclasses.astuple(value))
    return repr(value)


def _label(name: str, args: tuple, kwargs: dict) -> str:
    if not name.endswith(".measure"):
        return name
    expected = args[5] if len(args) > 5 else kwargs.get("expected_radius_px")
    precise = args[6] if len(args) > 6 else kwargs.get("precise", True)
    return f"{name} {'search' if expected is None else 'precise' if precise else 'coarse'}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True,
                    help="folder holding the other version's vision (it judges the clips)")
    ap.add_argument("--calls", default="BallDetector.measure",
                    help="comma-separated: BallDetector.NAME or a vision._detect function")
    ap.add_argument("--clip", type=Path, action="append", default=[],
                    help="a kept clip (calib.json and the videos); repeatable")
    args = ap.parse_args()
    if not (args.base / "vision").is_dir() or not args.clip:
        print("bench_detect_versions: --base must hold a vision package, and a --clip is needed",
              file=sys.stderr)
        return 2
    # The other version is imported as ``vision`` (it judges); this one as ``vision_this``.
    tmp = Path(tempfile.mkdtemp(prefix="detect-versions-"))
    shutil.copytree(HERE.parent / "vision", tmp / "vision_this",
                    ignore=shutil.ignore_patterns("__pycache__"))
    sys.path[:0] = [str(args.base.resolve()), str(tmp), str(HERE)]
    import bench_judge  # noqa: F401  (JAX set up as bench_judge.py runs it)
    import vision_this._detect as this

    import vision
    from vision import _detect as base
    from vision import _judge, _video

    stats: dict[str, list[int]] = {}
    count = [0]

    def dual(name: str):
        method = name.startswith("BallDetector.")
        attr = name.split(".")[-1]
        owner_b, owner_t = (base.BallDetector, this.BallDetector) if method else (base, this)
        f_base, f_this = getattr(owner_b, attr), getattr(owner_t, attr)

        def call(*a, **k):
            count[0] += 1
            results, spent = [None, None], [0, 0]
            for which in ((0, 1) if count[0] % 2 else (1, 0)):
                if which == 1 and method:  # (this version's methods on the same detector)
                    cls, a[0].__class__ = a[0].__class__, this.BallDetector
                t0 = time.thread_time_ns()
                try:
                    results[which] = (f_base if which == 0 else f_this)(*a, **k)
                finally:
                    spent[which] = time.thread_time_ns() - t0
                    if which == 1 and method:
                        a[0].__class__ = cls
            s = stats.setdefault(_label(name, a, k), [0, 0, 0, 0])
            s[0] += 1
            s[1] += spent[0]
            s[2] += spent[1]
            s[3] += _flat(results[0]) != _flat(results[1])
            return results[0]

        setattr(owner_b, attr, call)

    for name in args.calls.split(","):
        dual(name.strip())
    for clip in args.clip:
        calib = vision.load_calibration(clip / "calib.json")
        sources = [_video.FileSource(clip / f"{c.name}.mp4", c, k)
                   for k, c in enumerate(calib.cameras)]
        groups = list(_video.synchronised(sources))
        for src in sources:
            src.close()
        judge = _judge.Judge(calib)
        judge.fitter.warm_up()
        for group in groups:
            judge.feed(group)
        judge.finish()
        print(f"{clip.name}: judged", flush=True)
    print(f"\n== {len(args.clip)} clips ==")
    for label, (n, t_base, t_this, differ) in stats.items():
        print(f"{label:36s} calls {n:6d}  base {t_base / n / 1e3:8.1f} us  this "
              f"{t_this / n / 1e3:8.1f} us  ratio {t_this / max(t_base, 1):.3f}  "
              f"results differ {differ}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
