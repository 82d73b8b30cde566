"""The Law 10 decision: goal, no goal, or an explicit ``uncertain`` — never a guess.

A track's margin is the deepest its fitted segments took the ball into the goal box (how far
the whole ball passed beyond the line, or by how much it failed to), with the standard error
of that segment's fit. A goal is called as soon as the margin is beyond ``K_SIGMA`` standard
errors above zero on an observed part of the path; the play's end (the ball gone, at rest
before the line long enough, or the stream's end) turns what is left into ``no_goal`` when the
margin is that far below zero, and ``uncertain`` when the interval straddles the line.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from ._crossing import SegmentFit

# A decision needs the margin this many standard errors from zero (3: a false goal one play
# in 740 even at the edge of the interval).
K_SIGMA = 3.0


class Verdict(enum.StrEnum):
    """The three answers."""

    GOAL = "goal"
    NO_GOAL = "no_goal"
    UNCERTAIN = "uncertain"


def verdict(margin_m: float, sigma_m: float, final: bool, k: float = K_SIGMA) -> Verdict | None:
    """The verdict a margin allows, or None while the play goes on and it is not a goal.

    Arguments:
        margin_m: the margin, m.
        sigma_m: its standard error, m.
        final: the play has ended.
        k: the standard errors needed.
    """
    if not (math.isfinite(margin_m) and math.isfinite(sigma_m)):
        return Verdict.UNCERTAIN if final else None
    if margin_m - k * sigma_m > 0.0:
        return Verdict.GOAL
    if not final:
        return None
    if margin_m + k * sigma_m < 0.0:
        return Verdict.NO_GOAL
    return Verdict.UNCERTAIN


@dataclass
class Decision:
    """A decision, as the judge reports it.

    Attributes:
        verdict: goal, no goal or uncertain.
        t_s: when the whole ball crossed (a goal) or came nearest to crossing, s.
        frame: the frame at which the decision was taken.
        decided_t_s: that frame's time, s.
        x_m, z_m: where the ball centre was at ``t_s``, m.
        margin_m: the signed margin, m.
        uncertainty_m: its standard error, m.
        track: the ball track's id.
        reason: why (for ``uncertain`` and ``no_goal``), one line.
        extra: further fields for the JSON line.
    """

    verdict: Verdict
    t_s: float
    frame: int
    decided_t_s: float
    x_m: float
    z_m: float
    margin_m: float
    uncertainty_m: float
    track: int
    reason: str = ""
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The ``--json`` line of the decision."""
        out = {"event": self.verdict.value, "t": _round(self.t_s, 6), "frame": self.frame,
               "x": _round(self.x_m, 4), "z": _round(self.z_m, 4),
               "margin_m": _round(self.margin_m, 4),
               "uncertainty_m": _round(self.uncertainty_m, 4),
               "decided_t": _round(self.decided_t_s, 6),
               "latency_s": _round(self.decided_t_s - self.t_s, 4), "track": self.track}
        if self.reason:
            out["reason"] = self.reason
        out.update(self.extra)
        return out


def _round(v: float, digits: int):
    return None if v is None or not math.isfinite(v) else round(float(v), digits)


def best_fit(fits: list[SegmentFit]) -> SegmentFit | None:
    """The segment fit with the deepest margin (the one Law 10 is decided on), among those
    that are a ball's path (a fit with an infinite uncertainty only when there is no other)."""
    valid = [f for f in fits if math.isfinite(f.margin_sigma_m)]
    return max(valid or fits, key=lambda f: f.margin_m, default=None)


def no_goal_doubt(fits: list[SegmentFit], deepest: SegmentFit) -> SegmentFit | None:
    """The segment at rest that leaves a no-goal in doubt, if any.

    A ball that ends at rest lies where it came to its deepest: its rest is the play's last
    word on the margin, however well the approach before it was seen. So no goal needs the
    rest certainly short too, not only the deepest segment (a ball at rest seen by one
    camera, after a closer look at its approach, may lie over the line; or a segment that
    rolls on past the deepest one's last frame, hidden by a keeper's hands, and comes to
    rest). Returns the fit at or ending at
    rest other than ``deepest`` (with a finite uncertainty) whose ``margin + K_SIGMA sigma``
    reaches furthest past the line, when that is at or past it; else None. (A short, loose
    segment in motion, a clearance's first frames, is no such doubt: its ends are the
    neighbours' and better seen there.)"""
    # (A segment at rest throughout also ends at rest: ``ends_at_rest`` covers both.)
    doubt = [f for f in fits if f is not deepest and f.ends_at_rest
             and math.isfinite(f.margin_sigma_m)
             and f.margin_m + K_SIGMA * f.margin_sigma_m >= 0.0
             # (A lone camera's rest that no depth scale within 3 errors of its own puts
             # in the goal box is certainly short, whatever its margin's error.)
             and (f.scaled_depth_m is None or f.scaled_depth_m >= 0.0)]
    return max(doubt, key=lambda f: f.margin_m + K_SIGMA * f.margin_sigma_m, default=None)


def started_inside(fit: SegmentFit) -> bool:
    """Whether a segment began behind the line: in the goal box at its first observation
    (its "crossing" is that observation), or entering the box other than through the goal
    mouth (over its top or through its sides or back, where the net is: the segment began
    after a contact in the goal, and its entry is the fit's extrapolation), not the ball's
    crossing of the line."""
    return fit.crossing_t_s is not None and (fit.crossing_t_s <= fit.observed_s[0] + 1e-6
                                             or not fit.through_mouth)


def decision_from_fit(fit: SegmentFit, v: Verdict, frame: int, decided_t_s: float,
                      reason: str = "", earlier: list[SegmentFit] = ()) -> Decision:
    """A :class:`Decision` from the segment fit it rests on.

    ``earlier``: the track's other fits. A goal decided on a segment that began inside the
    goal (after a contact there: the bar, the ground, the net) has its crossing on the
    segment before, which crossed the line: that one's crossing is reported (the latest
    earlier segment that crossed, where its fit holds)."""
    crossing = fit
    if v is Verdict.GOAL and started_inside(fit):
        crossed = [f for f in earlier if f.segment < fit.segment and f.crossing_m is not None
                   and not started_inside(f) and math.isfinite(f.margin_sigma_m)]
        if crossed:
            crossing = max(crossed, key=lambda f: f.segment)
    if v is Verdict.GOAL and crossing.crossing_m is not None:
        t, x, z = crossing.crossing_t_s, crossing.crossing_m[0], crossing.crossing_m[2]
        extra = {"crossing_sigma_m": [_round(s, 4) for s in crossing.crossing_sigma_m]}
        if crossing is not fit:
            extra["crossing_segment"] = crossing.segment
        elif started_inside(fit):
            extra["crossing_observed"] = False
    else:
        t, x, z = fit.margin_t_s, fit.margin_point_m[0], fit.margin_point_m[2]
        extra = {}
    extra["segment"] = fit.segment
    extra["model"] = "rolling" if fit.rolling else "aero"
    extra["fit_rms_px"] = _round(fit.rms_px, 3)
    return Decision(v, t, frame, decided_t_s, x, z, fit.margin_m, fit.margin_sigma_m,
                    fit.track, reason, extra)
