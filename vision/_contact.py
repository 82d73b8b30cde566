"""How deep a segment's ball got before the contact that ended it: where its fitted path
meets the motion after the contact.

A clearance, a save or a deflection ends a segment at the contact, and the contact is often
the deepest the ball got (a ball rolling over the line and cleared). The tracker cuts the
segment where the images stop following its path; near a contact that is often a frame or two
before it (a defender's leg or a keeper's hands over the ball corrupt its blobs first), so the
fitted window, even followed half a frame on, ends short of the contact and its margin reads
short by the ball's speed times that time (a ball at 7 m/s, 1.4 frames at 240 frames/s: 40 mm).

A contact changes the velocity, never the position: the ball left the contact from a point of
the fitted path (followed past its last observation, :attr:`SegmentFit.reach_t_s`), at the
contact's time. That time is where the path and the motion after it meet. For each time
``t_c`` along the followed path, the points after the segment are fitted with one
constant-acceleration motion (gravity's prior: :func:`~vision._track.kinematic_fit`) that starts
at the path's position at ``t_c`` (within its covariance), the points before ``t_c`` scored
against the path itself; the chi-square over ``t_c`` gives the contact's time and its interval
(a change of one, the points' errors scaled to their scatter: the chi-square per degree of
freedom). The segment's margin is then the path's depth at the contact; its error the fit's own
margin error, the growth of the path's error between its last observation and the contact, and
the depth's spread over the interval. A velocity changed little (no contact: a cut in a
continuing path) leaves the time loose and the error wide; a meeting beyond the path followed
(a contact later than the fitted path reaches) is no meeting.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._crossing import SegmentFit, _depth_gradient, crossing_along, entry_face
from ._goal import GoalFrame
from ._linalg import solve
from ._reconstruct import Point3
from ._track import kinematic_fit

# The motion after a contact that places it: its points up to this long after the path
# followed past the segment's end, s (a constant acceleration holds over it: drag on a ball
# at 30 m/s changes by a fifth in 60 ms at most).
AFTER_S = 0.06
# The fewest points after the contact that place it (two for the velocity, one more to test
# that one motion explains them, and one to spare).
MIN_AFTER = 4


@dataclass
class Contact:
    """Where a fitted path met the motion after it.

    Attributes:
        t_s: the contact's time, s.
        interval_s: its interval ``(earliest, latest)``, s.
        position_m: the ball's centre then, on the fitted path, m.
        depth_m: its depth in the goal box, m.
        sigma_m: that depth's standard error, m.
        chi2_dof: how well the path and one motion after it explain the points.
    """

    t_s: float
    interval_s: tuple[float, float]
    position_m: np.ndarray
    depth_m: float
    sigma_m: float
    chi2_dof: float


def _on_path(fit: SegmentFit, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    # The followed path's position and covariance at a time within it (the samples are a
    # quarter of a millisecond apart: linear between them).
    t = fit.reach_t_s
    j = int(np.clip(np.searchsorted(t, t_s), 1, len(t) - 1))
    w = float(np.clip((t_s - t[j - 1]) / max(t[j] - t[j - 1], 1e-12), 0.0, 1.0))
    return ((1.0 - w) * fit.reach_m[j - 1] + w * fit.reach_m[j],
            (1.0 - w) * fit.reach_cov_m2[j - 1] + w * fit.reach_cov_m2[j])


def _chi2(d: np.ndarray, cov: np.ndarray) -> float:
    return float(d @ solve(cov + 1e-12 * np.eye(3), d))


def _profile(fit: SegmentFit, points: list[Point3], radius_m: float, end: int) -> np.ndarray:
    # The chi-square of the points with the contact at each of the path's sample times, up to
    # the ``end``-th (inf beyond).
    out = np.full(len(fit.reach_t_s), np.inf)
    for i, t_c in enumerate(fit.reach_t_s[:end + 1]):
        before = [p for p in points if p.t_s <= t_c]
        after = [p for p in points if p.t_s > t_c]
        if len(after) < MIN_AFTER - 1:
            continue
        chi2 = 0.0
        for p in before:
            q, cov = _on_path(fit, p.t_s)
            chi2 += _chi2(p.position_m - q, cov + p.covariance)
        start = Point3(float(t_c), fit.reach_m[i], fit.reach_cov_m2[i], ())
        kin = kinematic_fit([start] + after, radius_m, t_ref=float(t_c))
        chi2 += _chi2(kin.position_m - start.position_m, start.covariance)
        for p in after:
            chi2 += _chi2(p.position_m - kin.predict(p.t_s)[0], p.covariance)
        out[i] = chi2
    return out


def _crossing_time(t: np.ndarray, chi2: np.ndarray, level: float, i: int, step: int) -> float:
    # Where the profile rises through ``level`` from its minimum at ``i`` (stepping by ``step``),
    # linear between samples; the path's end where it does not.
    j = i
    while 0 <= j + step < len(t) and chi2[j + step] <= level:
        j += step
    k = j + step
    if not 0 <= k < len(t) or not math.isfinite(chi2[k]):
        return float(t[j])
    w = (level - chi2[j]) / max(chi2[k] - chi2[j], 1e-12)
    return float(t[j] + w * (t[k] - t[j]))


def contact_on_path(fit: SegmentFit, points: list[Point3], goal: GoalFrame) -> Contact | None:
    """Where a segment's fitted path meets the motion after it (see the module docstring).

    Arguments:
        fit: the segment's fit (its path followed past its last observation).
        points: the ball's points after the segment, in time order (two cameras' or more:
            a lone camera's depth is its prediction's).
        goal: the goal frame.

    Returns:
        The :class:`Contact`, or None where the fit holds nothing, too few points follow it,
        or the path and one later motion do not meet on the path followed.
    """
    t = fit.reach_t_s
    if (t is None or len(t) < 3 or not math.isfinite(fit.margin_sigma_m)
            or not np.all(np.isfinite(fit.reach_cov_m2))):
        return None
    t_last = fit.observed_s[1]
    points = [p for p in points if t_last + 1e-9 < p.t_s <= t[-1] + AFTER_S]
    if len(points) < MIN_AFTER:
        return None
    end = len(t) - 1
    if not fit.rolling:
        # A flight's path meets the ground at the latest where it comes down to it: the
        # ground is a contact (followed on, the path runs into it).
        low = np.nonzero(fit.reach_m[:, 2] < goal.ball_radius_m)[0]
        if len(low):
            end = int(low[0])
    chi2 = _profile(fit, points, goal.ball_radius_m, end)
    i = int(np.argmin(chi2))
    # (The motion after: a position given by the path, a velocity and an acceleration.)
    dof = max(3 * len(points) - 6, 1)
    if (not math.isfinite(chi2[i]) or (i == end and end == len(t) - 1)
            or chi2[i] > dof + 5.0 * math.sqrt(2.0 * dof)):
        # The meeting is beyond the path followed, or the path and one motion after it do
        # not explain the points (a chi-square 5 standard deviations beyond its degrees of
        # freedom, as Tracker._one_motion holds one motion to).
        return None
    level = chi2[i] + chi2[i] / dof
    lo = _crossing_time(t, chi2, level, i, -1)
    hi = _crossing_time(t, chi2, level, i, +1)
    p = fit.reach_m[i]
    depth = float(goal.box_depth_m(p))
    span = np.linspace(lo, hi, 9)
    depths = goal.box_depth_m(np.array([_on_path(fit, s)[0] for s in span]))
    spread = 0.5 * float(np.max(depths) - np.min(depths))
    g = _depth_gradient(goal, p)
    grown = float(g @ fit.reach_cov_m2[i] @ g - g @ fit.reach_cov_m2[0] @ g)
    sigma = math.sqrt(fit.margin_sigma_m**2 + max(grown, 0.0) + spread**2)
    return Contact(float(t[i]), (lo, hi), p.copy(), depth, sigma, float(chi2[i]) / dof)


def deepest_at_contact(fit: SegmentFit, points: list[Point3], goal: GoalFrame) -> SegmentFit:
    """A segment's fit with its margin taken at the contact that ended it, where the path
    met the motion after it (:func:`contact_on_path`) deeper than the fit's own margin;
    else the fit as it is. A contact past the line whose fit never crossed it has the
    crossing on the path followed to the contact."""
    contact = contact_on_path(fit, points, goal)
    if contact is None or contact.depth_m <= fit.margin_m:
        return fit
    changes = dict(margin_m=contact.depth_m, margin_sigma_m=contact.sigma_m,
                   margin_t_s=contact.t_s, margin_point_m=contact.position_m)
    if contact.depth_m >= 0.0 and fit.crossing_m is None:
        changes.update(_crossing_on_path(fit, contact.t_s, goal))
    return dataclasses.replace(fit, **changes)


def _crossing_on_path(fit: SegmentFit, t_end_s: float, goal: GoalFrame) -> dict:
    # Where the followed path entered the goal box before ``t_end_s``: the first sample in
    # it, its error the path's there and the fit's margin error (which holds the cameras'
    # biases) in every direction, moved as :func:`~vision._crossing.assess` moves it.
    t = fit.reach_t_s
    inside = np.nonzero((goal.box_depth_m(fit.reach_m) >= 0.0) & (t <= t_end_s + 1e-12))[0]
    if not len(inside) or inside[0] == 0:
        return {}
    j = int(inside[0])
    p, v, cov = fit.reach_m[j], fit.reach_v_mps[j], fit.reach_cov_m2[j]
    along = crossing_along(v, _depth_gradient(goal, p))
    cc = along @ (cov + fit.margin_sigma_m**2 * np.eye(3)) @ along.T
    return dict(crossing_t_s=float(t[j]), crossing_m=p.copy(),
                crossing_sigma_m=(math.sqrt(max(cc[0, 0], 0.0)), math.sqrt(max(cc[2, 2], 0.0))),
                through_mouth=entry_face(goal, fit.reach_m[j - 1]) == (1, 0))
