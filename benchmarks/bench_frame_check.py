"""Does the judge's calibration check tell a camera's own calibration from another's?

For every kept clip (a directory with ``calib.json`` and one video per camera, as
``bench_judge.py --keep`` or ``kickopt render`` write them), each camera's background is built
as the judge builds it (5 frames 1/60 s apart), and `vision._frame_check.frame_edge_ratio` is
taken with the camera's own calibration and with every other camera's (the videos given in
the wrong order). Prints one line per clip, the ranges of both against
``FRAME_EDGE_RATIO_WARN`` (a camera warned about), and of each rig's better camera against
``FRAME_EDGE_RATIO_RIG`` (a rig that decides nothing), as given and with its videos swapped.

Rerun: ``.venv/bin/python benchmarks/bench_frame_check.py /tmp/clips/*``
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from vision import load_calibration
from vision._detect import BallDetector
from vision._frame_check import FRAME_EDGE_RATIO_RIG, FRAME_EDGE_RATIO_WARN, frame_edge_ratio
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
    own, other, rig_own, rig_swapped = [], [], [], []
    for clip in args.clips:
        calibration = load_calibration(clip / "calib.json")
        goal = GoalFrame.from_calibration(calibration)
        luma = backgrounds(clip, calibration)
        cams = calibration.cameras
        line, swapped = [], []
        for k, camera in enumerate(cams):
            r = frame_edge_ratio(camera, goal, luma[k])
            own.append(r)
            line.append(f"{camera.name} {r:5.2f}")
            for j, wrong in enumerate(cams):
                if j != k and wrong.image_size == camera.image_size:
                    r = frame_edge_ratio(wrong, goal, luma[k])
                    other.append(r)
                    swapped.append(r)
                    line.append(f"{camera.name} as {wrong.name} {r:5.2f}")
        if len(cams) == 2:
            rig_own.append(max(own[-2:]))
            if len(swapped) == 2:
                rig_swapped.append(max(swapped))
        print(f"{clip.name:32s} " + "  ".join(line), flush=True)

    def summary(label, values, threshold):
        ok = [r for r in values if math.isfinite(r)]
        if ok:
            print(f"{label:34s} {len(ok):4d}, ratio {min(ok):.2f}-{max(ok):.2f} (median "
                  f"{np.median(ok):.2f}), below {threshold}: {sum(r < threshold for r in ok)}")

    summary("cameras, own calibration:", own, FRAME_EDGE_RATIO_WARN)
    summary("cameras, another camera's:", other, FRAME_EDGE_RATIO_WARN)
    summary("rigs' better camera, as given:", rig_own, FRAME_EDGE_RATIO_RIG)
    summary("rigs' better camera, swapped:", rig_swapped, FRAME_EDGE_RATIO_RIG)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
