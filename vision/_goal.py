"""The goal frame as the judge sees it: posts, bar and net, and Law 10's whole-ball test.

The pitch frame is DESIGN.md's: origin on the ground at the centre of the goal line's rear
edge, +y into the goal, +z up. The line occupies ``-w <= y <= 0``; the posts (round, of the
line's width by default, Law 1) stand on it with their inner faces at ``x = ±W/2``; the
bar's underside is at ``z = H``. The net encloses ``0 <= y <= depth`` behind the frame.

**Law 10 on a path.** A ball centre inside the *goal box*
``r <= y <= depth - r``, ``|x| <= W/2 + w - r``, ``z <= H + w - r`` means the whole ball is
over the whole line and inside the net; a physical ball (one that does not pass through the
frame or the net) gets there only through the mouth, so reaching the box is a goal. The
signed depth of the centre in that box, maximised over the path, is the decision margin: near
the boundary of the decision it is ``y - r``, how far the whole ball passed beyond the line
(or by how much it failed to), since every other face is at least ``2r`` from any place a
ball that is not a goal can reach (outside the posts, over the bar, behind the net).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from kickopt._presets import get_preset

from ._calibration import Calibration

# Law 1 sets no net depth for football; 2.0 m at the ground is common for full-size goals.
# Futsal (Law 1 of the Futsal Laws of the Game): at least 0.80 m at the top and 1.00 m at
# ground level; the box net here uses the ground figure.
NET_DEPTH_M = {"football": 2.0, "futsal": 1.0}


@dataclass(frozen=True)
class GoalFrame:
    """Posts, bar, net and ball.

    Attributes:
        preset: ``"football"`` or ``"futsal"``.
        width_m: between the posts' inner faces, m.
        height_m: the bar's underside, m.
        line_width_m: width of the line, posts and bar, m (round posts of that diameter).
        depth_m: depth of the net behind the line, m.
        ball_radius_m: the ball, m.
    """

    preset: str
    width_m: float
    height_m: float
    line_width_m: float
    depth_m: float
    ball_radius_m: float

    @classmethod
    def from_preset(cls, preset: str) -> GoalFrame:
        """The preset's goal and ball (``kickopt`` presets)."""
        p = get_preset(preset)
        return cls(p.name, p.goal.width_m, p.goal.height_m, p.goal.line_width_m,
                   NET_DEPTH_M[p.name], p.ball.radius_m)

    @classmethod
    def from_calibration(cls, calibration: Calibration) -> GoalFrame:
        """The goal and ball of a calibration file."""
        g = calibration.goal
        return cls(g.preset, g.width_m, g.height_m, g.line_width_m, NET_DEPTH_M[g.preset],
                   calibration.ball_radius_m)

    @property
    def post_radius_m(self) -> float:
        """Radius of the round posts and bar, m."""
        return 0.5 * self.line_width_m

    @property
    def post_axes_xy_m(self) -> np.ndarray:
        """``(2, 2)``: the (x, y) of the left and right posts' axes, m."""
        x = 0.5 * self.width_m + self.post_radius_m
        y = -self.post_radius_m
        return np.array([[-x, y], [x, y]])

    @property
    def bar_axis_yz_m(self) -> tuple[float, float]:
        """(y, z) of the bar's axis, m."""
        return -self.post_radius_m, self.height_m + self.post_radius_m

    @property
    def outer_half_width_m(self) -> float:
        """Half the width over the posts' outer faces (where the side netting hangs), m."""
        return 0.5 * self.width_m + self.line_width_m

    @property
    def top_m(self) -> float:
        """Height of the bar's top (where the roof net hangs), m."""
        return self.height_m + self.line_width_m

    @functools.cached_property
    def _centre_box(self) -> tuple[np.ndarray, np.ndarray]:
        # The box the ball's centre is in when the whole ball is in the goal (the judge asks
        # for depths several times a frame: built once).
        r = self.ball_radius_m
        return (np.array([-(self.outer_half_width_m - r), r, -np.inf]),
                np.array([self.outer_half_width_m - r, self.depth_m - r, self.top_m - r]))

    def box_depth_m(self, positions_m) -> np.ndarray:
        """Signed depth of ball centres in the goal box (positive inside), m.

        Arguments:
            positions_m: ``(..., 3)`` ball centres.

        Returns:
            ``(...)``: inside, the least distance to a face; outside, minus the distance to
            the box.
        """
        p = np.asarray(positions_m, float)
        lo, hi = self._centre_box
        below, above = lo - p, p - hi
        gap = np.maximum(below, above)
        # (The reductions as methods: the same ones, without numpy's wrappers; the tracker and
        # the judge ask for a point's depth several times an instant.)
        inside = (gap <= 0.0).all(axis=-1)
        gap_finite = np.where(np.isfinite(gap), gap, -np.inf)
        outside = np.sqrt((np.maximum(gap_finite, 0.0) ** 2).sum(axis=-1))
        return np.where(inside, -gap_finite.max(axis=-1), -outside)

    def post_bar_distance_m(self, positions_m) -> np.ndarray:
        """Distance from ball centres to the nearest post or bar surface, m (negative inside)."""
        p = np.asarray(positions_m, float)
        rp = self.post_radius_m
        out = np.full(p.shape[:-1], np.inf)
        for ax, ay in self.post_axes_xy_m:
            d = np.hypot(p[..., 0] - ax, p[..., 1] - ay) - rp
            # Above the post's top the distance is to its end cap (which the bar covers).
            d = np.where(p[..., 2] <= self.top_m, d, np.hypot(np.maximum(d, 0.0),
                                                              p[..., 2] - self.top_m))
            out = np.minimum(out, d)
        by, bz = self.bar_axis_yz_m
        d = np.hypot(p[..., 1] - by, p[..., 2] - bz) - rp
        beyond = np.maximum(np.abs(p[..., 0]) - self.outer_half_width_m, 0.0)
        d = np.where(beyond > 0, np.hypot(np.maximum(d, 0.0), beyond), d)
        return np.minimum(out, d)
