"""Re-encode kept clips with other compression (and tone), to judge them again.

The acceptance clips come from another renderer with its own compression. This takes clips
kept by ``bench_judge.py --keep DIR`` and writes copies whose videos are decoded and encoded
again, at another H.264 quality (``--crf``), with MPEG-4 part 2 instead (``--codec mpeg4``),
and optionally with another tone curve (``--gamma``: the camera's response), so that
``bench_judge.py --clip`` can judge them against the same truth. A second generation of
compression is harsher than one at the same quality: the figures are a bound.

Usage:
    python benchmarks/recompress.py --crf 34 --out /tmp/rig/crf34 /tmp/rig/line/2cam-240-*
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import av
import numpy as np

from vision import load_calibration
from vision._render import VideoWriter


def recompress(clip: Path, out: Path, crf: int, codec: str, gamma: float) -> None:
    """Write ``clip`` again into ``out`` with its videos re-encoded.

    Arguments:
        clip: a kept clip's folder (``calib.json``, one video per camera, the truth files).
        out: the new folder (made; files in it replaced).
        crf: H.264 constant rate factor (MPEG-4: its quantiser is ``crf // 6``).
        codec: ``"libx264"`` or ``"mpeg4"``.
        gamma: the tone curve applied to every frame (1: none), ``255 (x / 255) ** gamma``.
    """
    calibration = load_calibration(clip / "calib.json")
    out.mkdir(parents=True, exist_ok=True)
    lut = np.clip(np.rint(255.0 * (np.arange(256) / 255.0) ** gamma), 0, 255).astype(np.uint8)
    for cam in calibration.cameras:
        src = next(clip.glob(f"{cam.name}.*"))
        writer = VideoWriter(out / src.name, cam.fps, cam.image_size, crf, codec)
        try:
            with av.open(str(src)) as container:
                for frame in container.decode(video=0):
                    bgr = frame.to_ndarray(format="bgr24")
                    writer.write(lut[bgr] if gamma != 1.0 else bgr)
        except BaseException:
            writer.abort()
            raise
        writer.close()
    for path in clip.iterdir():
        if path.is_file() and path.suffix not in (".mp4", ".mkv", ".avi"):
            shutil.copy2(path, out / path.name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clips", type=Path, nargs="+", help="kept clips' folders")
    ap.add_argument("--out", type=Path, required=True, help="folder for the new clips")
    ap.add_argument("--crf", type=int, default=34, help="H.264 quality, 0-51 (default 34)")
    ap.add_argument("--codec", choices=("libx264", "mpeg4"), default="libx264")
    ap.add_argument("--gamma", type=float, default=1.0, help="tone curve exponent, 0.3-3")
    args = ap.parse_args()
    if not 0 <= args.crf <= 51:
        ap.error(f"--crf must be 0-51, got {args.crf}")
    if not 0.3 <= args.gamma <= 3.0:
        ap.error(f"--gamma must be 0.3-3, got {args.gamma}")
    for clip in args.clips:
        recompress(clip, args.out / clip.name, args.crf, args.codec, args.gamma)
        print(f"{clip.name}: written to {args.out / clip.name}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
