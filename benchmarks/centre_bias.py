"""The detector's centre bias towards the ball's lit side, on kept clips of the judge's plan.

For every clip of ``bench_judge.py``'s plan kept under ``--keep`` (rendered there by
``bench_judge.py --keep DIR``), the clip is judged as ``kickopt judge`` does and each camera's
blobs of the followed ball in the air (centre 0.3 m up or more, measured to 2 px or better at
0.8 of the true radius or more) are compared with the truth's projection: the median offset
along the image direction of the sun (the renderer's light, known from the scene) and across
it, in ball radii. A bias the same in every frame of a camera is what the fit cannot average
out (``vision._fit.CENTRE_BIAS_RADII``).

Rerun: ``.venv/bin/python benchmarks/centre_bias.py --keep /tmp/rig/corners --rig corners``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_judge import RIGS, build, judge_clip, plan  # noqa: E402

from vision._camera import apparent_radius_px, project  # noqa: E402
from vision._path import BallPath  # noqa: E402


def offsets(clip: Path, sun: np.ndarray) -> dict[int, np.ndarray]:
    """Per camera: rows of (along the light, across it) offsets in radii, one per blob."""
    _, _, _, judge = judge_clip(clip)
    path = BallPath.from_csv((clip / "track.csv").read_text())
    sun = sun / np.linalg.norm(sun)
    out: dict[int, list] = {}
    for track in judge.tracker.history:
        for o in track.observations:
            for k, b in o.blobs.items():
                cam = judge.cameras[k]
                p = np.asarray(path.position_at(o.frame_times[k]), float).reshape(1, 3)
                if p[0, 2] < 0.3:
                    continue
                uv = project(cam, p)[0]
                r = float(apparent_radius_px(cam, p, judge.goal.ball_radius_m)[0])
                if b.sigma_px > 2.0 or b.radius_px < 0.8 * r:
                    continue
                light = project(cam, p + judge.goal.ball_radius_m * sun[None])[0] - uv
                n = float(np.linalg.norm(light))
                if n < 1e-6:
                    continue  # the light along the line of sight: no direction in the image
                light /= n
                d = np.array([b.u - uv[0], b.v - uv[1]])
                out.setdefault(k, []).append((float(d @ light) / r,
                                              float(d[1] * light[0] - d[0] * light[1]) / r))
    return {k: np.array(v) for k, v in out.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, required=True, help="the kept clips' directory")
    ap.add_argument("--rig", choices=RIGS, default="line")
    ap.add_argument("--only", default="2cam-240", help="the plan's group")
    args = ap.parse_args()
    along, across = [], []
    for group, family, seed, kwargs, decoys in plan(False):
        if group != args.only:
            continue
        scene = build(family, seed, kwargs, decoys, args.rig)
        clip = args.keep / f"{group}-{family}-{seed}"
        if not (clip / "truth.json").exists():
            continue
        for k, rows in sorted(offsets(clip, np.asarray(scene.look.sun_direction, float)).items()):
            if len(rows) < 5:
                continue
            a, c = float(np.median(rows[:, 0])), float(np.median(rows[:, 1]))
            along.append(a)
            across.append(c)
            print(f"{clip.name:28s} cam{k} blobs {len(rows):4d} median offset along the light "
                  f"{a:+.3f} radii, across {c:+.3f}", flush=True)
    if along:
        a, c = np.array(along), np.array(across)
        print(f"{len(a)} clip-cameras: along the light median {np.median(a):+.3f}, RMS "
              f"{math.sqrt(np.mean(a * a)):.3f}, max |{np.max(np.abs(a)):.3f}| radii; across "
              f"RMS {math.sqrt(np.mean(c * c)):.3f}; both, per image axis "
              f"{math.sqrt(np.mean(a * a + c * c) / 2):.3f} radii")
    return 0


if __name__ == "__main__":
    sys.exit(main())
