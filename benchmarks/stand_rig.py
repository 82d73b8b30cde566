"""Render kept clips' kicks again as seen from a stand: two cameras 25-35 m away, high up,
long lenses (poses unlike either of ``kickopt render``'s rigs), for ``bench_judge.py --clip``.

Each kept clip's ``track.csv`` (its true 3D path) is rendered with ``kickopt render --track``
through a calibration of two such cameras (positions jittered by up to 2 m, fields of view
20-26 degrees, 1280x720 at 240 frames/s). The scene's keeper, decoys and players are not
drawn (a given track has none); the truth is the track's.

Usage:
    python benchmarks/stand_rig.py --out /tmp/stand /tmp/rig/line/2cam-240-shot-501 ...
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from vision import load_calibration
from vision._calibration import Camera, save_calibration
from vision._camera import intrinsics, look_at

# Nominal stand positions (pitch frame, m) and horizontal fields of view (degrees).
STAND = (((-18.0, -21.0, 11.0), 24.0), ((15.0, -25.0, 13.0), 22.0))


def stand_cameras(rng: np.random.Generator) -> tuple[Camera, ...]:
    """Two stand cameras looking at the goal mouth, jittered by ``rng``."""
    cams = []
    for k, (position, fov_deg) in enumerate(STAND):
        p = np.array(position) + rng.uniform(-2.0, 2.0, 3)
        rvec, tvec = look_at(p, (rng.uniform(-0.5, 0.5), 0.0, 1.0))
        K = intrinsics((1280, 720), fov_deg + rng.uniform(-2.0, 2.0))
        cams.append(Camera(f"cam{k}", (1280, 720), K, np.zeros(5), rvec, tvec, 240.0, 0.0))
    return tuple(cams)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", type=Path, nargs="+", help="kept clips' folders")
    ap.add_argument("--out", type=Path, required=True, help="folder for the new clips")
    ap.add_argument("--seed", type=int, default=7, help="poses' random seed")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    for k, clip in enumerate(args.clips):
        out = args.out / clip.name
        out.mkdir(parents=True, exist_ok=True)
        calib = replace(load_calibration(clip / "calib.json"), cameras=stand_cameras(rng))
        save_calibration(calib, out / "rig.json")
        done = subprocess.run([sys.executable, "-m", "kickopt", "render", "--track",
                               str(clip / "track.csv"), "--calibration", str(out / "rig.json"),
                               "--out", str(out), "--seed", str(2000 + k)],
                              capture_output=True, text=True)
        if done.returncode:
            print(f"{clip.name}: {done.stderr.strip()}", file=sys.stderr)
            return done.returncode
        print(f"{clip.name}: written to {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
