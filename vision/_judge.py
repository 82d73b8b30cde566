"""The streaming judge: frames in, Law 10 decisions out, as soon as they are certain.

:class:`Judge` takes one frame per camera per instant (from files, live cameras, or arrays),
keeps bounded state (a background per camera, the tracks' recent observations), and returns
decisions as they are made:

- a **goal** the first instant a fitted segment puts the whole ball certainly past the line
  on its observed path — the crossing itself located between frames by the fit;
- at the play's end (the ball lost or gone from the goal, or :meth:`Judge.finish`), **no goal**
  or **uncertain** for a ball that came near the goal and did not certainly score.

Fits are triggered by events, not run every frame: a ball that the raw 3D points put behind
the line, a segment closed by a contact near the goal, a ball at rest near the line, a track's
end. Everything else per frame is a few small-window OpenCV operations per camera.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from kickopt._presets import AIR_DENSITY_KGPM3, GRAVITY_MPS2, get_preset

from . import _linalg
from ._calibration import Calibration
from ._camera import project
from ._contact import deepest_at_contact
from ._crossing import (
    LONE_DEPTH_SCALES,
    LONE_GROUND_RMS_PX,
    SegmentFit,
    SegmentFitter,
    contact_knot,
    contact_knot_back,
    passive_speed_limit,
)
from ._decision import (
    K_SIGMA,
    Decision,
    Verdict,
    best_fit,
    decision_from_fit,
    no_goal_doubt,
    started_inside,
    verdict,
)
from ._detect import BallDetector
from ._frame_check import FRAME_EDGE_RATIO_RIG, frame_edge_ratio, frame_mismatch
from ._goal import GoalFrame
from ._track import (
    FALL_SIGMAS,
    MAX_SPEED_MPS,
    RAY_WINDOW,
    Track,
    Tracker,
    kinematic_fit,
    kinematic_fit_free,
    on_the_ground,
)
from ._video import Frame, instant_rate

# A segment is worth a physics fit when its raw points come this close to the goal box, m.
NEAR_BOX_M = 0.6
# A play at the goal: the ball came this close to the goal box, m.
RELEVANT_M = 2.5
# Where along its ray a lone camera's point could be at all (a blob merged with something,
# or cut by it, has a size far from the ball's): what "never near the goal" is judged on.
LONE_RAY_SCALES = tuple(np.linspace(0.3, 3.0, 28))
# How much of a segment's end, s, tells whether the ball was rolling when it ended: at 240
# frames/s 24 instants, over which a ball arriving from the air at 1 m/s or more falls 10 cm
# (on_the_ground's tolerance is 3 sigma or 3 cm).
ENDED_ROLLING_S = 0.1
# How much larger a goal's crossing's stated errors may grow, fitted near the crossing, for
# that fit to stand for the crossing (see Judge._crossing_near; on the kept clips every
# other refit grew them by 1.22 times at most, shot-1601's by 2.1).
NEAR_SIGMA_GROWTH = 1.5


@dataclass
class _TrackState:
    fits: dict[int, SegmentFit] = field(default_factory=dict)
    goal: Decision | None = None
    final: Decision | None = None
    relevant: bool = False
    deepest_raw: tuple[float, float, float, float] | None = None  # depth, sigma, t, frame
    deepest_point: np.ndarray | None = None
    # The deepest any of its rays could have put it (a lone camera), m.
    deepest_ray_m: float = -math.inf
    last_fit_instant: int = -10**9
    # The ball was seen outside the goal box (so a goal has its crossing observed).
    seen_outside: bool = False


def track_velocity(observations, radius_m: float) -> np.ndarray:
    """A segment's velocity at its first observation (a local kinematic fit), m/s."""
    k = kinematic_fit([o.point for o in observations], radius_m, t_ref=observations[0].t_s)
    return k.velocity_mps


def segments_join(before: list, after: list, radius_m: float) -> bool:
    """Whether two consecutive segments' points can be one ball's.

    A contact changes the velocity, never the position, and adds no speed beyond the faster
    of the two segments' own: between the last point of one and the first of the next the
    ball moves at most that speed times the gap. A jump beyond that by 5 standard errors (of
    the two ends, along the jump) is another object followed into the same track.

    Arguments:
        before: the earlier segment's last points (:class:`~vision._reconstruct.Point3`).
        after: the later segment's first points.
        radius_m: the ball's radius, m.
    """
    if len(before) < 2 or len(after) < 2:
        return True
    k0 = kinematic_fit(before, radius_m, t_ref=before[-1].t_s)
    k1 = kinematic_fit(after, radius_m, t_ref=after[0].t_s)
    gap = after[0].t_s - before[-1].t_s
    jump = k1.position_m - k0.position_m
    length = float(np.linalg.norm(jump))
    if length < 1e-9:
        return True
    speed = min(max(float(np.linalg.norm(k0.velocity_mps)),
                    float(np.linalg.norm(k1.velocity_mps))), MAX_SPEED_MPS)
    d = jump / length
    sigma = math.sqrt(max(float(d @ (k0.covariance[:3, :3] + k1.covariance[:3, :3]) @ d), 0.0))
    return length - speed * gap <= 5.0 * sigma + 0.05


DISAGREE = "the cameras disagree (out of sync, miscalibrated, or a video too poor)"
MOUTH_DOUBT = ("in the goal, but where it crossed the line is not known well enough to tell it "
               "passed between the posts and under the bar")
UNSEEN_ENTRY = ("in the goal, but no part of its path seen crossing the line between the posts "
                "and under the bar: how it got there (over the line, or round the frame) was "
                "not seen")
EMPTY_PATH = ("another camera saw nothing where the fitted path puts the ball (another object "
              "taken for it, or two objects' rays that happened to meet)")
# The most lift and drag coefficients a ball's flight has (`Judge._carried`): the saturating
# lift law's ceiling (kickopt SaturatingLift, c_max = 0.375: Asai et al. 2007, Goff & Carré
# 2010) and the subcritical drag of Goff & Carré (2010) eq. 3 (0.155 + 0.346).
MAX_LIFT_COEFFICIENT = 0.375
MAX_DRAG_COEFFICIENT = 0.501
# What a constant acceleration over a tenth of a second or more leaves out of a ball's
# flight (the air's force changes with the speed along the path), m/s^2.
CARRIED_SLACK_MPS2 = 1.0
# How many instants at which another camera showed its background alone where a goal's fitted
# path put the ball make that path no ball's (`Judge._through_empty`): one may be a blur the
# test misses; mp4g wide-502's ghost path ran through 20 or more.
EMPTY_MIN = 3


