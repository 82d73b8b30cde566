"""Ball detection in one camera: background subtraction, blobs, sub-pixel measurement.

Everything is vectorised OpenCV/numpy on small images: a *search* over the whole frame at a
reduced scale (chosen from the calibration so that the smallest ball the camera can show is
still a few pixels wide), and a full-resolution *measurement* inside a region of interest
around a predicted position. The foreground is the difference from a background model in
luma and chroma (a white ball in shadow differs from grass in colour, a red panel in luma);
a pixel that is only darker than the background by a common factor in all three planes is a
shadow and is not foreground. A blurred ball is a streak (a disc swept along its motion): its
centre is the exposure's middle, its width the ball's diameter.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from ._calibration import Camera
from ._camera import apparent_radius_px, pixel_rays, project
from ._goal import GoalFrame
from ._linalg import dgesv
from ._video import Frame

# The second threshold of a blob, relative to its own 90th-percentile strength: it trims the
# colour that compression smears round a moving ball.
ADAPTIVE = 0.25
# Chroma threshold (|dU| + |dV|, grey levels): above compression's chroma noise near a moving
# ball (8-16 measured at CRF 20-28), below a ball's colour against grass (40-60).
CHROMA_T = 24.0
# The frame's brightness relative to the background, on this grid of pixels (px): a camera's
# gain, the sun behind a cloud, an auto-exposure step move the whole image by a common factor
# faster than the background follows; differences are taken against the background so scaled.
GAIN_GRID_PX = 24
# The background is used as it is while the light's change moves the typical background
# level by less than this fraction of the luma threshold: such a change is absorbed by the
# threshold, and compressed video updates a slowly changing image block by block (static
# blocks keep the old light for a while), so scaling the background would only make them
# differ.
GAIN_TOLERANCE = 0.5
# Black's luma code: the judge's frames are limited-range video (ITU-R BT.601/709: black 16,
# white 235), what H.264's yuv420p carries and OpenCV's YUV_I420 conversion gives. A change
# of the light scales the gamma-encoded signal (a power law keeps ratios) above black.
BLACK_DN = 16.0
# Located edge points seen against the ground this close to a low ball's contact point (in
# ball radii) are left out of the edge fit: the ball's shadow and the contact's shade lie
# there, and the edge found is theirs, outside the silhouette (benchmarks/README.md, Round 9).
# Two radii hold a sphere's whole shadow for a sun 53 degrees up or higher (its far end at
# r cot(s / 2) from the contact point); a lower sun's lies further out along one direction.
GROUND_REACH_RADII = 2.0
# What an edge point on the ball's shaded side (its outward normal away from the light) that
# lies inside the fitted disc weighs in the edge fit, relative to the rest: the shading fades
# into a background of its colour there, and the edge located lies inside the silhouette by
# up to 4 px, never outside (benchmarks/README.md, Round 11). Not zero: a true edge point
# there lies inside by its noise half the time, and dropping those lets the lit side's
# outward noise push the disc away from the light (measured: 0.02 -> 0.03 radii median
# offset); 0.2-0.5 measure alike.
SHADED_INSIDE_WEIGHT = 0.3
# The lit side's edge places the centre along the light only as well as the disc's radius is
# known (a disc too small by dr sits dr towards the light): the refit with the lit side
# counting more is made where the predicted radius's standard error is below this, a half
# of the half pixel that compression and noise leave in any centre (px). A ball followed by
# two cameras has its depth to centimetres (0.01-0.05 px of radius); one seen by one camera
# alone, or a candidate not yet followed, has not (a lone camera's 60 fps clip: radius 11.1
# px predicted, 14.1 true, the refit 0.7 px worse, at a stated 0.06 px: the tracker gives
# none there; benchmarks/README.md, Round 11).
LIT_REFIT_RADIUS_SIGMA_PX = 0.25
# The share of a partly hidden ball's edge points (those not on the frame's outline) that the
# disc placed from the prediction, or beyond the blob's radius from its centroid, must run
# through: what is left of such a ball's outline is the arc it shows, which the disc of its
# radius runs through nearly whole (line rig, the bar clip's camera 0 behind the bar and the
# near post: 89-100 % of 10-28 points); a disc that leaves a third of them out runs through
# something else beside the frame (the stress clips' ball at rest beside the near post, the
# white line and a shadow in its blob: 8 of 13), which main's fit from the centroid alone
# does not take either (benchmarks/README.md, "A partly hidden ball's arc").
HIDDEN_ARC_SHARE = 0.75
# How many pixels, as a share of the ball's area, may differ from the background by more than
# EMPTY_THRESHOLD_SHARE of the detector's thresholds where the ball could be and nothing is
# (`BallDetector.shows_background`): compression noise and grain. Measured on the recompressed
# 2cam-240 clips (benchmarks/README.md, "Another camera's empty view"): a ball faded by
# compression below the detector's thresholds reads 0.54-1.3 of its area over half of them
# (crf34 shot-2002), over the whole thresholds 0-0.07; a ghost track's projections into the
# camera that did not see it read 0-0.03 over half (mp4g wide-502, 24 of 29 instants).
BACKGROUND_SHARE = 0.08
EMPTY_THRESHOLD_SHARE = 0.5


@dataclass
class Blob:
    """A ball candidate in one image.

    Attributes:
        u, v: centre (the middle of a motion streak), px.
        radius_px: half the blob's width across its motion, px.
        length_px: streak length along the motion beyond the disc (0 when still), px.
        angle_rad: direction of the streak in the image.
        area_px: filled area, px^2.
        fill: foreground area over the area of the disc or streak its size implies.
        contrast: mean foreground strength, grey levels.
        clipped: the blob touches the image border or its search window.
        near_frame: the blob overlaps the image of a post or the bar (it may be cut by it).
        sigma_px: the centre's standard error, px.
    """

    u: float
    v: float
    radius_px: float
    length_px: float
    angle_rad: float
    area_px: float
    fill: float
    contrast: float
    clipped: bool
    near_frame: bool
    sigma_px: float
    colour: tuple[float, float] = (128.0, 128.0)  # mean chroma (U, V) inside the blob
    # The centre is where a disc of the predicted radius runs through the visible edge (the
    # blob may be a part of the ball: its own size says little then).
    edge_fit: bool = False


def _frame_mask(tubes: np.ndarray) -> np.ndarray:
    # Pixels showing a post or the bar (dilated): a ball touching them may be partly hidden.
    return cv2.dilate(tubes, np.ones((5, 5), np.uint8))


def _frame_outline(tubes: np.ndarray) -> np.ndarray:
    """The pixels within 2 px of the outline of the posts' and the bar's image.

    The frame is part of the background: where it hides the ball (a nearer post) or has the
    ball's colour (a white post behind a white ball), the ball's blob ends at the frame's
    outline, and that end passes the detector's edge test (ball inside, background outside)
    without being the ball's edge. A ball seen whole in front of a post crosses this band at
    two places only.

    Arguments:
        tubes: the posts' and the bar's image (`_frame_tubes`), or a part of it."""
    k = np.ones((5, 5), np.uint8)
    return cv2.subtract(cv2.dilate(tubes, k), cv2.erode(tubes, k))


def _frame_tubes(camera: Camera, goal: GoalFrame) -> np.ndarray:
    mask = np.zeros((camera.height, camera.width), np.uint8)
    r = goal.post_radius_m
    for ax, ay in goal.post_axes_xy_m:
        pts = np.array([[ax, ay, z] for z in np.linspace(0.0, goal.top_m, 24)])
        _draw_tube(mask, camera, pts, r)
    by, bz = goal.bar_axis_yz_m
    pts = np.array([[x, by, bz] for x in np.linspace(-goal.outer_half_width_m,
                                                      goal.outer_half_width_m, 48)])
    _draw_tube(mask, camera, pts, r)
    return mask


def _frame_depths(camera: Camera, goal: GoalFrame) -> tuple[np.ndarray, np.ndarray]:
    """Each post's and the bar's image told by how far the part is from the camera: the
    depth along the optical axis of the nearest part whose outline (`_frame_outline`'s band,
    drawn for each part alone) holds a pixel, and of the nearest part whose image or its band
    does, m (inf elsewhere).

    A part of the frame nearer than the ball hides it: the ball's blob ends along that part's
    outline (also where the part's image lies over another's: the bar before the far post,
    seen along the goal line), and nothing of the ball is seen over the part's image. A part
    behind the ball hides nothing, and where the blob ends along its outline the edge test
    (ball inside, background outside) tells the ball's edge from the ball going on unseen
    over a post of its colour.

    Returns:
        ``(outline_m, image_m)``: float32 images of the camera's size.
    """
    r = goal.post_radius_m
    parts = [np.array([[ax, ay, z] for z in np.linspace(0.0, goal.top_m, 24)])
             for ax, ay in goal.post_axes_xy_m]
    by, bz = goal.bar_axis_yz_m
    parts.append(np.array([[x, by, bz] for x in np.linspace(-goal.outer_half_width_m,
                                                              goal.outer_half_width_m, 48)]))
    outline = np.full((camera.height, camera.width), np.inf, np.float32)
    image = outline.copy()
    k = np.ones((5, 5), np.uint8)
    for pts in parts:
        depth = np.full_like(outline, np.inf)
        _draw_tube(depth, camera, pts, r, depth_values=True)
        # (Within the part's image's box and the band's reach.)
        x, y, w, h = cv2.boundingRect(np.isfinite(depth).astype(np.uint8))
        if w == 0 or h == 0:
            continue
        box = (slice(max(y - 3, 0), y + h + 3), slice(max(x - 3, 0), x + w + 3))
        part = depth[box]
        band = _frame_outline(np.isfinite(part).astype(np.uint8)) > 0
        # (The part's depth within 2 px: a minimum over 5 x 5, the band's reach.)
        near = cv2.erode(part, k)
        np.minimum(outline[box], np.where(band, near, np.inf), out=outline[box])
        np.minimum(image[box], near, out=image[box])
    return outline, image


def _draw_tube(mask, camera, points, radius, depth_values: bool = False):
    # A tube's image drawn into ``mask``: 255, or with ``depth_values`` each segment's depth
    # (m, the mean of its ends').
    depth = points @ camera.R[2] + camera.tvec[2]
    ok = depth > 0.1
    if ok.sum() < 2:
        return
    px = project(camera, points[ok])
    width = np.maximum(camera.focal_px * radius / depth[ok], 1.0)
    seg_depth = 0.5 * (depth[ok][1:] + depth[ok][:-1])
    for k in range(len(px) - 1):
        a, b = px[k], px[k + 1]
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            continue
        if max(abs(a).max(), abs(b).max()) > 1e5:
            continue
        value = float(seg_depth[k]) if depth_values else 255
        cv2.line(mask, tuple(int(round(c)) for c in a), tuple(int(round(c)) for c in b), value,
                 int(math.ceil(2 * width[k] + 2)))


def radius_range_px(camera: Camera, goal: GoalFrame, approach_m: float = 12.0):
    """The smallest and largest radius the ball can have in this camera's image, px, over
    the region where the judge follows it (in front of the goal, in it, over it)."""
    xs = np.linspace(-goal.outer_half_width_m - 2.0, goal.outer_half_width_m + 2.0, 7)
    ys = np.linspace(-approach_m, goal.depth_m, 7)
    zs = np.linspace(goal.ball_radius_m, goal.top_m + 2.0, 4)
    pts = np.array([(x, y, z) for x in xs for y in ys for z in zs])
    depth = pts @ camera.R[2] + camera.tvec[2]
    pts = pts[depth > 0.5]
    px = project(camera, pts)
    inside = ((px[:, 0] >= 0) & (px[:, 0] < camera.width) & (px[:, 1] >= 0)
              & (px[:, 1] < camera.height))
    pts = pts[inside] if inside.any() else pts
    radii = apparent_radius_px(camera, pts, goal.ball_radius_m)
    radii = radii[np.isfinite(radii)]
    if len(radii) == 0:
        return 2.0, 50.0
    return float(radii.min()), float(radii.max())


class BallDetector:
    """Background model and ball measurement for one camera.

    Arguments:
        camera: the calibrated camera.
        goal: the goal frame (for the post and bar mask and the ball's sizes).
    """

    def __init__(self, camera: Camera, goal: GoalFrame):
        self.camera = camera
        self.goal = goal
        self.r_min, self.r_max = radius_range_px(camera, goal)
        # Search scale: the smallest ball stays at least 2 px in radius.
        self.scale = int(max(1, min(8, 2 ** math.floor(math.log2(max(self.r_min / 2.0, 1.0))))))
        self.frame_tubes = _frame_tubes(camera, goal)
        self.frame_mask = _frame_mask(self.frame_tubes)
        self.frame_outline = _frame_outline(self.frame_tubes)
        self.frame_outline_depth_m, self.frame_image_depth_m = _frame_depths(camera, goal)
        self.noise_dn = 2.0
        self.threshold = 14.0
        self.chroma_threshold = CHROMA_T
        self._bg: list[np.ndarray] | None = None  # float32 accumulators y, u, v
        self._bg8: list[np.ndarray] | None = None  # their uint8 images
        self._sat8: np.ndarray | None = None  # chroma saturation of the background (half res)
        self._grey8: np.ndarray | None = None  # grey (128) of the chroma planes' size
        self._small8: list[np.ndarray] | None = None  # y, u, v at the search scale
        self._band = 0
        self._gain_key: tuple | None = None
        self._gain = 1.0

    # ------------------------------------------------------------------------ background

    @property
    def ready(self) -> bool:
        """Whether the background model exists."""
        return self._bg is not None

    @property
    def bg_y(self) -> np.ndarray:
        """The background's luma (float32)."""
        return self._bg[0]

    def initialise(self, frames: list[Frame]) -> None:
        """Background from the per-pixel median of a few frames (a moving ball is removed)."""
        planes = [pixel_median([f.y for f in frames]), pixel_median([f.u for f in frames]),
                  pixel_median([f.v for f in frames])]
        self._bg = [p.astype(np.float32, copy=False) for p in planes]
        if len(frames) >= 2:
            # Robust noise of one frame: the MAD of a difference of two, over sqrt(2).
            mad = difference_mad(frames[0].y, frames[1].y)
            self.noise_dn = max(1.4826 * mad / math.sqrt(2.0), 0.5)
        self.threshold = max(12.0, 5.0 * self.noise_dn)
        self.chroma_threshold = max(CHROMA_T, 3.0 * self.noise_dn)
        self._bg8 = [cv2.convertScaleAbs(p) for p in self._bg]
        self._refresh(0, self.camera.height)

    def _refresh(self, row0: int, row1: int) -> None:
        # uint8 copies, chroma saturation and the search-scale images of a band of rows.
        s = self.scale
        h0, h1 = row0 // 2, (row1 + 1) // 2
        # (Each written in place: a band of rows of an image is one contiguous block.)
        for k, plane in enumerate(self._bg):
            lo, hi = (row0, row1) if k == 0 else (h0, h1)
            cv2.convertScaleAbs(plane[lo:hi], dst=self._bg8[k][lo:hi])
        if self._sat8 is None:
            self._sat8 = np.zeros_like(self._bg8[1])
        if self._grey8 is None:
            self._grey8 = np.full_like(self._bg8[1], 128)
        # |U - 128| + |V - 128|, saturated at 255 (OpenCV's uint8 arithmetic does both).
        grey = self._grey8[h0:h1]
        cv2.add(cv2.absdiff(self._bg8[1][h0:h1], grey), cv2.absdiff(self._bg8[2][h0:h1], grey),
                dst=self._sat8[h0:h1])
        width, height = self.camera.width // s, self.camera.height // s
        if self._small8 is None:
            self._small8 = [np.zeros((height, width), np.uint8) for _ in range(3)]
        # The band's rows of the search images (whole blocks of s rows).
        r0, r1 = row0 // s, min(-(-row1 // s), height)
        if r1 <= r0:
            return
        full = (slice(r0 * s, r1 * s), slice(0, width * s))
        half = (slice(r0 * s // 2, r1 * s // 2), slice(0, width * s // 2))
        for k, (plane, sl) in enumerate(((self._bg8[0], full), (self._bg8[1], half),
                                         (self._bg8[2], half))):
            cv2.resize(plane[sl], (width, r1 - r0), dst=self._small8[k][r0:r1],
                       interpolation=cv2.INTER_AREA)

    def update_background(self, frame: Frame, freeze: list[tuple[float, float, float]],
                          alpha: float, bands: int = 4) -> None:
        """Blend a frame into one band of the background (the bands take turns), except
        around ``freeze`` circles ``(u, v, radius_px)`` (the tracked ball: a ball at rest
        must stay foreground)."""
        height = self.camera.height
        band = self._band % bands
        self._band += 1
        row0 = (band * height // bands) & ~1
        row1 = height if band == bands - 1 else ((band + 1) * height // bands) & ~1
        mask = np.full((row1 - row0, self.camera.width), 255, np.uint8)
        for u, v, rad in freeze:
            if np.isfinite(u) and np.isfinite(v):
                cv2.circle(mask, (int(round(u)), int(round(v - row0))), int(rad) + 4, 0, -1)
        cv2.accumulateWeighted(frame.y[row0:row1], self._bg[0][row0:row1], alpha, mask)
        half = np.ascontiguousarray(mask[::2, ::2])
        h0, h1 = row0 // 2, row0 // 2 + half.shape[0]
        cv2.accumulateWeighted(frame.u[h0:h1], self._bg[1][h0:h1], alpha, half)
        cv2.accumulateWeighted(frame.v[h0:h1], self._bg[2][h0:h1], alpha, half)
        self._refresh(row0, row1)

    def gain(self, frame: Frame) -> float:
        """The frame's brightness over the background's (1.0 within ``GAIN_TOLERANCE``).

        The median ratio of their luma above black (``BLACK_DN``) on a coarse grid: the
        ball, players and shadows cover a small part of the frame, so the median is the
        grass's and the goal's, which the light and the camera's gain scale together."""
        key = (frame.index, frame.t_s, id(frame.y))
        if self._gain_key == key:
            return self._gain
        g = GAIN_GRID_PX
        gain = _gain_of(frame.y[g // 2::g, g // 2::g], self._bg8[0][g // 2::g, g // 2::g], 50,
                        self.threshold)
        self._gain_key, self._gain = key, gain
        return gain

    def shows_background(self, frame: Frame, u: float, v: float, ball_radius_px: float,
                         reach_px: float = 0.0) -> bool:
        """Whether the ball, of the given radius with its centre anywhere within ``reach_px``
        of a point, would show there and nothing does: no more of the disc about the point
        that it could cover differs from the background (in brightness or colour) than
        ``BACKGROUND_SHARE`` of the ball's own area.

        False where it cannot tell: the disc not wholly inside the image, or a post or the
        bar over half of it (which may hide a ball behind it).

        Arguments:
            frame: the frame.
            u, v: the point, px.
            ball_radius_px: the ball's radius there, px.
            reach_px: how far from the point its centre may be, px.
        """
        width, height = self.camera.image_size
        r = max(float(ball_radius_px), 2.0) + max(float(reach_px), 0.0)
        if not (np.isfinite(u) and np.isfinite(v) and r <= u < width - r and r <= v < height - r):
            return False
        x0, y0 = int(u - r) & ~1, int(v - r) & ~1
        x1, y1 = min((int(u + r) + 3) & ~1, width), min((int(v + r) + 3) & ~1, height)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        disc = (xx + 0.5 - u) ** 2 + (yy + 0.5 - v) ** 2 <= r * r
        seen = disc & (self.frame_mask[y0:y1, x0:x1] == 0)
        if seen.sum() < 0.5 * disc.sum():
            return False
        # The light here, as :meth:`measure` takes it, from a window of three times the disc
        # (mostly grass or goal: a ball filling the disc would set the ratio itself).
        g0, g1 = max(int(u - 3 * r), 0), max(int(v - 3 * r), 0)
        gain = _gain_of(frame.y[g1:int(v + 3 * r) + 1:3, g0:int(u + 3 * r) + 1:3],
                        self._bg8[0][g1:int(v + 3 * r) + 1:3, g0:int(u + 3 * r) + 1:3], 30,
                        self.threshold)
        y = frame.y[y0:y1, x0:x1]
        cs = (slice(y0 // 2, y1 // 2), slice(x0 // 2, x1 // 2))
        by = self._bg8[0][y0:y1, x0:x1]
        by, bu, bv = _scaled((by, self._bg8[1][cs], self._bg8[2][cs]), gain)
        chroma = cv2.add(cv2.absdiff(frame.u[cs], bu), cv2.absdiff(frame.v[cs], bv))
        chroma = cv2.resize(chroma, (x1 - x0, y1 - y0), interpolation=cv2.INTER_NEAREST)
        # (Half the detector's thresholds: a ball that compression has faded into the grass
        # below them still shows, crf34 shot-2002.)
        changed = ((cv2.absdiff(y, by) > EMPTY_THRESHOLD_SHARE * self.threshold)
                   | (chroma > EMPTY_THRESHOLD_SHARE * self.chroma_threshold))
        area = math.pi * max(float(ball_radius_px), 2.0) ** 2
        return bool(np.count_nonzero(changed[seen]) < BACKGROUND_SHARE * area)

    def _visible_edges(self, frame: Frame, contour: np.ndarray, gx0: int, gy0: int,
                       x0: int, y0: int, t_y: float, t_c: float, gain: float = 1.0):
        """Which outline points are the ball's true edge, and where that edge is.

        A point is the edge when the ball's colour just inside differs from the background
        just outside, and the outside is background indeed (else the ball may go on unseen,
        a shaded side a little less bright than the threshold). The outline of a thresholded
        blob lies inside a blurred edge by an amount that depends on the contrast; the edge
        itself is where the frame is half way from the background to the ball (a symmetric
        blur of a step, whatever its width, and whatever the colours: the difference from
        the background is linear in the mix). Each reliable point is moved there along its
        normal.

        Returns:
            ``(reliable, located, edge)``: masks over the points (the edge is there; and
            located too) and the edge points (box coordinates, as ``contour``), or None
            with fewer than 12 points.
        """
        pts = contour.reshape(-1, 2).astype(np.float64)
        n = len(pts)
        if n < 12:
            return None
        # (The tangent from the neighbours either side, wrapping round.)
        tangent = np.empty_like(pts)
        np.subtract(pts[2:], pts[:-2], out=tangent[1:-1])
        np.subtract(pts[1], pts[-1], out=tangent[0])
        np.subtract(pts[0], pts[-2], out=tangent[-1])
        # (The tangent turned a quarter: (t_y, -t_x); its length as np.linalg.norm takes it.)
        normal = tangent[:, ::-1] * _TURN
        normal /= np.maximum(np.sqrt(np.add.reduce(normal * normal, axis=1, keepdims=True)),
                             1e-9)
        # OpenCV's outer contours run one way round: point the normals outward (the sign of
        # the mean of the points' offsets from their mean along the normals: of their sum).
        centre = np.add.reduce(pts, axis=0) / n
        if np.add.reduce(np.add.reduce((pts - centre) * normal, axis=1)) < 0:
            normal = -normal
        # Profiles along the normals: the frame's difference from the background (luma and
        # chroma, grey levels) from 4 px inside the outline to 4 px outside; the sample
        # points' x and y one array's two planes, ``(2, n, len(offsets))``.
        offsets = _OFFSETS
        m = len(offsets)
        box = np.array([[gx0], [gy0]])
        xy = np.add((pts.T + box)[:, :, None], offsets * normal.T[:, :, None], order="C")
        # The sampling maps, built once for the full-resolution planes and once for the
        # half-resolution ones.
        full = xy.astype(np.float32).reshape(2, 1, n * m)
        half = (xy / 2 - 0.25).astype(np.float32).reshape(2, 1, n * m)
        bg = self._bg8
        # The six planes' samples (uint8, as remap gives them) into one array, then one
        # conversion: frame (y, u, v), background (y, u, v).
        samples = np.empty((6, 1, n * m), np.uint8)
        for k, (plane, maps) in enumerate(((frame.y, full), (frame.u, half), (frame.v, half),
                                           (bg[0], full), (bg[1], half), (bg[2], half))):
            cv2.remap(plane, maps[0], maps[1], cv2.INTER_LINEAR, dst=samples[k],
                      borderMode=cv2.BORDER_REPLICATE)
        samples = samples.astype(np.float32).reshape(6, n, m)
        f, b = samples[:3], samples[3:]
        if gain != 1.0:
            # (The background as this frame's light shows it: chroma scales about grey.)
            b[0] = BLACK_DN + gain * (b[0] - BLACK_DN)
            b[1:] = 128.0 + gain * (b[1:] - 128.0)
        d = f - b  # (dy, du, dv)
        i_in, i_out = _I_IN, _I_OUT
        # The ball just inside against the background just outside, and what is just
        # outside against the background there.
        cross = np.abs(f[:, :, i_in] - b[:, :, i_out])
        contrast = np.maximum(cross[0] / t_y, (cross[1] + cross[2]) / t_c)
        out = np.abs(d[:, :, i_out])
        residue = np.maximum(out[0] / t_y, (out[1] + out[2]) / t_c)
        reliable = (contrast > 2.0) & (residue < 0.5)
        # The half-way point of each profile, from the inside level (the strongest of the
        # first 2.5 px inside the outline, so that shading further in does not count).
        square = d * d
        level = square[0] + square[1]
        level += square[2]
        np.sqrt(level, out=level)
        peak = np.maximum.reduce(level[:, _INNER], axis=1)
        half = 0.5 * peak
        above = level >= half[:, None]
        # The outermost sample above half the peak, from the inside on (no gap allowed
        # after the last: the profile must fall and stay down). (Some sample is: the peak's.)
        last = np.maximum.reduce(above * _RANK, axis=1)
        ok = (last < m - 1) & (peak > 0.0)
        j = np.minimum(last, m - 2)  # (last >= 0)
        at = (_ROW_STARTS[:n] if n <= len(_ROW_STARTS) else np.arange(n) * m) + j
        flat = level.ravel()
        a, b = flat.take(at), flat.take(at + 1)
        frac = np.minimum(np.maximum((a - half) / np.maximum(a - b, 1e-6), 0.0), 1.0)
        shift = offsets.take(j) + frac * (offsets[1] - offsets[0])
        # A profile that never falls within the window, or falls far from the outline, is
        # not a clean edge.
        ok &= np.abs(shift) < 3.0
        edge = pts + np.where(ok, shift, 0.0)[:, None] * normal
        return reliable, reliable & ok, edge

    def _against_near_ground(self, edge: np.ndarray, centre, gx0: int, gy0: int, u0: float,
                             v0: float, radius_px: float) -> np.ndarray:
        """Which edge points (box coordinates) are seen against the ground beside a ball on
        or near it (its centre within two radii of the ground, where the ball is expected):
        the ground just outside them within ``GROUND_REACH_RADII`` radii of the ball's
        contact point, where its shadow and the contact's shade are."""
        cam, r = self.camera, self.goal.ball_radius_m
        ray0 = pixel_rays(cam, [(u0, v0)])[0]
        along = float(ray0 @ cam.R[2])
        if along <= 0.0:
            return np.zeros(len(edge), bool)
        depth = cam.focal_px * r / max(radius_px, 1e-6)
        c = cam.centre_m
        ball = c + ray0 * (depth / along)
        if ball[2] > 2.0 * r:
            return np.zeros(len(edge), bool)
        out = edge - np.asarray(centre, np.float64)
        # (Each row's length as np.linalg.norm takes it, without its checks.)
        out /= np.maximum(np.sqrt(np.add.reduce(out * out, axis=1, keepdims=True)), 1e-9)
        probe = edge + 2.5 * out + (gx0, gy0)
        rays = pixel_rays(cam, probe)
        down = rays[:, 2] < -1e-6
        t = np.where(down, -c[2] / np.where(down, rays[:, 2], -1.0), np.inf)
        ground = c[None, :2] + t[:, None] * rays[:, :2]
        dist = np.hypot(ground[:, 0] - ball[0], ground[:, 1] - ball[1])
        return down & (dist < GROUND_REACH_RADII * r)

    def _frame_bounds_m(self, radius_px: float,
                        radius_sigma_px: float | None) -> tuple[float, float]:
        """The depths along the optical axis beyond which a post's or the bar's axis is
        certainly behind a ball of this image radius, and short of which it is certainly
        before it, m (inf and 0 where the radius's error is not known).

        The ball's depth is its radius's (the pinhole's, `vision._camera.pinhole_radius_px`),
        within three of the radius's standard errors; a part is certainly behind or before
        the ball where its axis is beyond that by the ball's and the post's radii (the two
        solids do not overlap). A lone camera's predicted radius, whose error is not known,
        can be a fifth off (11.1 px for 14.1: a 60 fps clip, benchmarks/README.md, Round 11),
        metres of depth: which part of the frame is before the ball is not known there."""
        rel = math.inf if radius_sigma_px is None else 3.0 * radius_sigma_px / radius_px
        if rel >= 1.0:
            return math.inf, 0.0
        goal = self.goal
        depth = self.camera.focal_px * goal.ball_radius_m / radius_px
        apart = goal.ball_radius_m + goal.post_radius_m
        return depth / (1.0 - rel) + apart, depth / (1.0 + rel) - apart

    def _frame_at(self, image: np.ndarray, points: np.ndarray, gx0: int,
                  gy0: int) -> np.ndarray:
        # One of the frame's depth images at box-coordinate points, m.
        h, w = image.shape
        col = np.clip(np.rint(points[:, 0] + gx0).astype(int), 0, w - 1)
        row = np.clip(np.rint(points[:, 1] + gy0).astype(int), 0, h - 1)
        return image[row, col]

    def _hidden_by_frame(self, points: np.ndarray, gx0: int, gy0: int,
                         bounds: tuple[float, float]) -> np.ndarray:
        """Which box-coordinate outline points of a ball lie where a post or the bar may hide
        it, so that they are not its edge: on the outline of a part of the frame not
        certainly behind the ball, or over the image of a part certainly before it
        (``bounds``: `_frame_bounds_m`)."""
        behind, before = bounds
        if not math.isfinite(behind):
            # (Which part is before the ball not known: every part's outline, as drawn
            # together.)
            return self._frame_at(self.frame_outline, points, gx0, gy0) > 0
        return ((self._frame_at(self.frame_outline_depth_m, points, gx0, gy0) < behind)
                | (self._frame_at(self.frame_image_depth_m, points, gx0, gy0) < before))

    # ---------------------------------------------------------------------------- search

    def search(self, frame: Frame, max_candidates: int = 6) -> list[Blob]:
        """Moving-ball candidates anywhere in the frame (reduced-scale search, then a
        full-resolution measurement of each)."""
        s = self.scale
        size = (self.camera.width // s, self.camera.height // s)
        small = self._small8
        if s > 1:
            y = cv2.resize(frame.y, size, interpolation=cv2.INTER_AREA)
        else:
            y = frame.y
        if s > 2:
            u = cv2.resize(frame.u, size, interpolation=cv2.INTER_AREA)
            v = cv2.resize(frame.v, size, interpolation=cv2.INTER_AREA)
        elif s == 2:
            u, v = frame.u[: size[1], : size[0]], frame.v[: size[1], : size[0]]
        else:
            u = cv2.resize(frame.u, size, interpolation=cv2.INTER_LINEAR)
            v = cv2.resize(frame.v, size, interpolation=cv2.INTER_LINEAR)
        small = _scaled(small, self.gain(frame))
        # Scores in units of 1/64 of the thresholds (uint8 arithmetic throughout).
        sy = cv2.convertScaleAbs(cv2.absdiff(y, small[0]), alpha=64.0 / self.threshold)
        chroma = cv2.add(cv2.absdiff(u, small[1]), cv2.absdiff(v, small[2]))
        sc = cv2.convertScaleAbs(chroma, alpha=64.0 / self.chroma_threshold)
        score = cv2.max(sy, sc)
        # Averaging over s x s pixels thins a small ball's contrast: a lower threshold here.
        mask = cv2.threshold(score, 38, 1, cv2.THRESH_BINARY)[1]
        # The components inside the box that holds every foreground pixel (the same
        # components): labelling the whole image costs milliseconds even when a few hundred
        # pixels are set.
        bx, by, bw, bh = cv2.boundingRect(mask)
        if bw == 0 or bh == 0:
            return []
        count, _, stats, centroids = cv2.connectedComponentsWithStats(
            mask[by:by + bh, bx:bx + bw], connectivity=8)
        if count <= 1:
            return []
        centroids = centroids + (bx, by)
        areas = stats[1:, cv2.CC_STAT_AREA].astype(float) * s * s
        lo = 0.25 * math.pi * (0.6 * self.r_min) ** 2
        hi = math.pi * (1.6 * self.r_max) ** 2 * 6.0  # a long streak
        # Largest first; equal areas by their top row, then left column (OpenCV's label order
        # depends on how its threads split the image).
        order = np.lexsort((stats[1:, cv2.CC_STAT_LEFT], stats[1:, cv2.CC_STAT_TOP], -areas))
        blobs = []
        for k in order:
            if not lo <= areas[k] <= hi:
                continue
            w, h = stats[k + 1, cv2.CC_STAT_WIDTH] * s, stats[k + 1, cv2.CC_STAT_HEIGHT] * s
            cu, cv_ = centroids[k + 1] * s + (s - 1) / 2.0
            reach = 0.5 * max(w, h) + 2 * s + 3
            blob = self.measure(frame, cu, cv_, reach, None)
            if blob is not None:
                blobs.append(blob)
            if len(blobs) >= max_candidates:
                break
        return blobs

    # --------------------------------------------------------------------------- measure

    def measure(self, frame: Frame, u0: float, v0: float, reach_px: float,
                expected_radius_px: float | None, precise: bool = True,
                max_length_px: float | None = None,
                radius_sigma_px: float | None = None) -> Blob | None:
        """Measure the blob nearest ``(u0, v0)`` within ``reach_px`` at full resolution.

        Arguments:
            frame: the frame.
            u0, v0: where the ball is expected, px.
            reach_px: half the side of the window searched, px.
            expected_radius_px: the radius the calibration and the track predict (None:
                unknown), px.
            precise: refine the centre where the ball's edge is hidden or shaded (the part of
                the work that costs most; the tracker asks for it near the goal).
            max_length_px: the longest streak the ball's motion allows (None: any), px.
            radius_sigma_px: the standard error of ``expected_radius_px`` (None: unknown),
                px. Where it is below ``LIT_REFIT_RADIUS_SIGMA_PX`` the edge fit is refitted
                with the ball's lit side counting more (a part of the edge places the centre
                only as well as the radius is known).

        Returns:
            The :class:`Blob`, or None when nothing plausible is there.
        """
        width, height = self.camera.image_size
        if not (np.isfinite(u0) and np.isfinite(v0)):
            return None
        reach = int(math.ceil(min(max(reach_px, 6.0), 400.0)))
        x0 = max(int(u0) - reach, 0) & ~1
        y0 = max(int(v0) - reach, 0) & ~1
        x1 = min(int(u0) + reach + 2, width) & ~1
        y1 = min(int(v0) + reach + 2, height) & ~1
        if x1 - x0 < 4 or y1 - y0 < 4:
            return None
        bg8 = self._bg8
        y = frame.y[y0:y1, x0:x1]
        cs = (slice(y0 // 2, y1 // 2), slice(x0 // 2, x1 // 2))
        by = bg8[0][y0:y1, x0:x1]
        # The light here: compressed video updates a slowly changing image block by block, so
        # the window's own ratio to the background, not the whole frame's.
        gain = _gain_of(y[1::3, 1::3], by[1::3, 1::3], 30, self.threshold)
        by, bu, bv = _scaled((by, bg8[1][cs], bg8[2][cs]), gain)
        chroma_half = cv2.add(cv2.absdiff(frame.u[cs], bu), cv2.absdiff(frame.v[cs], bv))
        size = (x1 - x0, y1 - y0)
        chroma = cv2.resize(chroma_half, size, interpolation=cv2.INTER_LINEAR)
        t_y, t_c = self.threshold, self.chroma_threshold
        sy = cv2.convertScaleAbs(cv2.absdiff(y, by), alpha=64.0 / t_y)
        sc = cv2.convertScaleAbs(chroma, alpha=64.0 / t_c)
        score = cv2.max(sy, sc)
        if cv2.minMaxLoc(score)[1] <= 64:
            # (Nothing above the threshold: no blob, whatever the shadows below take away.)
            return None
        # Shadows: darker, with little change of colour beyond the loss of saturation that
        # darkening brings (the grass's own chroma shrinks with its brightness).
        dark = cv2.subtract(by, y)
        # (The pixels darker by more than half the threshold, taken in raster order, as
        # np.nonzero gives them: a uint8 code is above 0.5 t_y where it is above its floor,
        # the test OpenCV's threshold makes.)
        darker = dark > 0.5 * t_y
        if darker.any():
            sat = cv2.resize(self._sat8[cs], size, interpolation=cv2.INTER_LINEAR)
            yv = y[darker].astype(np.float32)
            bv_ = by[darker].astype(np.float32)
            ratio = (yv + 1.0) / (bv_ + 1.0)
            shadow = (ratio > 0.2) & (chroma[darker] < 6.0 + 1.1 * (1.0 - ratio) *
                                      sat[darker])
            shadows = _scattered(darker, shadow)
            if expected_radius_px is not None and precise and shadow.any():
                # A shaded ball's dark side looks like a shadow on the grass; within the disc
                # the lit part places (of the radius the calibration predicts) it is ball.
                # (Where no pixel is a shadow there is nothing to give back.)
                lit = score.copy()
                lit[shadows] = 0
                centre = _lit_centre(lit, expected_radius_px, cu0 := u0 - x0, v0 - y0, reach)
                if centre is not None:
                    # (The shadow's pixels, raster order, inside the disc: ball.)
                    rows, cols = np.nonzero(shadows)
                    inside = np.hypot(cols - centre[0], rows - centre[1]) < expected_radius_px + 0.5
                    shadows[rows[inside], cols[inside]] = False
                del cu0
            score[shadows] = 0
        mask = cv2.threshold(score, 64, 1, cv2.THRESH_BINARY)[1]
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _KERNEL3)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return None
        cu, cv_ = u0 - x0, v0 - y0
        r_lo = 0.5 * (self.r_min if expected_radius_px is None else expected_radius_px)
        min_area = max(0.3 * math.pi * r_lo * r_lo, 4.0)
        best, best_cost = None, math.inf
        areas = [cv2.contourArea(c) for c in contours]
        big = max(areas) + 1.0
        for c, area_c in zip(contours, areas, strict=True):
            area_c += 0.5 * len(c)  # the outline's own pixels count
            if area_c < min_area:
                continue
            m_c = cv2.moments(c)
            if m_c["m00"] > 0:
                mx, my = m_c["m10"] / m_c["m00"], m_c["m01"] / m_c["m00"]
            else:
                mx, my = c[:, 0, 0].mean(), c[:, 0, 1].mean()
            # Prefer the nearest plausible blob, weighting big ones (a ball over small noise).
            cost = math.hypot(mx - cu, my - cv_) / max(reach, 1) - 0.3 * math.sqrt(area_c / big)
            if cost < best_cost:
                best, best_cost = c, cost
        if best is None:
            return None
        bx, by_, bw, bh = cv2.boundingRect(best)
        # Work in the blob's own box (plus a margin) from here on.
        m = 3
        bx0, by0 = max(bx - m, 0), max(by_ - m, 0)
        bx1, by1 = min(bx + bw + m, size[0]), min(by_ + bh + m, size[1])
        region = np.zeros((by1 - by0, bx1 - bx0), np.uint8)
        cv2.drawContours(region, [best], -1, 1, thickness=-1, offset=(-bx0, -by0))
        sc_box = score[by0:by1, bx0:bx1]
        # Compression smears a moving ball's colour into its macroblocks, so the first mask
        # is too wide: threshold again relative to the blob's own strength.
        vals = sc_box[region > 0]
        q = int(0.9 * (len(vals) - 1))
        # The q-th smallest score (a partition of a few hundred uint8 values: cheaper than
        # their histogram's cumulative sum).
        peak = float(np.partition(vals, q)[q])
        t2 = max(64.0, ADAPTIVE * peak)
        strong = cv2.threshold(sc_box, t2, 1, cv2.THRESH_BINARY)[1]
        strong &= cv2.dilate(region, _KERNEL5)
        contours, _ = cv2.findContours(strong, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None
        contour = max(contours, key=cv2.contourArea)
        filled = np.zeros(strong.shape, np.uint8)
        cv2.drawContours(filled, [contour], -1, 1, thickness=-1)
        area = float(cv2.countNonZero(filled))
        if area < 4:
            return None
        grown = cv2.dilate(filled, _KERNEL3)
        if _is_ghost(frame, self._bg8, filled, x0 + bx0, y0 + by0, grown):
            return None
        # Sub-pixel weights: a soft ramp of the score at the edge, 1 inside.
        soft = cv2.convertScaleAbs(sc_box, alpha=255.0 / t2, beta=-127.5)
        inner = cv2.erode(filled, _KERNEL3)
        weight = cv2.max(cv2.multiply(soft, grown), inner * 255)
        mom = cv2.moments(weight)
        total = mom["m00"]
        if total <= 0:
            return None
        mu_x, mu_y = mom["m10"] / total, mom["m01"] / total
        cxx, cyy, cxy = mom["mu20"] / total, mom["mu02"] / total, mom["mu11"] / total
        angle = 0.5 * math.atan2(2 * cxy, cxx - cyy)
        ca, sa = math.cos(angle), math.sin(angle)
        pts = contour.reshape(-1, 2).astype(np.float64)
        along = (pts[:, 0] - mu_x) * ca + (pts[:, 1] - mu_y) * sa
        across = -(pts[:, 0] - mu_x) * sa + (pts[:, 1] - mu_y) * ca
        # The width across the motion is the diameter (the outline's pixel centres lie half a
        # pixel inside the edge); the second moment across says the same for a disc.
        extent = float(along.max() - along.min() + 1.0)
        # The radius from the soft area (the edge ramp counts its coverage): a disc swept
        # over a length L covers pi r^2 + 2 r L, with L = extent - 2r.
        soft_area = total / 255.0
        radius = 0.5 * (float(across.max() - across.min()) + 1.0)
        for _ in range(3):
            length = max(extent - 2.0 * radius, 0.0)
            radius = (-2.0 * length + math.sqrt(4.0 * length * length
                                                + 4.0 * math.pi * soft_area)) / (2.0 * math.pi)
        length = max(extent - 2.0 * radius, 0.0)
        implied = math.pi * radius * radius + 2.0 * radius * length
        fill = area / max(implied, 1e-6)
        gx0, gy0 = x0 + bx0, y0 + by0
        # (The outline's extremes, whole pixels: its bounding box.)
        ox, oy, ow, oh = cv2.boundingRect(contour)
        px_min, py_min = gx0 + ox, gy0 + oy
        px_max, py_max = px_min + ow - 1, py_min + oh - 1
        clipped = bool(px_min <= 0 or py_min <= 0 or px_max >= width - 1 or py_max >= height - 1
                       or (px_min <= x0 and x0 > 0) or (py_min <= y0 and y0 > 0)
                       or (px_max >= x1 - 1 and x1 < width) or (py_max >= y1 - 1 and y1 < height))
        box_mask = self.frame_mask[gy0:gy0 + filled.shape[0], gx0:gx0 + filled.shape[1]]
        near = cv2.countNonZero(cv2.bitwise_and(box_mask, filled)) > 0
        contrast = float(cv2.mean(sc_box, mask=filled)[0]) * t_y / 64.0
        # A centroid's scatter: compression and noise leave about half a pixel whatever the
        # ball's size (the fits' residuals on rendered clips); blur and a ragged or
        # incomplete outline add to it. Shading biases it by about a pixel more, towards the
        # lit side (benchmarks/README.md): the edge fit below takes most of that out.
        sigma = 0.5 + 0.02 * length + 0.5 * abs(1.0 - min(fill, 1.5))
        if expected_radius_px is not None:
            # A blob smaller than the ball it should be is part of it (the rest against
            # something of its colour, or hidden): its centre is off by up to the deficit. One
            # larger than the ball has something else in it (a glove, a foot, a shadow).
            ratio = radius / expected_radius_px
            sigma += 1.5 * max(0.0, 1.0 - ratio) * expected_radius_px
            sigma += 2.0 * max(0.0, ratio - 1.2) * expected_radius_px
        if max_length_px is not None and length > max_length_px:
            # Longer than the ball's motion can smear it: something is attached (a hand, a
            # foot, its shadow) and the ball may be anywhere along the excess.
            sigma += 0.5 * (length - max_length_px)
        if near:
            sigma *= 4.0
        if clipped:
            sigma *= 6.0
        cx, cy = mu_x, mu_y
        edge_fit = False
        max_length = math.inf if max_length_px is None else max_length_px
        if precise and expected_radius_px is not None and len(pts) >= 12:
            # Where the ball meets a background of its own colour (the white line, a post,
            # its own shaded side against dark grass) the outline is not its edge: fit the
            # disc of the predicted radius to the outline where the edge is visible.
            # At most 64 outline points: enough for a disc, and cheap.
            stride = max(1, len(pts) // 64)
            outline = contour[::stride]
            found = self._visible_edges(frame, outline, gx0, gy0, x0, y0, t_y, t_c, gain)
            reliable, located, edge = found if found is not None else (None, None, None)
            hidden = False  # (a part of the frame certainly before the ball cuts its blob)
            if reliable is not None and near and expected_radius_px >= 8.0:
                # An outline along the frame's image is where a post or the bar hides the
                # ball or matches its colour, not the ball's edge: such points are left out
                # (they lie inside the ball's true outline, by up to its radius). (On a
                # smaller ball the band, 5 px wide, would take in most of its outline.)
                # A part of the frame certainly behind the ball hides none of it: there the
                # edge test above tells the ball's edge from its colour's match. Over a part
                # certainly before it no edge of the ball is seen (a shadow on the post, the
                # post's own shading).
                bounds = self._frame_bounds_m(expected_radius_px, radius_sigma_px)
                on_frame = self._hidden_by_frame(edge, gx0, gy0, bounds) | \
                    self._hidden_by_frame(pts[::stride], gx0, gy0, bounds)
                reliable = reliable & ~on_frame
                located = located & ~on_frame
                # Hidden indeed where the outline runs along a part certainly before the
                # ball (not one it may touch: at a contact with the post the ball may be in
                # front of it, and the post's outline only matches its colour).
                hidden = bool(np.any(self._frame_at(self.frame_outline_depth_m, pts[::stride],
                                                    gx0, gy0) < bounds[1]))
            if GROUND_REACH_RADII > 0 and located is not None and np.count_nonzero(located) >= 10:
                # A ball on the ground: its edge against the ground beside it is its shadow's
                # or the contact's shade's, outside the silhouette (the centre placed low);
                # the rest of its edge places it, where enough of it is seen.
                beside = self._against_near_ground(edge, (mu_x, mu_y), gx0, gy0, u0, v0,
                                                   expected_radius_px)
                if np.count_nonzero(located & ~beside) >= 10:
                    located = located & ~beside
            # The edge is located on profiles 4 px either side of the outline: a ball of
            # fewer than 8 px in radius has no clean profile that long (its far side is in
            # it), and keeps the outline itself, half a pixel inside the edge.
            if expected_radius_px >= 8.0 and located is not None and \
                    np.count_nonzero(located) >= 10:
                fit_points = edge[located]
                radius_sigma = 0.02 * expected_radius_px + 0.2
                inward = 0.0
                reliable = located
            elif reliable is not None and np.count_nonzero(reliable) < 0.97 * len(reliable) \
                    and np.count_nonzero(reliable) >= 10:
                fit_points = pts[::stride][reliable]
                radius_sigma = 0.04 * expected_radius_px + 0.3
                inward = 0.5
            else:
                fit_points = None
            fit = None if fit_points is None else enclosing_fit(
                fit_points, (mu_x, mu_y), angle, length, expected_radius_px, radius_sigma,
                robust="tukey", iterations=4, inward_px=inward, max_length_px=max_length)
            if fit is not None and not _explains(fit_points, fit, angle, expected_radius_px,
                                                 radius_sigma):
                # The disc of the ball's radius runs through too few of the edge points (a
                # sliver between posts, or a blob cut where no edge is seen): the edge does
                # not place it, and the blob's centre keeps the error of its missing part.
                fit = None
            if hidden and fit_points is not None:
                # A ball partly hidden by a nearer part of the frame: its blob is the part
                # seen, whose centroid lies off the ball's centre by up to its radius (the
                # centroid of a part of a disc lies in the disc), beyond the robust fit's
                # reach from there. The fit is made again from where the ball is expected (a
                # disc: the part's own length is the frame's cut, not the ball's motion), and
                # the fit that runs through more of the edge kept; of two that run through as
                # much, the shorter streak (where the frame hides the streak's sides, a disc
                # slid along it explains the arc seen as well, its middle moved by half the
                # length).
                other = enclosing_fit(
                    fit_points, (u0 - gx0, v0 - gy0), angle, 0.0, expected_radius_px,
                    radius_sigma, robust="tukey", iterations=4, inward_px=inward,
                    max_length_px=max_length)
                if other is not None and _explains(fit_points, other, angle,
                                                   expected_radius_px, radius_sigma) and \
                        _inliers(fit_points, other, angle) >= HIDDEN_ARC_SHARE * len(fit_points) \
                        and (fit is None or (_inliers(fit_points, other, angle), -other[2])
                             > (_inliers(fit_points, fit, angle), -fit[2])):
                    fit = other
            if fit is not None and hidden and math.hypot(fit[0] - mu_x, fit[1] - mu_y) >= radius:
                # A fit further from the blob's centroid than the blob's radius: a ball whose
                # centre is seen shows at least half its disc, its centroid within 0.42 of the
                # radius of the centre (a half disc's) and its blob's half width at least a
                # half; a part smaller puts the centre behind what hides it, the frame's image
                # there (not certainly behind the ball), within the ball's radius.
                # (And the disc runs through the arc seen as a hidden ball's does.)
                centre = np.array([[fit[0], fit[1]]])
                if not (self._frame_at(self.frame_image_depth_m, centre, gx0, gy0)[0]
                        < bounds[0] and math.hypot(fit[0] - mu_x, fit[1] - mu_y)
                        < expected_radius_px and _inliers(fit_points, fit, angle)
                        >= HIDDEN_ARC_SHARE * len(fit_points)):
                    fit = None
            elif fit is not None and math.hypot(fit[0] - mu_x, fit[1] - mu_y) >= radius:
                fit = None
            if fit is not None:
                shift = math.hypot(fit[0] - mu_x, fit[1] - mu_y)
                cx, cy, length = fit[0], fit[1], fit[2]
                edge_fit = True
                # The edge seen is shorter than the whole outline: less precise.
                sigma = (0.5 + 0.02 * length + 0.3 * shift + 0.5 * (1.0 - reliable.mean()))
                # On the ball's shaded side the edge is found inside the silhouette, where the
                # shading fades into the background (1.3-4.4 px on rendered clips, none on the
                # lit side: benchmarks/README.md, Round 11), and the disc above is pulled
                # towards the light by it. Refitted from there with the lit side told from
                # the blob's own brightness: the shaded side's points inside the disc count
                # less. (The stated error stays the first fit's: the edge seen is no longer.)
                known = radius_sigma_px is not None and \
                    radius_sigma_px < LIT_REFIT_RADIUS_SIGMA_PX
                lit = None if not known else _lit_direction(
                    frame.y[gy0:gy0 + filled.shape[0], gx0:gx0 + filled.shape[1]], filled)
                again = None if lit is None else enclosing_fit(
                    fit_points, (cx, cy), angle, length, expected_radius_px, radius_sigma,
                    robust="tukey", iterations=4, inward_px=inward, max_length_px=max_length,
                    light=lit)
                if again is not None and _explains(fit_points, again, angle,
                                                   expected_radius_px, radius_sigma):
                    cx, cy = again[0], again[1]
        half = cv2.resize(filled, (max(filled.shape[1] // 2, 1), max(filled.shape[0] // 2, 1)),
                          interpolation=cv2.INTER_NEAREST)
        hy, hx = gy0 // 2, gx0 // 2
        cu_roi = frame.u[hy:hy + half.shape[0], hx:hx + half.shape[1]]
        cv_roi = frame.v[hy:hy + half.shape[0], hx:hx + half.shape[1]]
        if cu_roi.shape == half.shape and half.any():
            colour = (float(cv2.mean(cu_roi, mask=half)[0]), float(cv2.mean(cv_roi, mask=half)[0]))
        else:
            colour = (128.0, 128.0)
        return Blob(u=gx0 + cx, v=gy0 + cy, radius_px=radius, length_px=length,
                    angle_rad=angle, area_px=area, fill=fill, contrast=contrast,
                    clipped=clipped, near_frame=near, sigma_px=sigma, colour=colour,
                    edge_fit=edge_fit)


def _scattered(where: np.ndarray, values: np.ndarray) -> np.ndarray:
    # A mask of ``where``'s shape: ``values`` (one a set pixel of ``where``, in raster order)
    # at ``where``'s set pixels, False elsewhere.
    out = np.zeros(where.shape, bool)
    out[where] = values
    return out


def _explains(points: np.ndarray, fit, angle: float, radius_px: float,
              radius_sigma_px: float, tolerance_px: float = 1.5) -> bool:
    """Whether a fitted disc (or streak) of the ball's radius runs through most of the edge
    points it was fitted to: at least half of them, and 8, within ``tolerance_px`` of its
    outline, with its radius within five of the prior's standard errors of the ball's
    (``radius_sigma_px``). (The fit holds its radius near the ball's only softly: a part of
    the ball, a lit cap, pulls it smaller, and a smaller disc would explain the part. Good
    fits of rendered clips come out 0.5 of those errors small, 2.4 at the 1st percentile:
    the edge's blur and shading, which the prior's error leaves out; a lit cap half the
    ball's height, 9.)

    Arguments:
        points: ``(N, 2)`` the edge points, px.
        fit: ``(u, v, length, radius)`` from :func:`enclosing_fit`.
        angle: the streak's direction, rad.
        radius_px: the ball's radius (the one the fit was held near), px.
        radius_sigma_px: how far the fit's radius was allowed to stray, px.
    """
    if abs(fit[3] - radius_px) > 5.0 * radius_sigma_px:
        return False
    inliers = _inliers(points, fit, angle, tolerance_px)
    return inliers >= 8 and inliers >= 0.5 * len(points)


def _inliers(points: np.ndarray, fit, angle: float, tolerance_px: float = 1.5) -> int:
    """How many edge points lie within ``tolerance_px`` of a fitted disc's (or streak's)
    outline (``fit`` and ``angle`` as in :func:`_explains`)."""
    cx, cy, length, r = fit
    d0, d1 = math.cos(angle), math.sin(angle)
    rel = np.asarray(points, np.float64) - (cx, cy)
    a = rel[:, 0] * d0 + rel[:, 1] * d1
    b = rel[:, 1] * d0 - rel[:, 0] * d1
    h = 0.5 * length
    e = np.hypot(a - np.minimum(np.maximum(a, -h), h), b) - r
    return int(np.count_nonzero(np.abs(e) < tolerance_px))


def _scaled(planes, gain: float):
    """Background planes ``(y, u, v)`` (uint8) as a frame ``gain`` times as bright shows
    them: luma scaled above black, chroma about grey (128)."""
    if gain == 1.0:
        return planes
    y, u, v = planes
    return (cv2.convertScaleAbs(y, alpha=gain, beta=BLACK_DN * (1.0 - gain)),
            cv2.convertScaleAbs(u, alpha=gain, beta=128.0 * (1.0 - gain)),
            cv2.convertScaleAbs(v, alpha=gain, beta=128.0 * (1.0 - gain)))


def _gain_of(y: np.ndarray, by: np.ndarray, least: int, threshold: float) -> float:
    """The median ratio of a frame's luma to the background's above black; 1.0 where that
    changes the typical background level by less than ``GAIN_TOLERANCE`` of the luma
    ``threshold``, or with fewer than ``least`` pixels bright enough to say."""
    # (The test and the conversions on the uint8 images' bright pixels only: a background
    # level above 16 over black is a code above 32.)
    ok = by > 2 * BLACK_DN  # (dark pixels say little about a ratio)
    if int(np.count_nonzero(ok)) < least:
        return 1.0
    level = by[ok].astype(np.float32) - BLACK_DN
    fy = y[ok].astype(np.float32) - BLACK_DN
    gain = min(max(_median_of(np.maximum(fy, 0.0) / level), 0.25), 4.0)
    if gain == 1.0:
        return 1.0
    # (level.mean() as numpy takes it, a float32 sum over an integer count, without its
    # overhead.)
    change = abs(gain - 1.0) * float(np.float32(np.add.reduce(level) / np.intp(len(level))))
    return 1.0 if change < GAIN_TOLERANCE * threshold else gain


def _median_of(values: np.ndarray) -> float:
    # (np.median's own overhead is tens of microseconds; a sort of a few thousand values is
    # less.)
    v = np.sort(values)
    n = len(v)
    return 0.5 * float(v[(n - 1) // 2] + v[n // 2])


def pixel_median(planes: list[np.ndarray]) -> np.ndarray:
    """The per-pixel median of a few uint8 images, as ``np.median(np.stack(planes), axis=0)``
    gives it (float32; the mean of the middle two for an even count).

    A sorting network of element-wise minima and maxima (odd-even transposition: n passes;
    for five, a median network) in OpenCV's uint8 arithmetic: exact, and over 10 times
    faster than numpy's partition
    over a stacked array (which made the background's first build a third of a short
    clip's judging time: benchmarks/README.md).

    Arguments:
        planes: ``n >= 1`` images of one shape, uint8.

    Returns:
        The median image, float32.
    """
    v = [np.ascontiguousarray(p) for p in planes]
    n = len(v)
    if n == 5:
        # Five frames (what the judge takes): Devillard's median-of-5 network, only the
        # minima and maxima that reach the middle value (10 operations, not 20).
        p0, p1 = cv2.min(v[0], v[1]), cv2.max(v[0], v[1])
        p3, p4 = cv2.min(v[3], v[4]), cv2.max(v[3], v[4])
        p3 = cv2.max(p0, p3)
        p1 = cv2.min(p1, p4)
        p1, p2 = cv2.min(p1, v[2]), cv2.max(p1, v[2])
        p2 = cv2.min(p2, p3)
        return cv2.max(p1, p2).astype(np.float32)
    for rnd in range(n):
        for i in range(rnd % 2, n - 1, 2):
            v[i], v[i + 1] = cv2.min(v[i], v[i + 1]), cv2.max(v[i], v[i + 1])
    if n % 2:
        return v[n // 2].astype(np.float32)
    return 0.5 * (v[n // 2 - 1].astype(np.float32) + v[n // 2].astype(np.float32))


def _kth_smallest(counts: np.ndarray, k: int) -> int:
    # The k-th smallest (0-based) value of integers given by their histogram.
    return int(np.searchsorted(np.cumsum(counts), k + 1))


def difference_mad(a: np.ndarray, b: np.ndarray) -> float:
    """The median absolute deviation of ``b - a`` (two uint8 images), exactly as
    ``np.median(np.abs(d - np.median(d)))`` gives it, from histograms of the integer
    differences (two partitions of a million floats cost tens of milliseconds).

    Returns:
        The MAD, grey levels.
    """
    # b - a + 255 and, below, twice each absolute deviation: integers in uint16 images, whose
    # histograms (one bin per integer; float32 counts, exact below 2^24 pixels) OpenCV takes
    # in a millisecond.
    d = cv2.subtract(cv2.add(b, 255, dtype=cv2.CV_16U), a, dtype=cv2.CV_16U)
    n = d.size

    def histogram(img: np.ndarray, bins: int) -> np.ndarray:
        return cv2.calcHist([img], [0], None, [bins], [0, bins]).ravel().astype(np.int64)

    counts = histogram(d, 511)
    # Twice the median: the sum of the middle two (or twice the middle one) order statistics.
    twice = _kth_smallest(counts, (n - 1) // 2) + _kth_smallest(counts, n // 2)
    dev = cv2.absdiff(cv2.add(d, d), np.full_like(d, twice))
    counts = histogram(dev, 1021)
    return 0.25 * (_kth_smallest(counts, (n - 1) // 2) + _kth_smallest(counts, n // 2))


@functools.lru_cache(maxsize=16)
def _disc_kernel(radius_px: int) -> np.ndarray:
    # A dilation by ``radius_px`` pixels in every direction.
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))


def _is_ghost(frame: Frame, bg8: list[np.ndarray], filled: np.ndarray, gx0: int,
              gy0: int, grown: np.ndarray | None = None) -> bool:
    """Whether a blob is the background's ghost of a ball that has left (a ball at rest when
    the background was taken, or one frozen into it): there the frame matches its own
    surroundings and the background does not. A real ball differs from what is round it in
    the frame itself, whatever the background holds.

    ``grown``: ``filled`` dilated by a 3 x 3 square, where the caller has it."""
    h, w = filled.shape
    if gy0 < 0 or gx0 < 0 or gy0 + h > frame.y.shape[0] or gx0 + w > frame.y.shape[1]:
        return False
    # The ring round the blob lies outside the ghost's soft edge (the median of a moving
    # ball's frames fades over a share of its radius, not over a fixed number of pixels): one
    # to two pixels out for a blob of radius under 15 px, twice that to 25 px, and so on (a
    # 1920x1080 camera's ghost of radius 27 px read 18 against its 1-2 px ring, 22 against a
    # 3-6 px one: benchmarks/README.md).
    k = max(1, int(round(math.sqrt(cv2.countNonZero(filled) / math.pi) / 10.0)))
    if k == 1:
        if grown is None:
            grown = cv2.dilate(filled, _KERNEL3)
        ring = cv2.subtract(cv2.dilate(filled, _KERNEL5), grown)
    else:
        pad = 2 * k
        filled = cv2.copyMakeBorder(filled, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
        gx0, gy0, h, w = gx0 - pad, gy0 - pad, h + 2 * pad, w + 2 * pad
        if gy0 < 0 or gx0 < 0 or gy0 + h > frame.y.shape[0] or gx0 + w > frame.y.shape[1]:
            return False
        ring = cv2.subtract(cv2.dilate(filled, _disc_kernel(2 * k)),
                            cv2.dilate(filled, _disc_kernel(k)))
    if cv2.countNonZero(ring) < 8:
        return False
    fy, by_ = frame.y[gy0:gy0 + h, gx0:gx0 + w], bg8[0][gy0:gy0 + h, gx0:gx0 + w]
    hy, hx = gy0 // 2, gx0 // 2
    half = (slice(hy, hy + (h + 1) // 2), slice(hx, hx + (w + 1) // 2))

    def full(plane):
        return cv2.resize(plane[half], (w, h), interpolation=cv2.INTER_NEAREST)

    def contrast(planes):
        d = [cv2.mean(p, mask=filled)[0] - cv2.mean(p, mask=ring)[0] for p in planes]
        return math.sqrt(sum(v * v for v in d))

    in_bg = contrast((by_, full(bg8[1]), full(bg8[2])))
    # (The frame's own contrast only matters where the background holds a ball-like blob.)
    return in_bg > 20.0 and contrast((fy, full(frame.u), full(frame.v))) < 0.35 * in_bg



def _lit_centre(score: np.ndarray, radius: float, u0: float, v0: float, reach: float):
    # The centre of the disc of a known radius that encloses the lit blob nearest (u0, v0).
    mask = cv2.threshold(score, 64, 1, cv2.THRESH_BINARY)[1]
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    best, best_cost = None, math.inf
    least = 0.15 * math.pi * radius * radius
    for c in contours:
        area = cv2.contourArea(c) + 0.5 * len(c)
        if area < least:
            continue
        m = cv2.moments(c)
        if m["m00"] <= 0:
            continue
        mx, my = m["m10"] / m["m00"], m["m01"] / m["m00"]
        cost = math.hypot(mx - u0, my - v0) / max(reach, 1.0) - 0.3 * math.sqrt(area)
        if cost < best_cost:
            best, best_cost = (c, mx, my), cost
    if best is None:
        return None
    c, mx, my = best
    pts = c.reshape(-1, 2).astype(np.float64)
    pts = pts[:: max(1, len(pts) // 48)]
    fit = enclosing_fit(pts, (mx, my), 0.0, 0.0, radius, 0.03 * radius + 0.2, iterations=4)
    return None if fit is None else (fit[0], fit[1])


def enclosing_fit(points: np.ndarray, centre, angle: float, length: float, radius: float,
                  radius_sigma: float, iterations: int = 6, robust: str = "asym",
                  inward_px: float = 0.5, max_length_px: float = math.inf,
                  light: np.ndarray | None = None):
    """Fit a disc swept along ``angle`` (a blurred ball) to a blob's outline, from outside.

    The outline of a shaded ball is exact on its lit side and cut short on its dark side (and
    wherever something hides it), so the points may lie inside the true silhouette but not
    outside it. With ``robust="asym"`` residuals outward are weighted fully and inward ones
    lightly; with ``"tukey"`` (for points already known to be on the true edge) Tukey's
    biweight drops the few that are not. The radius is held near the one the calibration
    predicts. What is fitted is the streak's middle, its length and its radius.

    Arguments:
        points: ``(N, 2)`` outline pixel centres.
        centre: start (the blob's centroid).
        angle: the streak's direction, rad.
        length: start for the streak length (beyond the disc), px.
        radius: the predicted radius, px.
        radius_sigma: how far the radius may stray, px.
        iterations: Gauss-Newton iterations at most.
        robust: ``"asym"`` or ``"tukey"``.
        inward_px: how far inside the edge the points lie (0.5 for outline pixel centres,
            0 for located edge points), px.
        max_length_px: the longest streak allowed (the ball's motion over a frame), px.
        light: the image direction of the ball's lit side (unit), or None: points on the
            side away from it that lie inside the disc weigh ``SHADED_INSIDE_WEIGHT`` times
            as much (a shaded side is located inside the silhouette, never outside it).

    Returns:
        ``(u, v, length, radius)`` or None when the fit fails.
    """
    d0, d1 = math.cos(angle), math.sin(angle)
    # Work in the streak's frame (along, across), about the start: the same Gauss-Newton
    # steps (a rotation leaves the normal equations' solution and the damping unchanged) in
    # fewer array operations. numpy's per-call overhead is what this costs: the detector
    # runs it for every precise measurement.
    rel = np.asarray(points, np.float64) - np.asarray(centre, np.float64)
    if angle == 0.0:
        # (The rotation by zero: x * 1 + y * 0 is x, y * 1 - x * 0 is y, none of them -0.)
        pa, pb = rel[:, 0], rel[:, 1]
    else:
        pa = rel[:, 0] * d0 + rel[:, 1] * d1
        pb = rel[:, 1] * d0 - rel[:, 0] * d1
    ca = cb = 0.0
    h_max = 0.5 * max_length_px
    h = min(0.5 * length, h_max)
    r = radius
    # Outline pixel centres lie about half a pixel inside the edge.
    inward = inward_px
    jac = np.empty((4, len(pa)))  # minus the Jacobian's rows: d e / d (ca, cb, h, r)
    jac[3] = 1.0
    j0, j1, j2 = jac[0], jac[1], jac[2]
    # The radius prior and a little damping, on the normal equations' diagonal.
    damping = _DAMPING.copy()
    prior = radius_sigma**2
    damping[3, 3] += 1.0 / prior
    if light is not None:
        la = light[0] * d0 + light[1] * d1
        lb = light[1] * d0 - light[0] * d1
    tukey = robust != "asym"
    gesv = dgesv()
    for _ in range(iterations):
        a = pa - ca
        b = pb - cb
        # Zero along the streak's middle, beyond it at its ends (np.clip's own overhead is
        # several times that of the two ufuncs); a disc's is the point's own offset.
        qa = a if h == 0.0 else a - np.minimum(np.maximum(a, -h), h)
        dist = np.hypot(qa, b)
        dist += 1e-9
        e = dist - (r - inward)
        if tukey:
            # Tukey's biweight: a cut (shaded or hidden) part of the outline drops out.
            # ((1 - u^2)^2 where |u| < 1, else 0: 1 - u^2 is 0 or less exactly where |u|
            # is 1 or more, rounding being monotonic.)
            w = e / _TUKEY_C
            np.multiply(w, w, out=w)
            np.subtract(1.0, w, out=w)
            np.fmax(w, 0.0, out=w)
            np.multiply(w, w, out=w)
        else:
            w = np.where(e > 0.0, 1.0, 0.08)
        np.divide(qa, dist, out=j0)
        np.divide(b, dist, out=j1)
        if light is not None:
            # (The points' outward normals against the light: the shaded side's inside the
            # disc is where the shading, not the edge, may have put them.)
            shaded_inside = (j0 * la + j1 * lb <= 0.0) & (e < 0.0)
            np.multiply(w, SHADED_INSIDE_WEIGHT, out=w, where=shaded_inside)
        # |d e / d h| = sign(a) qa / dist: the along row's size (qa has a's sign), zero where
        # the point is beside the streak (qa is zero there).
        np.absolute(j0, out=j2)
        jw = jac * w
        lhs = jw @ jac.T
        lhs += damping
        rhs = jw @ e
        rhs[3] -= (r - radius) / prior
        # (The step's parts as Python floats: the same arithmetic as numpy's scalars, without
        # their overhead; LAPACK's dgesv called as vision._linalg.solve calls it.)
        _, _, step, info = gesv(lhs, rhs)
        if info != 0:
            return _singular(info)
        s0, s1, s2, s3 = step.tolist()
        if not 0.0 <= h + s2 <= h_max:
            # The length at its bound (a disc, or the longest streak the motion allows):
            # the other three solved with it held there, not with a step it cannot take
            # (that would leave the centre short of where the points put it).
            s2 = min(max(h + s2, 0.0), h_max) - h
            _, _, step, info = gesv(lhs.take(_KEEP_FLAT).reshape(3, 3),
                                    rhs.take(_KEEP) - lhs.take(_KEEP_COL) * s2)
            if info != 0:
                return _singular(info)
            s0, s1, s3 = step.tolist()
        ca, cb, h, r = ca + s0, cb + s1, h + s2, r + s3
        # (A NaN fails every test: such a fit goes on, and fails below.)
        if abs(s0) < 1e-3 and abs(s1) < 1e-3 and abs(s2) < 1e-3 and abs(s3) < 1e-3:
            break
    cx = np.float64(centre[0] + ca * d0 - cb * d1)
    cy = np.float64(centre[1] + ca * d1 + cb * d0)
    if not (np.isfinite(cx) and np.isfinite(cy) and r > 0.5):
        return None
    return cx, cy, np.float64(2.0 * h), np.float64(r)


def _lit_direction(y: np.ndarray, filled: np.ndarray) -> np.ndarray | None:
    """The image direction of a blob's lit side, from its own brightness: its luma-weighted
    centroid (luma above black, ``BLACK_DN``) less its plain one (a ball lit from one side
    is brighter towards it, whatever its colours and the background).

    Arguments:
        y: the blob's box of the frame's luma (uint8).
        filled: the blob's mask over the same box (uint8, 0 or 1).

    Returns:
        A unit ``(du, dv)``, or None where the blob's brightness has no direction.
    """
    lum = cv2.multiply(cv2.subtract(y, BLACK_DN), filled, dtype=cv2.CV_32F)
    m1 = cv2.moments(lum)
    m0 = cv2.moments(filled, binaryImage=True)
    if m1["m00"] <= 0 or m0["m00"] <= 0:
        return None
    g = np.array([m1["m10"] / m1["m00"] - m0["m10"] / m0["m00"],
                  m1["m01"] / m1["m00"] - m0["m01"] / m0["m00"]])
    n = float(np.hypot(g[0], g[1]))
    return None if n < 1e-6 else g / n


_KERNEL3 = np.ones((3, 3), np.uint8)
_KERNEL5 = np.ones((5, 5), np.uint8)
# The edge profiles of _visible_edges: offsets along the outline's normal (px), the samples
# just inside and just outside it, and those inside over which the ball's level is taken.
_OFFSETS = np.arange(-4.0, 4.01, 0.5)
_I_IN = int(np.argmin(np.abs(_OFFSETS + 1.5)))
_I_OUT = int(np.argmin(np.abs(_OFFSETS - 2.5)))
_INNER = slice(int(np.flatnonzero(_OFFSETS >= -2.5)[0]),
               int(np.flatnonzero(_OFFSETS <= 0.0)[-1]) + 1)
# (Each sample's index along its profile; where each profile starts in the flattened
# profiles, for outlines of up to 256 points.)
_RANK = np.arange(len(_OFFSETS))
_ROW_STARTS = np.arange(256) * len(_OFFSETS)
_TURN = np.array([1.0, -1.0])
# enclosing_fit's damping (the radius prior is added to its last entry) and the parameters
# solved for with the length held at its bound: (ca, cb, r).
_DAMPING = np.diag([1e-6, 1e-6, 1e-6, 1e-6])
_KEEP = np.array([0, 1, 3])
_KEEP_FLAT = (4 * _KEEP[:, None] + _KEEP).ravel()  # (lhs[_KEEP][:, _KEEP], flattened)
_KEEP_COL = 4 * _KEEP + 2  # (lhs[_KEEP, 2])
# Tukey's biweight's cut, 4.685 of a scale of 1.5 px.
_TUKEY_C = 4.685 * 1.5


def _singular(info: int) -> None:
    # What enclosing_fit makes of LAPACK's dgesv status (as vision._linalg.solve reads it):
    # a singular system fails the fit; a bad argument is a bug.
    if info < 0:
        raise ValueError(f"dgesv: illegal argument {-info}")
    return None
