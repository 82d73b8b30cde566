"""Does the judge's calibration check tell a camera's own calibration from another's?

For every kept clip (a directory with ``calib.json`` and one video per camera, as
``bench_judge.py --keep`` or ``kickopt render`` write them), each camera's background is built
as the judge builds it (5 frames 1/60 s apart), and `vision._frame_check.frame_edge_ratio` is
taken with the camera's own calibration and with every other camera's (the videos given in
the wrong order). Prints one line per clip and the ranges of both, against
``FRAME_EDGE_RATIO_MIN``.

Rerun: ``.venv/bin/python benchmarks/bench_frame_check.py /tmp/clips/*``
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from vision import load_calibration
from vision._detect import BallDetector
from vision._frame_check import FRAME_EDGE_RATIO_MIN, frame_edge_ratio
from vision._goal import GoalFrame
from vision._video import FileSource


def backgrounds(clip: Path, calibration) -> list[np.ndarray]:
    """Each camera's background luma, from 5 of its first frames 1/60 s apart."""
    goal = GoalFrame.from_calibration(calibration)
    out = []
    for k, camera in enumerate(calibration.cameras):
        spacing = max(1, int(round(camera.fps / 60.0)))
        source = FileSource(clip / f"{camera.name}.mp4", camera, k)
        frames = []
        while len(frames) < 4 * spacing + 1 and (frame := source.next()) is not None:
            frames.append(frame)
        source.close()
        detector = BallDetector(camera, goal)
        detector.initialise(frames[::spacing][:5])
        out.append(np.array(detector.bg_y))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", type=Path, nargs="+")
    args = ap.parse_args()
    own, other = [], []
    for clip in args.clips:
        calibration = load_calibration(clip / "calib.json")
        goal = GoalFrame.from_calibration(calibration)
        luma = backgrounds(clip, calibration)
        cams = calibration.cameras
        line = []
        for k, camera in enumerate(cams):
            r = frame_edge_ratio(camera, goal, luma[k])
            own.append(r)
            line.append(f"{camera.name} {r:5.2f}")
            for j, wrong in enumerate(cams):
                if j != k and (wrong.width, wrong.height) == (camera.width, camera.height):
                    r = frame_edge_ratio(wrong, goal, luma[k])
                    other.append(r)
                    line.append(f"{camera.name} as {wrong.name} {r:5.2f}")
        print(f"{clip.name:32s} " + "  ".join(line), flush=True)
    own_ok = [r for r in own if math.isfinite(r)]
    other_ok = [r for r in other if math.isfinite(r)]
    print(f"own calibration:     {len(own_ok)} cameras, ratio {min(own_ok):.2f}-{max(own_ok):.2f}"
          f" (median {np.median(own_ok):.2f}), below {FRAME_EDGE_RATIO_MIN}: "
          f"{sum(r < FRAME_EDGE_RATIO_MIN for r in own_ok)}")
    if other_ok:
        print(f"another camera's:    {len(other_ok)} cameras, ratio {min(other_ok):.2f}-"
              f"{max(other_ok):.2f} (median {np.median(other_ok):.2f}), below "
              f"{FRAME_EDGE_RATIO_MIN}: {sum(r < FRAME_EDGE_RATIO_MIN for r in other_ok)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