def _sigmas(sigma) -> tuple[float, float]:
    # A crossing's stated errors ``(x, z)``, m: inf for one not known.
    if sigma is None:
        return math.inf, math.inf
    sx, sz = (math.inf if s is None else s for s in sigma)
    return sx, sz


class Judge:
    """Judges a stream of synchronised frames.

    Arguments:
        calibration: the cameras, the goal and the ball.
        warm_up: compile the physics fits now (else at the first fit).
    """

    def __init__(self, calibration: Calibration, *, warm_up: bool = False):
        self.calibration = calibration
        self.cameras = calibration.cameras
        self.goal = GoalFrame.from_calibration(calibration)
        self.detectors = [BallDetector(c, self.goal) for c in self.cameras]
        self.tracker = Tracker(self.cameras, self.goal, self.detectors)
        self.fitter = SegmentFitter(self.cameras, self.goal, calibration.goal.preset)
        # The instants' rate (the fastest camera's: `synchronised`), for counts of instants.
        self.fps = instant_rate(self.cameras)
        # Each camera's background is its own: built from 5 of its frames 1/60 s apart,
        # blended every 1/30 s of its frames (at its own rate, as it has frames at only some
        # of the instants when it is slower than the fastest).
        self._spacing = [max(1, int(round(c.fps / 60.0))) for c in self.cameras]
        self._init_needed = [4 * n + 1 for n in self._spacing]
        # (How many instants the first of those take, at most: instants buffered meanwhile.)
        self._init_instants = max(int(math.ceil(n * self.fps / c.fps))
                                  for n, c in zip(self._init_needed, self.cameras, strict=True))
        self._buffer: list[list[Frame | None]] = []
        self._init_frames: list[list[Frame]] = [[] for _ in self.cameras]
        self._update_every = [max(1, int(round(c.fps / 30.0))) for c in self.cameras]
        self._alpha = [min(0.05, 1.5 / (2.0 * c.fps / n))
                       for c, n in zip(self.cameras, self._update_every, strict=True)]
        self._warm_frames = [int(0.3 * c.fps) for c in self.cameras]
        self._camera_frames = [0] * len(self.cameras)
        self.instants = 0
        self.frames_seen = 0
        self.states: dict[int, _TrackState] = {}
        self.decisions: list[Decision] = []
        self.fit_seconds = 0.0
        self.fits = 0
        # Warnings about the input that do not stop the judging (a camera whose calibration
        # does not match its video), for the caller to report and clear.
        self.warnings: list[str] = []
        self._frame_checks: list[threading.Thread] = []
        self._frame_ratios: dict[int, float] = {}
        self.last_frame = -1
        self.last_t_s = math.nan
        _linalg.load()
        if warm_up:
            self.fitter.warm_up()

    # ------------------------------------------------------------------------- streaming

    def feed(self, frames: list[Frame | None]) -> list[Decision]:
        """Process one instant; returns the decisions made at it."""
        self.frames_seen += sum(f is not None for f in frames)
        if not all(d.ready for d, f in zip(self.detectors, frames, strict=True)
                   if f is not None):
            self._buffer.append(frames)
            for k, f in enumerate(frames):
                if f is not None and not self.detectors[k].ready:
                    bucket = self._init_frames[k]
                    bucket.append(f)
                    if len(bucket) >= self._init_needed[k]:
                        self._initialise(k, bucket[:: self._spacing[k]][:5])
                        self._init_frames[k] = []
            if len(self._buffer) < self._init_instants and not all(
                    d.ready for d, f in zip(self.detectors, frames, strict=True) if f is not None):
                return []
            pending, self._buffer = self._buffer, []
            out = []
            for group in pending:
                out.extend(self._process(group))
            return out
        return self._process(frames)

    def _initialise(self, k: int, frames: list[Frame]) -> None:
        # Camera k's background, and whether the goal frame is where its calibration says
        # (beside the judging: 30-90 ms of a 1280x720 image, 10-20 instants at 240 fps).
        self.detectors[k].initialise(frames)
        luma = np.array(self.detectors[k].bg_y)  # (the background blends on meanwhile)
        check = threading.Thread(target=self._check_frame, args=(k, luma), daemon=True)
        check.start()
        self._frame_checks.append(check)

    def _join_frame_checks(self) -> None:
        for check in self._frame_checks:
            check.join(timeout=10.0)
        self._frame_checks = [c for c in self._frame_checks if c.is_alive()]

    def _check_frame(self, k: int, luma: np.ndarray) -> None:
        ratio = frame_edge_ratio(self.cameras[k], self.goal, luma,
                                 self.detectors[k].frame_tubes)
        self._frame_ratios[k] = ratio
        warning = frame_mismatch(self.cameras[k], ratio)
        if warning is not None:
            self.warnings.append(warning)

    def _process(self, frames: list[Frame | None]) -> list[Decision]:
        usable = [f if f is not None and self.detectors[k].ready else None
                  for k, f in enumerate(frames)]
        if all(f is None for f in usable):
            return []
        self.instants += 1
        result = self.tracker.step(usable)
        # The instant's latest frame (cameras at other rates or starts take theirs at other
        # times): a decision at this instant is made no earlier than it was taken.
        first = max((f for f in usable if f is not None), key=lambda f: f.t_s)
        self.last_frame, self.last_t_s = first.index, first.t_s
        out: list[Decision] = []
        ball = result.ball
        if ball is not None and result.confirmed_now:
            state = self.states.setdefault(ball.id, _TrackState())
            before = self.states.get(ball.continues) if ball.continues is not None else None
            if before is not None:
                # The same ball in a new track: what was seen and decided carries over.
                state.seen_outside, state.relevant = before.seen_outside, before.relevant
                state.goal = before.goal
            # Catch up on the observations made before the track was confirmed.
            for obs in ball.observations:
                self._note_raw(ball, obs)
        if ball is not None:
            state = self.states.setdefault(ball.id, _TrackState())
            # Once the play's goal is given, the rest of the track only needs to be followed.
            self.tracker.precise = state.goal is None
            if result.new_observation:
                self._note_raw(ball, ball.last)
                out.extend(self._maybe_goal(ball, state, first))
            if result.closed_segment is not None:
                out.extend(self._segment_closed(ball, result.closed_segment, state, first))
            out.extend(self._maybe_rest(ball, state, first))
        for track in self.tracker.finished:
            state = self.states.get(track.id)
            if state is not None and state.final is None and state.goal is None:
                out.extend(self._finalise(track, state, first))
            elif state is not None and state.final is None:
                state.final = state.goal
        self.tracker.finished = [t for t in self.tracker.finished
                                 if self.states.get(t.id) is None or
                                 self.states[t.id].final is None]
        alphas: list[float | None] = [None] * len(usable)
        for k, f in enumerate(usable):
            if f is None:
                continue
            self._camera_frames[k] += 1
            n = self._camera_frames[k]
            if n <= self._warm_frames[k]:
                # A camera's first 0.3 s: a ball in view from the first frame leaves a ghost
                # in the median background; a fast blend (the tracked candidates frozen)
                # clears it.
                alphas[k] = 0.3 if n % 2 == 0 else None
            elif n % self._update_every[k] == 0:
                alphas[k] = self._alpha[k]
        if any(a is not None for a in alphas):
            self._update_backgrounds(usable, alphas)
        self.decisions.extend(out)
        return out

    def finish(self) -> list[Decision]:
        """End of the stream: every play still open is decided."""
        out: list[Decision] = []
        if self._buffer:
            # A stream shorter than the background needs: use what there is.
            for k, d in enumerate(self.detectors):
                if not d.ready and self._init_frames[k]:
                    self._initialise(k, self._init_frames[k][:: self._spacing[k]][:5])
            pending, self._buffer = self._buffer, []
            for group in pending:
                out.extend(self._process(group))
        self._join_frame_checks()
        ball = self.tracker.ball
        tracks = ([ball] if ball is not None else []) + list(self.tracker.finished)
        for track in tracks:
            state = self.states.get(track.id)
            if state is None or state.final is not None or state.goal is not None:
                continue
            open_play = track is ball and self._heading_in(track)
            out.extend(self._finalise(track, state, None, open_play=open_play))
        # The segments no refinement has searched as they now stand (the open one, a lost
        # track's last, any after the play was decided) are cut at their contacts too.
        for track in self.tracker.history:
            k = 0
            while k < len(track.segments):
                k = self.tracker.refine(track, k, every_part=True)[-1] + 1
        self.decisions.extend(out)
        return out

    # ------------------------------------------------------------------------- decisions

    def _nearest_m(self, observations) -> float:
        """The deepest the raw points of some observations come into the goal box, m.

        A lone camera's depth is its blob's size, whose measured/true ratio runs from 0.57
        to 0.99 (10th to 90th percentile; a small, blurred, shaded ball:
        benchmarks/README.md): its points count anywhere along their rays in that range,
        which the physics fit then narrows down (gravity's curvature)."""
        pts = np.array([o.point.position_m for o in observations])
        depth = float(np.max(self.goal.box_depth_m(pts)))
        # (In a rig of several cameras a point one camera alone saw has its depth from the
        # track's prediction, and the play is decided where the others see it too.)
        if len(self.cameras) == 1:
            c = self.cameras[0].centre_m
            for scale in LONE_DEPTH_SCALES:
                depth = max(depth, float(np.max(self.goal.box_depth_m(c + scale * (pts - c)))))
        return depth

    def _note_raw(self, track: Track, obs) -> None:
        state = self.states[track.id]
        p = obs.point.position_m
        depth = float(self.goal.box_depth_m(p))
        if depth < -0.05:
            state.seen_outside = True
        # The deepest it may have come (along its rays, for a lone camera).
        depth = max(depth, self._nearest_m([obs]))
        if depth > -RELEVANT_M:
            state.relevant = True
        if len(self.cameras) == 1:
            c = self.cameras[0].centre_m
            rays = c + np.asarray(LONE_RAY_SCALES)[:, None] * (p - c)
            state.deepest_ray_m = max(state.deepest_ray_m,
                                      float(np.max(self.goal.box_depth_m(rays))))
        else:
            state.deepest_ray_m = max(state.deepest_ray_m, depth)
        if state.deepest_raw is None or depth > state.deepest_raw[0]:
            sigma = math.sqrt(max(float(obs.point.covariance[1, 1]), 0.0))
            state.deepest_raw = (depth, sigma, obs.t_s, obs.frame)
            state.deepest_point = p.copy()

    def _refine(self, track: Track, segment: int, every_part: bool = False) -> list[int]:
        # Cut a segment where a contact hides in it, before its physics fit.
        parts = self.tracker.refine(track, segment, every_part)
        if len(parts) > 1:
            state = self.states[track.id]
            state.fits = {k: v for k, v in state.fits.items() if k < segment}
        return parts

    def _fit(self, track: Track, segment: int, closed: bool,
             end_knot=None, until_s: float | None = None,
             end_by_pairs: bool = False, near_s: float | None = None) -> SegmentFit | None:
        # ``end_by_pairs``: ``end_knot`` comes from a fit of two cameras or more. ``near_s``:
        # the path fitted near that time (see SegmentFitter.fit), not kept as the segment's.
        start = time.perf_counter()
        # Whether the ball may have been in the air just before (unless the segment before
        # it was a roll that explains its images, or there was none).
        before = self.states[track.id].fits.get(segment - 1)
        if before is not None:
            rolled = before.rolling and before.rms_px <= LONE_GROUND_RMS_PX
        else:
            # Not fitted yet (a roll far from the goal is not): its points say.
            rolled = segment > 0 and self._ended_rolling(track, segment - 1)
        knot = self._knot(track, segment, before)
        # A contact placed by two cameras or more pins a lone camera's path after it; off
        # the ground, a post or the bar the ball leaves it no faster than it came.
        by_pairs = knot is not None and not before.lone
        fit = self.fitter.fit(track, segment, closed=closed,
                              after_flight=segment > 0 and not rolled,
                              knot=knot, end_knot=end_knot, until_s=until_s,
                              pins=(by_pairs, end_by_pairs),
                              speed_limit_mps=passive_speed_limit(
                                  before, track.segment_points(segment)[0].t_s,
                                  1.0 / self.fitter.fps, self.goal) if by_pairs else None,
                              near_s=near_s)
        self.fit_seconds += time.perf_counter() - start
        self.fits += 1
        if near_s is not None:
            return fit
        if fit is not None:
            self.states[track.id].fits[segment] = fit
        self.states[track.id].last_fit_instant = self.instants
        return fit

    def _ended_rolling(self, track: Track, segment: int) -> bool:
        # Only the points two cameras or more placed: a lone camera's depth, and so its
        # height, is its prediction's.
        obs = track.segment_points(segment)
        if not obs:
            return False
        end = [o for o in obs if o.t_s >= obs[-1].t_s - ENDED_ROLLING_S and len(o.blobs) >= 2]
        if len(end) < 5 or end[-1].t_s - end[0].t_s < 0.5 * ENDED_ROLLING_S:
            return False
        pos = np.array([o.point.position_m for o in end])
        cov = np.array([o.point.covariance for o in end])
        return on_the_ground(pos, cov, self.goal.ball_radius_m)

    def _knot(self, track: Track, segment: int, before: SegmentFit | None):
        # Where the contact that began this segment happened, by the previous segment's fit
        # (position is continuous through a contact): only right after that segment.
        if before is None or segment <= 0:
            return None
        obs = track.segment_points(segment)
        prev = track.segment_points(segment - 1)
        if len(obs) < 2 or not prev or abs(prev[-1].t_s - before.observed_s[1]) > 1e-9:
            return None
        v_next = track_velocity(obs[:6], self.goal.ball_radius_m)
        return contact_knot(before, obs[0].t_s, v_next, self.goal)

    @property
    def _cameras_disagree(self) -> bool:
        # Rays that missed each other at instant after instant (`Tracker.rays_disagree`), or
        # no camera seeing the goal frame where its calibration puts it.
        return self.tracker.rays_disagree or self._frames_misplaced

    @property
    def _frames_misplaced(self) -> bool:
        # No camera of a rig sees the goal frame where its calibration puts it (the videos in
        # another order than the calibration's cameras): never so on the benchmark's clips,
        # where the better camera of a rig reads 2.05 or more.
        if len(self.cameras) < 2:
            return False
        self._join_frame_checks()
        return (len(self._frame_ratios) == len(self.cameras)
                and all(r < FRAME_EDGE_RATIO_RIG for r in self._frame_ratios.values()))

    def _emit_goal(self, track: Track, state: _TrackState, fit: SegmentFit,
                   frame: Frame, closed: bool = False) -> list[Decision]:
        if self._cameras_disagree:
            return []  # cameras out of sync: the end of the stream says so, no goal
        if not state.seen_outside:
            # First seen inside the goal: its crossing was not seen; the play's end says
            # uncertain (never a goal on a ball that may have come in any way).
            return []
        prev = fit.segment - 1
        if (started_inside(fit) and prev >= 0 and prev not in state.fits
                and len(track.segments[prev]) >= 3):
            # The goal rests on a segment that began behind the line (a contact there: the
            # keeper's hands, the net) and the one before it, which crossed, has no fit yet
            # (it was split off just now): its crossing is the one to report.
            self._fit(track, prev, closed=True)
        decision = decision_from_fit(fit, Verdict.GOAL, frame.index, frame.t_s,
                                     earlier=list(state.fits.values()))
        if self._goal_doubt(track, fit, decision) is not None:
            return []  # (the play's end says uncertain)
        self._crossing_near(track, fit, decision, closed)
        state.goal = decision
        return [decision]

    def _crossing_near(self, track: Track, fit: SegmentFit, decision: Decision,
                       closed: bool) -> None:
        """Where and when a goal's flight crossed, from its path fitted near the crossing.

        The window fitted for the decision spans up to 0.3 s of flight; far from the crossing
        its observations place the path there through the model, and the model leaves out
        an acceleration of MODEL_ACCEL_SIGMA_MPS2 (the same window refitted with each
        centre's error widened by what that bends the path over its time from the crossing,
        :func:`~vision._crossing.model_sigma_px`). Each camera's centres are off the same
        way over a segment (shading, a part of the ball seen), and a path from one camera's
        biased centres, carried by the model over the window, moves the crossing further
        than the same bias near it does. The decision (its verdict and margin) stays the
        first fit's; its crossing (``t``, ``x``, ``z`` and their stated errors) is the
        refit's, where that is a flight of two cameras or more entering through the mouth
        and inside it by K_SIGMA of its errors (as the decision's was). Only a crossing of
        the fit's own segment, seen."""
        if (fit.rolling or fit.lone or fit.crossing_m is None
                or not 0 <= fit.segment < len(track.segments)
                or decision.extra.get("crossing_observed") is False
                or "crossing_segment" in decision.extra
                or "crossing_at_contact" in decision.extra):
            return
        near = self._fit(track, fit.segment, closed=closed, near_s=fit.crossing_t_s)
        if (near is None or near.rolling or near.lone or near.crossing_m is None
                or not near.through_mouth or not math.isfinite(near.margin_sigma_m)
                or near.crossing_sigma_m is None):
            return
        x, z = float(near.crossing_m[0]), float(near.crossing_m[2])
        sx, sz = near.crossing_sigma_m
        if not self._inside_mouth(x, z, sx, sz):
            return
        if max(sx / max(fit.crossing_sigma_m[0], 1e-9),
               sz / max(fit.crossing_sigma_m[1], 1e-9)) > NEAR_SIGMA_GROWTH:
            # The crossing rests on the observations far from it (those near it, few or
            # poor, place it no better than half as well again as the whole window): the
            # refit has too little to place it by, and the decision's stands (2cam-240
            # shot-1601: 2.1 times the errors, 42 mm off against 6.7; benchmarks/README.md).
            return
        decision.t_s, decision.x_m, decision.z_m = float(near.crossing_t_s), x, z
        decision.extra["crossing_sigma_m"] = [round(float(sx), 4), round(float(sz), 4)]

    def _goal_doubt(self, track: Track, fit: SegmentFit, decision: Decision) -> str | None:
        """Why a goal ``decision`` on ``fit`` is not certain after all (its reason for
        ``uncertain``), or None.

        The fitted path (or that of the segment whose crossing is reported) runs where
        another camera saw nothing (:meth:`_through_empty`). Or deep in the goal, but no
        segment of the track seen crossing the line through the mouth, nor the crossing seen
        at a contact (:meth:`_entered_between`): how it got in (over the line, round the
        frame, or another object taken for the ball) was not seen. Or its crossing may have
        been outside the mouth (:meth:`_inside_mouth`)."""
        crossed = decision.extra.get("crossing_segment")
        state = self.states.get(track.id)
        crossing_fit = None if crossed is None or state is None else state.fits.get(crossed)
        if any(self._through_empty(track, f) for f in (fit, crossing_fit) if f is not None):
            return EMPTY_PATH
        if decision.extra.get("crossing_observed") is False:
            return None if self._entered_between(track, fit.segment, decision) else UNSEEN_ENTRY
        sigma = decision.extra.get("crossing_sigma_m")
        if sigma is None:
            return None
        return (None if self._inside_mouth(decision.x_m, decision.z_m, *_sigmas(sigma))
                else MOUTH_DOUBT)

    def _through_empty(self, track: Track, fit: SegmentFit) -> bool:
        """Whether the fitted path of ``fit`` puts the ball, at ``EMPTY_MIN`` instants or
        more, where another camera showed its background alone (the empty discs the tracker
        found about a lone camera's points, :class:`~vision._track.EmptyDisc`): that camera
        would have seen the ball there. A path fitted to one camera's images of another
        object, or to two objects' rays that happened to meet, goes where the ball is not;
        the ball's own path, placed along the lone camera's rays by the physics where the
        tracker's prediction put them wrongly, passes elsewhere."""
        if fit.path_t_s is None or not 0 <= fit.segment < len(track.segments):
            return False
        t0, t1 = float(fit.path_t_s[0]), float(fit.path_t_s[-1])
        hits = 0
        for obs in track.segment_points(fit.segment):
            for disc in obs.empty:
                if not t0 <= disc.t_s <= t1:
                    continue
                p = np.array([np.interp(disc.t_s, fit.path_t_s, fit.path_m[:, i])
                              for i in range(3)])
                u, v = project(self.cameras[disc.camera], p[None])[0]
                if math.hypot(u - disc.u_px, v - disc.v_px) <= disc.reach_px:
                    hits += 1
        return hits >= EMPTY_MIN

    def _inside_mouth(self, x_m: float, z_m: float, sigma_x_m: float,
                      sigma_z_m: float) -> bool:
        # A crossing centre ``K_SIGMA`` standard errors inside the posts and under the bar on
        # the plane ``y = r`` (one camera along the line, its depth across the posts unknown,
        # may put it round the post, into the side netting).
        r = self.goal.ball_radius_m
        return bool(abs(x_m) + K_SIGMA * sigma_x_m <= self.goal.outer_half_width_m - r
                    and z_m + K_SIGMA * sigma_z_m <= self.goal.top_m - r)

    def _entered_between(self, track: Track, index: int, decision: Decision) -> bool:
        """Whether a segment that began inside the goal (by its fit) was entered through the
        mouth from the segment before it, the crossing seen at the contact between them (the
        keeper's hands as the ball rolls over: the fit of the later part puts the whole of it
        behind the line); if so ``decision`` says so (``crossing_at_contact``).

        The two must be one ball's (:func:`segments_join`), and their points about the
        contact (the earlier one's last, the later one's first) must go from short of the
        plane ``y = r`` to past it, between two points less than two ball diameters apart whose
        straight path crosses it within the mouth, 3 standard errors inside the posts and
        under the bar."""
        if index < 1 or not self._joins_next(track, index - 1):
            return False
        before = track.segment_points(index - 1)
        if len(before) < 3:
            return False
        points = [o.point for o in before[-8:] + track.segment_points(index)[:24]]
        r = self.goal.ball_radius_m
        for a, b in zip(points, points[1:], strict=False):
            pa, pb = a.position_m, b.position_m
            # (Two points less than two diameters apart: the crossing seen, not a jump from
            # one object to another.)
            if pa[1] < r <= pb[1] and float(np.linalg.norm(pb - pa)) <= 4.0 * r:
                break
        else:
            return False
        w = (r - pa[1]) / (pb[1] - pa[1])
        c = pa + w * (pb - pa)
        cov = (1.0 - w) ** 2 * a.covariance + w**2 * b.covariance
        sx, sz = math.sqrt(max(cov[0, 0], 0.0)), math.sqrt(max(cov[2, 2], 0.0))
        fit_sigma = decision.extra.get("crossing_sigma_m")
        if len(set(a.cameras) | set(b.cameras)) == 1:
            # One camera's points lie where the track's prediction put them along its rays;
            # how far along them is known no better than the fit of the later part says
            # (its crossing's error holds the depth's scale: the ball's size, or gravity).
            fsx, fsz = _sigmas(fit_sigma)
            sx, sz = max(sx, fsx), max(sz, fsz)
        if not self._inside_mouth(float(c[0]), float(c[2]), sx, sz):
            return False
        # (The crossing reported stays the later segment's first point, its fit's: two raw
        # points place it no better. But the ball crossed somewhere between them, so its error
        # is no less than theirs: the fit's, of a path begun past the line, says only where
        # that path began.)
        if fit_sigma is not None:
            decision.extra["crossing_sigma_m"] = [
                None if f is None else round(max(f, s), 4)
                for f, s in zip(fit_sigma, (sx, sz), strict=True)]
        decision.extra.pop("crossing_observed", None)
        decision.extra["crossing_at_contact"] = [index - 1, index]
        return True

    def _maybe_goal(self, track: Track, state: _TrackState, frame: Frame) -> list[Decision]:
        if state.goal is not None or not track.confirmed or self._cameras_disagree:
            return []
        obs = track.last
        depth = float(self.goal.box_depth_m(obs.point.position_m))
        sigma = math.sqrt(max(float(obs.point.covariance[1, 1]), 0.0))
        if depth - 3.0 * sigma <= 0.0:
            return []
        self._refine(track, track.segments[-1].index)
        segment = track.segments[-1]
        if len(segment) < 4:
            return []
        fit = self._fit(track, segment.index, closed=False)
        if fit is None:
            return []
        if verdict(fit.margin_m, fit.margin_sigma_m, final=False) is Verdict.GOAL:
            return self._emit_goal(track, state, fit, frame)
        return []

    def _segment_closed(self, track: Track, index: int, state: _TrackState,
                        frame: Frame) -> list[Decision]:
        obs = track.segment_points(index)
        if len(obs) < 3:
            return []
        if state.goal is not None or self._nearest_m(obs) < -NEAR_BOX_M:
            # Nothing to decide in it, but the written track (`--track`, the input of
            # `kickopt fit`) must never run across a contact: cut at every one.
            self._refine(track, index, every_part=True)
            return []
        for part in self._refine(track, index):
            if len(track.segments[part]) < 3:
                continue
            fit = self._fit(track, part, closed=True)
            if fit is not None and verdict(fit.margin_m, fit.margin_sigma_m,
                                           final=False) is Verdict.GOAL:
                return self._emit_goal(track, state, fit, frame, closed=True)
        return []

    def _maybe_rest(self, track: Track, state: _TrackState, frame: Frame) -> list[Decision]:
        # A ball slowing to rest near the line: fit it now and then (a keeper's save behind
        # the line is a goal while the ball still lies there).
        if state.goal is not None or not track.confirmed or self._cameras_disagree:
            return []
        if self.instants - state.last_fit_instant < max(4, int(self.fps / 8)):  # 1/8 s
            return []
        seg = track.segments[-1]
        if len(seg) < 6:
            return []
        last = track.last.point.position_m
        if abs(last[1] - self.goal.ball_radius_m) > 0.4:
            return []
        kin = track.kinematics(self.goal.ball_radius_m)
        if np.linalg.norm(kin.velocity_mps) > 1.0:
            return []
        self._refine(track, seg.index)
        seg = track.segments[-1]
        if len(seg) < 4:
            return []
        fit = self._fit(track, seg.index, closed=False)
        if fit is not None and verdict(fit.margin_m, fit.margin_sigma_m,
                                       final=False) is Verdict.GOAL:
            return self._emit_goal(track, state, fit, frame)
        return []

    def _another_object(self, track: Track, state: _TrackState) -> bool:
        # Something never seen outside the goal box, seen while the play's ball was too (a
        # ball that came in from the field, followed at the same time): a second ball in the
        # net, a head or a hand behind the line. Two objects at once: the play is the other
        # track's to decide and this one decides nothing. (A track that only starts inside
        # the goal after the ball's was lost may be that ball: it stays uncertain.)
        if state.seen_outside or not track.observations:
            return False
        t0, t1 = track.observations[0].t_s, track.last.t_s
        tracks = list(self.tracker.history) + ([self.tracker.ball] if self.tracker.ball
                                               is not None else [])
        for other in tracks:
            o_state = self.states.get(other.id)
            if (other.id == track.id or o_state is None or not o_state.seen_outside
                    or not o_state.relevant or not other.observations):
                continue
            if other.observations[0].t_s < t1 and other.last.t_s > t0:
                return True
        return False

    def _joins_next(self, track: Track, index: int) -> bool:
        if index + 1 >= len(track.segments):
            return True
        return segments_join([o.point for o in track.segment_points(index)[-8:]],
                             [o.point for o in track.segment_points(index + 1)[:8]],
                             self.goal.ball_radius_m)

    def _pin_ends(self, track: Track, state: _TrackState) -> None:
        # At the play's end the segment after each contact is known too: it pins where the
        # segment before ended (the ball at the contact, often its deepest point: a keeper's
        # save, a clearance). Each fitted segment with a fitted successor is refitted with
        # both ends pinned, and kept where that fit holds.
        for k in sorted(state.fits):
            after = state.fits.get(k + 1)
            if after is None or k + 1 >= len(track.segments) or not self._joins_next(track, k):
                continue
            obs = track.segment_points(k)
            if len(obs) < 3:
                continue
            v_prev = kinematic_fit([o.point for o in obs[-8:]], self.goal.ball_radius_m,
                                   t_ref=obs[-1].t_s).velocity_mps
            end = contact_knot_back(after, obs[-1].t_s, v_prev)
            if end is None:
                continue
            self._refit_if_it_holds(track, state, k, closed=True, end_knot=end,
                                    end_by_pairs=not after.lone)
            # (The successor's own fit is not redone: its start was pinned when it was fitted.)

    def _refit_nearest(self, track: Track, state: _TrackState) -> None:
        # A segment's fit is of its latest window. Where the segment came nearest the goal
        # box more than half a window before its end, and that window does not hold it (a
        # lob over the bar followed far behind the goal by a camera behind the net), or the
        # fit holds nothing (a contact in its last frames, too few to split off: a wide
        # shot's bounce far behind the goal), the window about that point is fitted again.
        # It is kept where that fit holds and, against a fit that held, comes nearer the
        # goal: the margin is how near the whole path came.
        half = 0.5 * self.fitter.window_s
        for k in sorted(state.fits):
            if k >= len(track.segments):
                continue
            old = state.fits[k]
            obs = track.segment_points(k)
            if len(obs) < 6:
                continue
            depth = self.goal.box_depth_m(np.array([o.point.position_m for o in obs]))
            t_near = obs[int(np.argmax(depth))].t_s
            if obs[-1].t_s - t_near <= half:
                continue
            held = math.isfinite(old.margin_sigma_m)
            if held and old.observed_s[0] <= t_near + 1e-9:
                continue
            self._refit_if_it_holds(track, state, k, closed=False, until_s=t_near + half)
            if held and state.fits[k].margin_m < old.margin_m:
                state.fits[k] = old

    def _deepest_at_contacts(self, track: Track, state: _TrackState) -> None:
        # A segment ended by a contact is cut where the images stop following it, often a
        # frame or two before the contact (a leg or hands over the ball): its margin is taken
        # where its fitted path meets the motion after it, if deeper (see vision._contact).
        # Only a fit of the segment's end by two cameras or more (a lone camera's path is
        # scaled along its rays; the points after are triangulated), and only the points of
        # the same ball after it that two cameras or more placed.
        for k in sorted(state.fits):
            fit = state.fits[k]
            if (k + 1 >= len(track.segments) or fit.lone or fit.at_rest
                    or not self._joins_next(track, k)):
                continue
            obs = track.segment_points(k)
            if not obs or abs(obs[-1].t_s - fit.observed_s[1]) > 1e-9:
                continue  # (a fit of a window before the segment's end)
            after = [o.point for o in track.observations[track.segments[k + 1].first:]
                     if len(o.blobs) >= 2]
            state.fits[k] = deepest_at_contact(fit, after, self.goal)

    def _refit_if_it_holds(self, track: Track, state: _TrackState, k: int, **kwargs) -> None:
        # Segment k fitted again (``kwargs``: :meth:`_fit`'s); its earlier fit is kept where
        # the new one holds nothing.
        old = state.fits[k]
        fit = self._fit(track, k, **kwargs)
        if fit is None or not math.isfinite(fit.margin_sigma_m):
            state.fits[k] = old

    def _decides(self, track: Track, fit: SegmentFit) -> bool:
        # A segment that cannot be the ball of the segment after it, seen by fewer cameras
        # than that one: another object (a head, a hand, a second ball) that the track
        # followed before it found the ball; its fit decides nothing about the play. Nor
        # does a segment that began behind the line and moves through the air without
        # falling (an object carried there, taken for the ball when it was lost).
        k = fit.segment
        if started_inside(fit) and self._carried(track, k):
            return False
        if k + 1 >= len(track.segments) or self._joins_next(track, k):
            return True
        cams = {c for o in track.segment_points(k) for c in o.blobs}
        cams_next = {c for o in track.segment_points(k + 1) for c in o.blobs}
        return len(cams) >= len(cams_next)

    def _carried(self, track: Track, index: int) -> bool:
        """Whether a segment's points placed by two cameras or more are an object carried
        through the air, not a ball's flight: moving (at 1 m/s or more, over 0.15 m or more),
        above the ground, over a tenth of a second or more, and not falling: its vertical
        acceleration above gravity's by more than the most lift and drag give a ball at its
        speed (``MAX_LIFT_COEFFICIENT``, ``MAX_DRAG_COEFFICIENT``: a ball carried at 3 m/s
        falls at 9.6 m/s^2 or more, one at 20 m/s may not fall at all), by FALL_SIGMAS of
        its error (:func:`~vision._track.kinematic_fit_free`, as :meth:`Tracker._is_ball`
        tells a candidate)."""
        r = self.goal.ball_radius_m
        pts = [o.point for o in track.segment_points(index)
               if len(o.blobs) >= 2 and o.point.position_m[2] > r + 0.05][-40:]
        if len(pts) < 5 or pts[-1].t_s - pts[0].t_s < 0.1:
            return False
        moved = float(np.linalg.norm(pts[-1].position_m - pts[0].position_m))
        if moved < 0.15 or moved / (pts[-1].t_s - pts[0].t_s) < 1.0:
            return False
        az, sigma_az = kinematic_fit_free(pts)
        kin = kinematic_fit(pts, r)
        v = kin.velocity_mps
        sigma_v = math.sqrt(max(float(np.trace(kin.covariance[3:6, 3:6])), 0.0))
        speed = float(np.linalg.norm(v)) + FALL_SIGMAS * sigma_v
        ball = get_preset(self.goal.preset).ball
        k = AIR_DENSITY_KGPM3 * ball.area_m2 / (2.0 * ball.mass_kg)
        # Lift, whichever way the spin turns it, and drag's upward part on a falling ball.
        up = k * speed * (MAX_LIFT_COEFFICIENT * speed
                          + MAX_DRAG_COEFFICIENT * max(-float(v[2]), 0.0))
        # (Not falling: certainly above gravity's by more than that. A path that drops
        # faster than gravity is a ball's with a bounce in it, crf34 bar-501.)
        return (sigma_az < 3.0 and az - FALL_SIGMAS * sigma_az
                > -GRAVITY_MPS2 + up + CARRIED_SLACK_MPS2)

    def _heading_in(self, track: Track) -> bool:
        # Still flying or rolling towards the goal, within reach of it.
        kin = track.kinematics(self.goal.ball_radius_m)
        p, v = kin.position_m, kin.velocity_mps
        return bool(v[1] > 0.5 and p[1] < self.goal.ball_radius_m and p[1] > -15.0
                    and abs(p[0]) < self.goal.outer_half_width_m + 3.0)

    def _finalise(self, track: Track, state: _TrackState, frame: Frame | None,
                  open_play: bool = False) -> list[Decision]:
        if not state.relevant or self._another_object(track, state):
            state.final = Decision(Verdict.NO_GOAL, math.nan, -1, math.nan, math.nan,
                                   math.nan, math.nan, math.nan, track.id)
            return []
        # Every near-goal segment not yet fitted gets its fit (cut at any hidden contact).
        done: set[int] = set()
        for _ in range(4 * len(track.segments) + 4):
            todo = [seg for seg in track.segments
                    if seg.first not in done and seg.index not in state.fits]
            if not todo:
                break
            seg = todo[0]
            done.add(seg.first)
            obs = track.segment_points(seg.index)
            if len(obs) < 3 or self._nearest_m(obs) < -NEAR_BOX_M:
                continue
            for part in self._refine(track, seg.index):
                if len(track.segments[part]) >= 3:
                    self._fit(track, part, closed=True)
                done.add(track.segments[part].first)
        self._pin_ends(track, state)
        self._refit_nearest(track, state)
        self._deepest_at_contacts(track, state)
        frame_no = self.last_frame if frame is None else frame.index
        t_now = self.last_t_s if frame is None else frame.t_s
        fit = best_fit([f for f in state.fits.values() if self._decides(track, f)])
        if fit is None:
            depth, sigma, t_deep, _ = state.deepest_raw
            p = state.deepest_point
            v = verdict(depth, max(sigma, 0.002), final=True)
            if v is Verdict.GOAL:
                v = Verdict.UNCERTAIN  # never a goal without a fitted path
            reason = ("the ball never came near the goal box" if v is Verdict.NO_GOAL else
                      "too few observations of the ball near the line to fit its path")
            if v is Verdict.NO_GOAL and open_play:
                v = Verdict.UNCERTAIN
                reason = "the stream ended with the ball still on its way to the goal"
            elif (v is Verdict.NO_GOAL and len(self.cameras) == 1
                  and state.deepest_ray_m > -0.15):
                v = Verdict.UNCERTAIN
                reason = "one camera's rays to the ball pass through the goal: its depth is unknown"
            if v is Verdict.NO_GOAL and self._cameras_disagree:
                v, reason = Verdict.UNCERTAIN, DISAGREE
            decision = Decision(v, t_deep, frame_no, t_now, p[0], p[2], depth, sigma,
                                track.id, reason, {"model": "raw"})
        else:
            v = verdict(fit.margin_m, fit.margin_sigma_m, final=True)
            reason = ""
            depth, sigma, _, _ = state.deepest_raw
            # (A lone camera's points, anywhere along their rays.)
            depth = max(depth, state.deepest_ray_m)
            if v is Verdict.UNCERTAIN and depth + 4.0 * sigma < -0.15:
                # No fit holds up, but the ball was never seen near the goal box.
                v, reason = Verdict.NO_GOAL, "no fit of its path near the line holds; it was "\
                    f"never seen within {-(depth + 4 * sigma) * 1000:.0f} mm of the goal"
            if self._cameras_disagree:
                # Not a goal, nor a no-goal: where the cameras see the ball is not where the
                # calibration says.
                v, reason = Verdict.UNCERTAIN, DISAGREE
            elif v is Verdict.GOAL and not state.seen_outside:
                v = Verdict.UNCERTAIN
                reason = ("the ball was first seen inside the goal: how it got there (over the "
                          "line, or round the frame) was not seen")
            elif v is Verdict.UNCERTAIN and not math.isfinite(fit.margin_sigma_m):
                reason = (f"no fit of its path near the line holds (margin "
                          f"{fit.margin_m * 1000:+.0f} mm, its error unbounded)")
            elif v is Verdict.UNCERTAIN:
                reason = (f"margin {fit.margin_m * 1000:+.0f} mm within "
                          f"{3 * fit.margin_sigma_m * 1000:.0f} mm (3 sigma) of the line")
            elif v is Verdict.NO_GOAL and open_play:
                v = Verdict.UNCERTAIN
                reason = "the stream ended with the ball still on its way to the goal"
            elif v is Verdict.NO_GOAL and self._through_empty(track, fit):
                # (As for a goal: the path is not the ball's, and where the ball went is not
                # known.)
                v, reason = Verdict.UNCERTAIN, EMPTY_PATH
            elif v is Verdict.NO_GOAL:
                # No goal needs every segment certainly short, not only the deepest: a
                # segment whose margin is less certain may have been over (a ball at rest
                # seen by one camera after a closer look at its approach).
                f = no_goal_doubt([f for f in state.fits.values()
                                   if self._decides(track, f)], fit)
                if f is not None:
                    v, fit = Verdict.UNCERTAIN, f
                    reason = (f"segment {f.segment}'s margin {f.margin_m * 1000:+.0f} mm is "
                              f"within {K_SIGMA * f.margin_sigma_m * 1000:.0f} mm (3 sigma) "
                              "of the line")
            decision = decision_from_fit(fit, v, frame_no, t_now, reason,
                                         earlier=list(state.fits.values()))
            doubt = None if v is not Verdict.GOAL else self._goal_doubt(track, fit, decision)
            if doubt is not None:
                v = Verdict.UNCERTAIN
                decision = decision_from_fit(fit, v, frame_no, t_now, doubt,
                                             earlier=list(state.fits.values()))
            if v is Verdict.GOAL:
                state.goal = decision
        state.final = decision
        return [decision]

    # ------------------------------------------------------------------------ background

    def _update_backgrounds(self, frames: list[Frame | None], alphas: list[float | None],
                            bands: int = 4) -> None:
        # ``alphas``: each camera's blend weight (None: its background is not updated now).
        ball = self.tracker.ball
        for k, frame in enumerate(frames):
            if frame is None or alphas[k] is None:
                continue
            freeze = []
            tracks = ([ball] if ball is not None else []) + self.tracker.tentative
            for track in tracks:
                for obs in track.observations[-3:]:
                    blob = obs.blobs.get(k)
                    if blob is not None:
                        freeze.append((blob.u, blob.v, 1.5 * blob.radius_px + blob.length_px))
            self.detectors[k].update_background(frame, freeze, alphas[k], bands)

    # --------------------------------------------------------------------------- output

    def consistency(self) -> str | None:
        """A one-line complaint when the cameras disagree about where the ball is (streams out
        of sync, or a wrong calibration), else None.

        Triangulated points of the ball's tracks should have rays that meet within the
        detector's errors; a median miss far beyond them over many instants means the
        cameras do not see the same instant or are not where the calibration puts them.
        """
        if self._frames_misplaced:
            return ("no camera sees the goal frame where the calibration puts it: the videos "
                    "are not in the calibration's camera order, or the calibration is not this "
                    "rig's")
        rejects = self.tracker.ray_rejects
        if self._cameras_disagree:
            # (Misses that persist are also what blobs that are not the ball give, in a video
            # too poor to tell them apart.)
            return (f"the cameras disagree about the ball's position: at {rejects} of "
                    f"{self.instants} instants every camera saw a ball whose rays miss the "
                    f"others' ({self.tracker.disagree_misses} or more of {RAY_WINDOW} running): "
                    f"the streams are out of sync (check t0 and fps), a camera's calibration is "
                    f"wrong, or a video is too poor to tell the ball from other "
                    f"things (heavy compression, low light)")
        gaps, expected = [], []
        for track in self.tracker.history:
            for o in track.observations:
                if len(o.blobs) >= 2 and o.point.ray_sigma_m > 0:
                    gaps.append(o.point.ray_gap_m)
                    expected.append(o.point.ray_sigma_m)
        if len(gaps) < 10:
            return None
        gap = float(np.median(gaps))
        # The rays should miss by about their lateral errors; a median five times that (and
        # more than 3 cm) is not noise.
        allowed = max(0.03, 5.0 * float(np.median(expected)))
        if gap <= allowed:
            return None
        return (f"the cameras disagree about the ball's position: their rays miss each other by "
                f"{gap * 100:.1f} cm (median of {len(gaps)} instants; expected below "
                f"{allowed * 100:.1f} cm): the streams are out of sync (check t0 and fps) or a "
                f"camera's calibration is wrong")

    def track_rows(self) -> list[tuple]:
        """The reconstructed 3D track of every confirmed ball: ``(t, x, y, z, track,
        segment, uncertainty_m, cameras)`` per observation."""
        rows = []
        # Segment ids are numbered through all tracks (one free flight each, as `kickopt fit`
        # reads them).
        offset = 0
        for track in self.tracker.history:
            for o in track.observations:
                p = o.point.position_m
                rows.append((o.t_s, p[0], p[1], p[2], track.id, offset + o.segment,
                             o.point.sigma_m, len(o.blobs)))
            offset += len(track.segments)
        return rows
