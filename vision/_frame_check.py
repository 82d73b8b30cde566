"""Whether a camera's calibration matches its video: the goal frame where it puts it.

A rig whose videos are given in another order than the calibration's cameras, or a camera
that was knocked after it was calibrated, sees the ball where its calibration does not put
it: the judge follows it with one camera's wrong rays and may give a confident `no_goal`.
The posts and the bar are in every goal-line camera's view and stand out from what is behind
them (white, 12 cm wide: Law 1), so the background's luma changes across the outline of their
projection where the calibration is right, and no more there than anywhere else where it is
not.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._camera import Camera
from ._detect import _frame_outline, _frame_tubes
from ._goal import GoalFrame

# Measured on the benchmark's 88 two-camera and 18 one-camera clips (benchmarks/README.md,
# "A calibration that does not match its video"): a camera with its own calibration 1.19-6.4
# (none of 194 below 1.15), with another camera's of the same rig 0.75-1.93 (162 of 176
# below 1.15); the better camera of a rig 2.05 or more with its own calibrations, below 1.2
# in 81 of 88 rigs with the videos swapped.
FRAME_EDGE_RATIO_WARN = 1.15  # below: the camera is warned about
FRAME_EDGE_RATIO_RIG = 1.2  # no camera of a rig at or above: the rig is not the calibration's


def frame_edge_ratio(camera: Camera, goal: GoalFrame, luma: np.ndarray,
                     tubes: np.ndarray | None = None) -> float:
    """How much more the image changes across the goal frame's projected outline than across
    the same outline moved elsewhere.

    Arguments:
        camera: the calibrated camera.
        goal: the goal frame (posts and bar).
        luma: the camera's background luma, ``(height, width)``, without the ball.
        tubes: the posts' and bar's image where the calibration puts them (a detector's
            ``frame_tubes``); None: drawn here.

    Returns:
        The mean luma gradient along the outline's normal on the outline, over its median at
        the outline shifted by 1.6-3.2 % of the image width in 24 directions (about 1 where the
        frame is not there, 1.3-6 where it is); nan where less than 40 pixels of the
        outline are in the image.
    """
    if tubes is None:
        tubes = _frame_tubes(camera, goal)
    rows, cols = np.nonzero(tubes.any(axis=1))[0], np.nonzero(tubes.any(axis=0))[0]
    if len(rows) == 0:
        return float("nan")
    # Only the frame's neighbourhood, as far as the shifts below reach (the frame covers a
    # part of the image: a tenth of the work at full size).
    step = max(2, int(round(0.016 * camera.width)))
    pad = 2 * step + 8
    v0, v1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, tubes.shape[0])
    u0, u1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, tubes.shape[1])
    tubes = np.ascontiguousarray(tubes[v0:v1, u0:u1])
    luma = np.asarray(luma)[v0:v1, u0:u1]
    outline = _frame_outline(tubes) > 0
    # The outline's normal: the gradient of the blurred mask.
    mask = cv2.GaussianBlur(tubes.astype(np.float32), (7, 7), 0)
    mx, my = cv2.Sobel(mask, cv2.CV_32F, 1, 0), cv2.Sobel(mask, cv2.CV_32F, 0, 1)
    norm = np.hypot(mx, my)
    if not norm.any():
        return float("nan")
    on = outline & (norm > 0.01 * norm.max())
    vs, us = np.nonzero(on)
    if len(us) < 40:
        return float("nan")
    nx, ny = mx[on] / norm[on], my[on] / norm[on]
    image = cv2.GaussianBlur(np.asarray(luma, np.float32), (3, 3), 0)
    gx, gy = cv2.Sobel(image, cv2.CV_32F, 1, 0), cv2.Sobel(image, cv2.CV_32F, 0, 1)
    height, width = image.shape

    def across(du: int, dv: int) -> float:
        u, v = us + du, vs + dv
        ok = (u >= 0) & (u < width) & (v >= 0) & (v < height)
        if ok.sum() < 20:
            return float("nan")
        return float(np.mean(np.abs(gx[v[ok], u[ok]] * nx[ok] + gy[v[ok], u[ok]] * ny[ok])))

    shifts = [(a * step, b * step) for a in (-2, -1, 0, 1, 2) for b in (-2, -1, 0, 1, 2)
              if (a, b) != (0, 0)]
    elsewhere = np.nanmedian([across(du, dv) for du, dv in shifts])
    here = across(0, 0)
    if not (np.isfinite(here) and np.isfinite(elsewhere)):
        return float("nan")
    return here / max(elsewhere, 1e-6)


def frame_mismatch(camera: Camera, ratio: float) -> str | None:
    """A one-line warning when the goal frame is not where the camera's calibration puts it
    (`frame_edge_ratio` below `FRAME_EDGE_RATIO_WARN`), else None."""
    if not np.isfinite(ratio) or ratio >= FRAME_EDGE_RATIO_WARN:
        return None
    return (f"{camera.name}: the goal frame is not where the calibration puts it (the image "
            f"changes {ratio:.2f} times as much across the posts' and bar's outline as "
            f"elsewhere; {FRAME_EDGE_RATIO_WARN} or more where they match): check that the "
            f"videos are in the calibration's camera order and that the camera has not moved")
