"""Where and when the ball crossed, from a segment's physics fit, with its uncertainty.

A fitted segment (:mod:`vision._fit`) is a continuous path between the observations: the
whole-ball crossing (the centre entering the goal box of :class:`~vision._goal.GoalFrame`
through the goal mouth; an entry through another face is no crossing of the line, see
:attr:`SegmentFit.through_mouth`) is located on it between frames, and the segment's margin
is the deepest the centre got into that box. Their uncertainties come from the fit's
covariance through the path's sensitivities (forward-mode derivatives carried through the
integrator), with the crossing time's own sensitivity (``dt* = -dy / v_y``) included, plus a
floor for what the fit cannot see: the calibration's systematic error, and for the crossing
each camera's centre bias (:attr:`~vision._fit.FitResult.bias_covariance`), both moved with
the crossing time (:func:`crossing_along`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kickopt._models import Aero
from kickopt._presets import GRAVITY_MPS2, get_preset

from ._calibration import Camera
from ._camera import pinhole_radius_px, pixel_rays
from ._fit import (
    APPARENT_HEIGHT_PRIOR_RADII,
    HELD_HEIGHT_M,
    NO_SPEED_PRIOR_MPS,
    SPIN_PRIOR_RADPS,
    CameraStack,
    FitResult,
    TrackFitter,
    centre_bias_px,
    fit_segment,
    initial_theta,
    pad_observations,
)
from ._goal import GoalFrame
from ._linalg import solve
from ._motion import REST_SPEED_MPS
from ._reconstruct import Point3, point_from_size
from ._track import (
    MAX_SPEED_MPS,
    MAX_SPIN_RADPS,
    Track,
    at_rest,
    ends_at_rest,
    kinematic_fit,
    kinematic_fit_free,
    ray_only,
)

# What the fit's covariance does not contain: calibration and detector biases, m.
SYSTEMATIC_SIGMA_M = 0.002
# How far a fitted path may dip below the ground plane of the ball's centre and still be the
# ball's, m (deeper, it decides nothing).
GROUND_DIP_M = 0.03
# Unmodelled acceleration when the path is followed beyond its observations, m/s^2.
MODEL_ACCEL_SIGMA_MPS2 = 3.0
# One camera's depth-scale error (1 sigma): the measured/true radius of the followed ball
# spreads by about +-15 % about its median on rendered clips (benchmarks/README.md, the
# detector lines); its bias (the median: 0.9 at 240 fps, 0.75 at 60 fps) gravity's curvature
# takes out in the air.
LONE_SCALE_SIGMA = 0.15
# Where along its ray a lone camera's point may be, relative to where its size puts it (the
# measured/true radius runs 0.57-0.99, 10th to 90th percentile: benchmarks/README.md).
LONE_DEPTH_SCALES = (0.6, 0.75, 0.9, 1.1, 1.3, 1.6)
# A fit within this RMS image residual explains the images (good fits of rendered clips
# leave 0.4-1.2 px: benchmarks/README.md), px.
LONE_GROUND_RMS_PX = 1.5
# How much worse (chi-square) a lone camera's flight must explain a segment's images than its
# roll does for the ball to be on the ground without doubt: 3 standard deviations of one
# degree of freedom.
LONE_FLIGHT_CHI2_EXCESS = 9.0
# The share of a window's observations seen by two or more cameras for a roll's apparent
# height to be solved for: all but a frame or two in ten.
TOGETHER_SHARE = 0.9
# At a contact with the ground, a post or the bar the ball gains no energy: the most its
# speed can grow by is its spin's energy (spinning at most MAX_SPIN_RADPS), all of it turned
# into speed (a hollow sphere's, I = 2/3 m r^2).
# How many standard errors of a fit's speed at a contact it may exceed that bound by.
SPEED_LIMIT_SIGMAS = 3.0
# How far (in standard errors of its position) a fitted path must run into a post or the bar
# for the ball to have hit it (:func:`woodwork_hit`): three, as the other tests of a fit.
WOODWORK_SIGMAS = 3.0
# How many standard errors of a lone camera's depth scale a decision allows for (the
# decisions' K_SIGMA, vision._decision): see SegmentFit.scaled_depth_m.
SCALE_SIGMAS = 3.0


@dataclass
class SegmentFit:
    """One fitted segment and what Law 10 reads from it.

    Attributes:
        track: the track's id.
        segment: the segment's index.
        rolling: fitted on the ground (else in the air).
        observed_s: ``(first, last)`` observation times, s.
        margin_m: the deepest the centre got into the goal box (negative: how far it stayed
            out), m.
        margin_sigma_m: its standard error, m.
        margin_t_s: when, s.
        margin_point_m: the centre then, m.
        crossing_t_s: when the centre entered the goal box (None if it did not), s.
        crossing_m: the centre then, m.
        crossing_sigma_m: standard errors of its (x, z), m.
        rms_px: RMS image residual, px.
        chi2_dof: reduced chi-square of the fit.
        iterations: optimiser iterations.
    """

    track: int
    segment: int
    rolling: bool
    observed_s: tuple[float, float]
    margin_m: float
    margin_sigma_m: float
    margin_t_s: float
    margin_point_m: np.ndarray
    crossing_t_s: float | None
    crossing_m: np.ndarray | None
    crossing_sigma_m: tuple[float, float] | None
    rms_px: float
    chi2_dof: float
    iterations: int
    path_t_s: np.ndarray | None = None
    path_m: np.ndarray | None = None
    path_sigma_m: np.ndarray | None = None
    # The fitted path followed a little past the last observation (to the next contact):
    # times (s), positions (m), velocities (m/s) and position covariances (m^2).
    reach_t_s: np.ndarray | None = None
    reach_m: np.ndarray | None = None
    reach_v_mps: np.ndarray | None = None
    reach_cov_m2: np.ndarray | None = None
    # The fitted state at the first observation: velocity (m/s) and position covariance (m^2).
    start_v_mps: np.ndarray | None = None
    start_cov_m2: np.ndarray | None = None
    # The path entered the goal box through the goal mouth (over the line, between the posts
    # and under the bar). Entering it through its top, sides or back is no crossing of the
    # line: the net is there, so the segment began behind the line (after a contact in the
    # goal: the net, the ground, the bar) and the part of the path before its entry is the
    # fit's extrapolation, not the ball's way in.
    through_mouth: bool = True
    # Every camera saw the ball still throughout the fitted window (a ball at rest).
    at_rest: bool = False
    # Every camera saw the ball still at the window's end (it came to rest there, however it
    # moved before: a ball that a keeper's hands or a wall stop).
    ends_at_rest: bool = False
    # One camera alone saw the fitted window (its depth along the rays is that camera's
    # scale: the ball's size, gravity, and any contact pinned from other cameras).
    lone: bool = False
    # A lone camera's fit: the deepest its path gets into the goal box at any depth scale
    # within SCALE_SIGMAS of the scale's error, the fit's own error added the same way, m (the
    # margin's error is the spread at one error either way, as if the depth were linear in
    # the scale; far from the goal it is not). None for a fit of two cameras or more.
    scaled_depth_m: float | None = None


def model_sigma_px(dt_s: float, px_per_m: float) -> float:
    """How far, in an image, the fitted path at one instant may lie from the ball's for what
    the flight model leaves out, as seen from an observation ``dt_s`` away, px.

    The aero model's unmodelled acceleration (:data:`MODEL_ACCEL_SIGMA_MPS2`: the drag's and
    the lift's coefficients, the spin's decay) bends the ball's path from the model's by
    ``a dt^2 / 2`` over a time ``dt``: an observation that far from the instant of interest
    places the path there no better than that, whatever its own error. (The same error the
    crossing's stated error holds for a path followed past its last observation.)

    Arguments:
        dt_s: the time between the observation and the instant, s.
        px_per_m: the image scale at the observation (focal length over depth), px/m.
    """
    return 0.5 * MODEL_ACCEL_SIGMA_MPS2 * dt_s * dt_s * px_per_m


def came_to_rest(rolling: bool, reach_v_mps: np.ndarray | None, window: list) -> bool:
    """Whether a segment's ball ends at rest: a roll seen still at its end in every camera
    (:func:`~vision._track.ends_at_rest`), or whose fit has come to rest there (slower than
    the rolling model's own rest speed, under which its resistance fades out: under 1.3 mm
    from where it halts). A keeper's hands on a ball at rest change its blob from frame to
    frame, so the images alone do not always show that rest.

    Arguments:
        rolling: the segment was fitted as a roll.
        reach_v_mps: the fitted velocities from the last observation on, m/s (or None).
        window: the fitted observations, in time order.
    """
    if not rolling:
        return False
    stopped = (reach_v_mps is not None and len(reach_v_mps) > 0
               and float(np.linalg.norm(reach_v_mps[0])) < REST_SPEED_MPS)
    return stopped or ends_at_rest(window)


class SegmentFitter:
    """Fits track segments with the physics (compiled once per camera set and rate).

    Arguments:
        cameras: the calibrated cameras.
        goal: the goal frame.
        preset: the sport (the ball's mass for the model).
    """

    def __init__(self, cameras: tuple[Camera, ...], goal: GoalFrame, preset: str):
        self.cameras = cameras
        self.goal = goal
        # Cameras may run at different rates: the fastest sets the integration step and the
        # instants (`synchronised`), the slowest how long a window holds enough of its frames.
        fps = max(c.fps for c in cameras)
        slowest = min(c.fps for c in cameras)
        self.fps = fps
        self.slowest_fps = slowest
        # The window of observations fitted: 0.3 s at high rates, at least 12 frames.
        self.window_s = max(0.3, 12.0 / slowest)
        self.step_s = min(1.0 / fps, 1.0 / 120.0)
        self.extra_s = max(0.1, 2.0 / slowest)
        num_steps = int(math.ceil((self.window_s + self.extra_s) / self.step_s))
        self.air = TrackFitter(rolling=False, step_s=self.step_s, num_steps=num_steps)
        self.ground = TrackFitter(rolling=True, step_s=self.step_s, num_steps=num_steps)
        # (A bound for every camera at the fastest rate: a rig of mixed rates pads to the
        # shapes of the same rig at one rate, so one compile of the fits serves both.)
        self.max_obs = len(cameras) * int(math.ceil(self.window_s * fps + 2))
        self.aero = Aero(radius_m=goal.ball_radius_m, mass_kg=get_preset(preset).ball.mass_kg)
        self.stack = CameraStack.from_cameras(cameras)
        # Set by a caller that compiles the fits in a background thread: the first fit waits
        # for that compile instead of starting a second one.
        self.wait_ready = None

    def warm_up(self) -> None:
        """Compile both fits (a dummy segment), so the first real one is not delayed."""
        import jax

        for fitter in (self.air, self.ground):
            obs = pad_observations(np.zeros(1, int), np.zeros(1), np.zeros((1, 2)), np.ones(1),
                                   np.ones(1), np.full(1, np.inf), self.max_obs)
            theta = initial_theta(fitter.rolling, (0.0, -1.0, 0.5), (0.0, 1.0, 0.0))
            jax.block_until_ready(fit_segment(fitter, theta, self.aero, self.stack, obs).theta)

    def fit(self, track: Track, segment: int, *, closed: bool,
            after_flight: bool = False, knot=None, end_knot=None,
            until_s: float | None = None, pins: tuple[bool, bool] = (False, False),
            speed_limit_mps: float | None = None,
            near_s: float | None = None) -> SegmentFit | None:
        """Fit the latest window of a segment and read its margin and crossing.

        Arguments:
            track: the track.
            segment: the segment's index.
            closed: the segment ended at a contact (its path may be followed half a frame
                past its last observation, to the contact).
            after_flight: the ball may have been in the air just before the segment.
            knot: ``(t_s, position_m, covariance_m2)``: where the contact that began the
                segment happened (see :func:`contact_knot`), or None.
            end_knot: the same for the contact that ended it, by the next segment's fit
                (see :func:`contact_knot_back`), or None.
            until_s: fit the window that ends at the last observation at or before this time,
                s (the segment's part nearest the goal; its path then ends there), or None
                for the latest.
            pins: whether ``knot`` and ``end_knot`` come from fits of two cameras or more:
                such a knot pins a lone camera's path along its rays (see
                :meth:`_depth_scale_doubt`).
            speed_limit_mps: the fastest the ball can leave the contact that began the
                segment (a passive one: see :func:`passive_speed_limit`), or None. A model
                whose speed at ``knot`` exceeds it by more than SPEED_LIMIT_SIGMAS standard
                errors is not the ball's (unless no model keeps to it).
            near_s: fit the path near this time, s (see :func:`model_sigma_px`): each
                centre's error has the model's own error there added, the unmodelled
                acceleration carried over the time between them. None: the model is held
                exact over the window.

        Returns:
            The :class:`SegmentFit`, or None when the segment has too few observations.
        """
        if self.wait_ready is not None:
            self.wait_ready()
            self.wait_ready = None
        obs = track.segment_points(segment)
        if until_s is not None:
            obs = [o for o in obs if o.t_s <= until_s + 1e-9]
            closed, end_knot = False, None
            if not obs:
                return None
        t_last = obs[-1].t_s
        window = [o for o in obs if o.t_s >= t_last - self.window_s]
        if len(window) < 3:
            return None
        heights = np.array([o.point.position_m[2] for o in window])
        # A ball clearly in the air is fitted in the air; one near the ground both ways, and
        # the model that explains it better (chi-square plus twice its unknowns) is kept.
        low = float(np.median(heights)) < self.goal.ball_radius_m + 0.3
        cams_seen = {k for o in window for k in o.blobs}
        use_size = len(cams_seen) == 1
        if use_size and not low:
            # One camera's heights are its blobs' sizes: a ball on the ground whose blob reads
            # large (merged with a hand or its shadow, blurred) sits nearer the camera, up its
            # ray. Where the rays meet the ground within the size's range, the roll is tried
            # too.
            low = self._ray_meets_ground(window, next(iter(cams_seen)))
        models = [True, False] if low else [False]
        t_ref = min(min(o.frame_times.values()) for o in window)
        if knot is not None and not (t_last - self.window_s <= knot[0] <= t_ref):
            knot = None  # the contact is older than the window (or not before it)
        if knot is not None:
            t_ref = knot[0]
        if end_knot is not None and not (t_last <= end_knot[0] <= t_ref + self.window_s
                                         + 0.5 * self.extra_s):
            end_knot = None
        cams, ts, uv, sig, rad, sig_rad, whole = [], [], [], [], [], [], []
        for o in window:
            for k, b in o.blobs.items():
                cams.append(k)
                ts.append(o.frame_times[k] - t_ref)
                uv.append((b.u, b.v))
                sig.append(max(b.sigma_px, 0.25))
                rad.append(b.radius_px)
                # The ball's radius at the point the tracker placed it (a blob smaller than
                # that is a part of it: its centre's bias, see centre_bias_px).
                whole.append(pinhole_radius_px(self.cameras[k], o.point.position_m,
                                               self.goal.ball_radius_m))
                if near_s is not None:
                    sig[-1] = math.hypot(sig[-1], model_sigma_px(
                        o.frame_times[k] - near_s, whole[-1] / self.goal.ball_radius_m))
                # The blob radius gives the depth, loosely: shading, blur and compression
                # bias it by 10-25 % and scatter it by 15 % (benchmarks/README.md); gravity (in
                # the air) and the ground (rolling) add to it.
                sig_rad.append(0.15 * b.radius_px + 0.5 if use_size else math.inf)
        # The centres' apparent height (a roll's) is told from depth where the cameras see the
        # ball together: where one camera alone sees a part of the window, that camera's own
        # bias passes for it (see _fit.APPARENT_HEIGHT_PRIOR_RADII).
        together = sum(len(o.blobs) >= 2 for o in window) >= TOGETHER_SHARE * len(window)
        # One camera: the depth comes from the ball's size and from gravity's curvature, which
        # a vertical Magnus force can mimic: the spin is held closer to zero than with two.
        data = pad_observations(np.array(cams), np.array(ts), np.array(uv), np.array(sig),
                                np.array(rad), np.array(sig_rad), self.max_obs,
                                spin_prior_radps=15.0 if use_size else SPIN_PRIOR_RADPS,
                                knot=None if knot is None else
                                (knot[0] - t_ref, knot[1], knot[2]),
                                end_knot=None if end_knot is None else
                                (end_knot[0] - t_ref, end_knot[1], end_knot[2]),
                                bias_px=centre_bias_px(rad, whole),
                                height_prior_m=(APPARENT_HEIGHT_PRIOR_RADII
                                                * self.goal.ball_radius_m if together
                                                else HELD_HEIGHT_M),
                                # A lone camera's path from a contact that other cameras
                                # placed: along its rays the images leave the velocity free
                                # for a few frames; the ball left the contact no faster than
                                # it can.
                                speed_prior_mps=(speed_limit_mps or MAX_SPEED_MPS)
                                if use_size and knot is not None and pins[0]
                                else NO_SPEED_PRIOR_MPS)
        starts = {}
        for rolling in models:
            points = [o.point for o in window]
            if use_size and knot is not None and pins[0]:
                # A contact placed by other cameras begins the window: the path leaves it along
                # this camera's rays (their depths the tracker's, which may have drifted).
                k_start = kinematic_fit(
                    [Point3(knot[0], np.asarray(knot[1], float), np.asarray(knot[2], float)
                            + SYSTEMATIC_SIGMA_M**2 * np.eye(3), ())]
                    + [ray_only(self.cameras[k], o) for o in window for k in o.blobs],
                    self.goal.ball_radius_m, t_ref=t_ref, on_ground=rolling,
                    # (Along the rays the images give a few frames' velocity no bound: the
                    # fastest the ball can leave the contact gives one.)
                    speed_sigma_mps=speed_limit_mps or MAX_SPEED_MPS)
                starts[rolling] = (k_start.position_m, k_start.velocity_mps)
                continue
            if use_size:
                k_cam = next(iter(cams_seen))
                if not rolling:
                    # In the air, start from the depths the ball's size gives (the tracker may
                    # have put a small blob on the ground), then let gravity scale them.
                    points = [point_from_size(self.cameras[k_cam], k_cam, o.blobs[k_cam],
                                              self.goal.ball_radius_m, o.t_s) for o in window]
                points = self._lone_camera_depths(points, self.cameras[k_cam], rolling)
            k_start = kinematic_fit(points, self.goal.ball_radius_m, t_ref=window[0].t_s)
            # The kinematic fit's state is at the window's first instant, near t_ref.
            starts[rolling] = (k_start.predict(t_ref)[0],
                               k_start.velocity_mps + k_start.acceleration_mps2
                               * (t_ref - k_start.t_s))
        best = None
        flight_chi2 = None
        scored = []
        for rolling in models:
            fitter = self.ground if rolling else self.air
            p0, v0 = starts[rolling]
            theta0 = initial_theta(rolling, p0, v0)
            r = _to_numpy(fit_segment(fitter, theta0, self.aero, self.stack, data))
            lifted = rolling and together
            if lifted and _rms_px(r, sig) > LONE_GROUND_RMS_PX:
                # The centres' apparent height is solved for only where a common height
                # explains the images: one camera's centres off alone (a hand over its view of
                # the ball) are not the contact's shade, and a height fitted to them would move
                # the other camera's ball along its ray.
                lifted = False
                held = data._replace(height_prior_m=np.asarray(HELD_HEIGHT_M, float))
                r = _to_numpy(fit_segment(fitter, theta0, self.aero, self.stack, held))
            score = float(r.chi2) + 2.0 * ((6 if lifted else 5) if rolling else 9)
            if not rolling and len(models) > 1:
                # A flight through the ground is no ball's: the ground model is kept then.
                span = (r.grid_t_s >= 0.0) & (r.grid_t_s <= window[-1].t_s - t_ref)
                through_ground = (np.min(r.grid_state[span, 2])
                                  < self.goal.ball_radius_m - 0.03)
                if through_ground:
                    score = math.inf
                flight_chi2 = math.inf if through_ground else float(r.chi2)
            scored.append([score, rolling, r])
        if speed_limit_mps is not None and knot is not None:
            # (t_ref is the knot's time: the state there is the ball's as it left the contact.)
            faster = [too_fast(r, speed_limit_mps) for _, _, r in scored]
            if not all(faster):
                for entry, fast in zip(scored, faster, strict=True):
                    if fast:
                        entry[0] = math.inf
        for score, rolling, r in scored:
            if best is None or score < best[0]:
                best = (score, rolling, r)
        _, rolling, r = best
        t_first = min(o.t_s for o in window) - t_ref
        t_end = t_last - t_ref + (0.5 / self.fps if closed else 0.0)
        fit = assess(r, self.goal, track.id, segment, rolling, t_ref, t_first, t_end,
                     t_last - t_ref, np.array(sig), reach_s=min(3.0 / self.slowest_fps, 0.09))
        # A lone camera's rolling fit that explains the images to the detector's noise puts
        # a ball rolling from the first on the ground (one in the air on the same rays would
        # fall, not roll along a line). After a flight the ball may as well be in the net:
        # slow enough, anything fits a roll.
        # That needs the flight to be ruled out by the images, not by its extra unknowns:
        # over a short window gravity's drop is below a pixel, and a ball in the air up the
        # same rays explains them as well.
        on_ground = (rolling and fit.rms_px <= LONE_GROUND_RMS_PX and not after_flight
                     and (flight_chi2 is None
                          or flight_chi2 - float(r.chi2) >= LONE_FLIGHT_CHI2_EXCESS))
        if use_size and not on_ground:
            pinned = [k for k, by_pairs in zip((knot, end_knot), pins, strict=True)
                      if k is not None and by_pairs]
            fit = self._depth_scale_doubt(fit, self.cameras[next(iter(cams_seen))], rolling,
                                          pinned)
            flights = [(score, r_f) for score, rolling_f, r_f in scored
                       if not rolling_f and math.isfinite(score)]
            if pinned and rolling and flights:
                # Pinned, the roll's scale is known; not that it rolls: a flight from the same
                # contact along the same rays explains the images too (they cannot rule it
                # out: not on the ground without doubt), and its margin is as likely.
                alt = assess(flights[0][1], self.goal, track.id, segment, False, t_ref, t_first,
                             t_end, t_last - t_ref, np.array(sig),
                             reach_s=min(3.0 / self.slowest_fps, 0.09))
                fit.margin_sigma_m = max(fit.margin_sigma_m,
                                         math.hypot(alt.margin_sigma_m,
                                                    alt.margin_m - fit.margin_m))
        fit.lone = use_size
        fit.at_rest = rolling and at_rest(window)
        fit.ends_at_rest = came_to_rest(rolling, fit.reach_v_mps, window)
        if use_size and fit.at_rest:
            fit = self._lone_rest_doubt(fit, window, next(iter(cams_seen)))
        return fit

    def _lone_rest_doubt(self, fit: SegmentFit, window, k_cam: int) -> SegmentFit:
        """One camera's view of a ball at rest is one measurement, however many frames repeat
        it: its centre's error (the blob's ``sigma_px``) is the same in each, so the fit's
        covariance, which averages the frames as if independent, is too small by their
        count. The margin's error is then that of one ray's meeting with the ground (the
        plane of the ball's centre), from the blob's own error: at a shallow view a pixel is
        centimetres of depth (a ball at rest 3 mm over the line read 42 +- 3 mm short,
        benchmarks/README.md)."""
        camera = self.cameras[k_cam]
        blob = window[-1].blobs[k_cam]
        c = camera.centre_m
        r = self.goal.ball_radius_m
        uv = np.array([[blob.u, blob.v], [blob.u + 1.0, blob.v], [blob.u, blob.v + 1.0]])
        rays = pixel_rays(camera, uv)
        if np.any(rays[:, 2] >= -1e-6):
            fit.margin_sigma_m = math.inf  # a ray that never meets the ground
            return fit
        hits = c + ((r - c[2]) / rays[:, 2])[:, None] * rays
        depth = self.goal.box_depth_m(hits)
        per_px = np.hypot(depth[1] - depth[0], depth[2] - depth[0])
        fit.margin_sigma_m = math.hypot(fit.margin_sigma_m, float(per_px * blob.sigma_px))
        return fit

    def _depth_scale_doubt(self, fit: SegmentFit, camera: Camera, rolling: bool,
                           pinned=()) -> SegmentFit:
        """Add what one camera cannot see to a lone camera's margin: the scale of the path
        along its rays. The ball's size fixes it only to its spread (shading, blur and
        compression: benchmarks/README.md), and gravity's curvature only as well
        as a vertical Magnus force is known; a path scaled about the camera by that much
        projects to the same image points. The margin's spread over that scale range is
        added to its uncertainty (a ball it could put outside the posts is no certain goal,
        nor one it could put inside them a certain miss). On the ground the ray meets the
        ground's plane where the fit put it; but the size cannot tell that ball from one in
        the air nearer the camera on the same rays, so nearer scales count there.

        A contact pinned by other cameras (``pinned``: knots ``(t_s, position_m,
        covariance_m2)`` from fits of two cameras or more, in the fitted window) is a point
        of the path known without this camera's scale: a path scaled by ``s`` misses it by
        ``(s - 1)`` times its distance from the camera, so the scale is known to that
        knot's error along the ray over the distance too; the two are combined."""
        if fit.path_m is None or len(fit.path_m) == 0:
            return fit
        c = camera.centre_m
        info = 1.0 / LONE_SCALE_SIGMA**2
        for _, p_k, cov_k in pinned:
            u = np.asarray(p_k, float) - c
            cov = np.asarray(cov_k, float) + SYSTEMATIC_SIGMA_M**2 * np.eye(3)
            if np.all(np.isfinite(cov)):
                info += float(u @ solve(cov, u))
        sigma_scale = 1.0 / math.sqrt(info)
        spread = 0.0
        scales = ((1.0 - sigma_scale,) if rolling else
                  (1.0 - sigma_scale, 1.0 + sigma_scale))
        for scale in scales:
            scaled = c + scale * (fit.path_m - c)
            spread = max(spread, abs(float(np.max(self.goal.box_depth_m(scaled)))
                                     - fit.margin_m))
        wide = np.linspace(max(1.0 - SCALE_SIGMAS * sigma_scale, 0.05),
                           1.0 if rolling else 1.0 + SCALE_SIGMAS * sigma_scale, 13)
        fit.scaled_depth_m = SCALE_SIGMAS * fit.margin_sigma_m + max(
            float(np.max(self.goal.box_depth_m(c + s * (fit.path_m - c)))) for s in wide)
        fit.margin_sigma_m = math.sqrt(fit.margin_sigma_m**2 + spread**2)
        if fit.crossing_m is not None and fit.crossing_sigma_m is not None:
            d = (fit.crossing_m - c) * sigma_scale
            fit.crossing_sigma_m = (math.hypot(fit.crossing_sigma_m[0], d[0]),
                                    math.hypot(fit.crossing_sigma_m[1], d[2]))
        return fit


    def _ray_meets_ground(self, window, k_cam: int) -> bool:
        # The scale about the camera that takes the median point to the plane of a ball's
        # centre on the ground, within the range its size allows.
        c = self.cameras[k_cam].centre_m
        p = np.median(np.array([o.point.position_m for o in window]), axis=0)
        dz = float(p[2] - c[2])
        if dz > -1e-6:
            return False
        s = (self.goal.ball_radius_m - c[2]) / dz
        return LONE_DEPTH_SCALES[0] <= s <= LONE_DEPTH_SCALES[-1]

    def _lone_camera_depths(self, points, camera: Camera, rolling: bool):
        """Better depths for one camera's points than the ball's size gives (a blob's radius
        is biased by a few per cent, and depth with it): on the ground, where each ray meets
        the plane of the ball's centre; in the air, the scale about the camera at which the
        points fall with gravity's acceleration (positions, and so accelerations, scale with
        their distance from the camera along its rays)."""

        c = camera.centre_m
        r = self.goal.ball_radius_m
        out = []
        if rolling:
            for p in points:
                d = p.position_m - c
                if abs(d[2]) < 1e-6:
                    return points
                s = (r - c[2]) / d[2]
                if s <= 0:
                    return points
                out.append(Point3(p.t_s, c + s * d, p.covariance, p.cameras))
            return out
        free = [p for p in points if p.position_m[2] > r + 0.05]
        if len(free) < 5:
            return points
        rel = kinematic_fit_free(free)[0]
        if rel > -2.0:
            return points
        scale = float(np.clip(-GRAVITY_MPS2 / rel, 0.6, 1.6))
        return [Point3(p.t_s, c + scale * (p.position_m - c), p.covariance * scale**2,
                       p.cameras) for p in points]


def _to_numpy(result: FitResult) -> FitResult:
    return FitResult(*(np.asarray(v) for v in result))


def _interp(r: FitResult, t: np.ndarray):
    h = r.grid_t_s[1] - r.grid_t_s[0]
    n = len(r.grid_t_s) - 1
    k = np.clip(np.floor(t / h).astype(int), 0, n - 1)
    s = ((t - k * h) / h)[..., None]
    y0, y1 = r.grid_state[k], r.grid_state[k + 1]
    f0, f1 = r.grid_rate[k], r.grid_rate[k + 1]
    s2, s3 = s * s, s * s * s
    state = ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * f0
             + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * h * f1)
    jac = ((1 - s)[..., None] * r.grid_jacobian[k] + s[..., None] * r.grid_jacobian[k + 1])
    return state, jac


def _rms_px(r: FitResult, sigma_px: np.ndarray) -> float:
    # The RMS image residual of a fit's observations (their centres' errors ``sigma_px``), px.
    n_obs = len(sigma_px)
    return float(np.sqrt(np.mean((r.residuals[:n_obs, :2] * np.asarray(sigma_px)[:, None])
                                 ** 2))) if n_obs else 0.0


def assess(r: FitResult, goal: GoalFrame, track_id: int, segment: int, rolling: bool,
           t_ref: float, t_first: float, t_end: float, t_last_obs: float,
           sigma_px: np.ndarray, reach_s: float = 0.0) -> SegmentFit:
    """Read the margin and the crossing off a fitted segment (see the module docstring)."""
    cov = r.covariance
    if t_end > t_last_obs:
        # Followed past its last observation to the contact that ended it, the path stops
        # where it meets the ground, if it runs into it (a ball dropping at 15 m/s is 30 mm
        # lower half a frame at 240 frames/s on); a path that only grazes the ground plane
        # (a ball rolling or bouncing low, within the tolerance below) goes on to the end.
        t_past = np.linspace(t_last_obs, t_end, 17)
        z = _interp(r, t_past)[0][:, 2]
        if np.any(z < goal.ball_radius_m - GROUND_DIP_M) and z[0] >= goal.ball_radius_m:
            t_end = float(t_past[np.argmax(z < goal.ball_radius_m)])
    t_hit = woodwork_hit(r, goal, t_first, t_end, t_last_obs)
    if t_hit is not None and t_hit >= t_last_obs:
        # Followed on, the path runs into a post or the bar: it stops there (the ball hit it).
        t_end = t_hit
    span = max(t_end - t_first, 1e-6)
    n = max(int(span / (r.grid_t_s[1] - r.grid_t_s[0]) * 8), 16)
    t = np.linspace(t_first, t_end, n + 1)
    state, jac = _interp(r, t)
    pos = state[:, :3]
    depth = goal.box_depth_m(pos)
    k = int(np.argmax(depth))
    margin = float(depth[k])
    grad = _depth_gradient(goal, pos[k])
    g = grad @ jac[k][:3]
    # (Each camera's centre bias is the same in every frame: the fit does not average it
    # out, and it moves the margin as it moves the crossing.)
    var = float(g @ (cov + r.bias_covariance) @ g)
    beyond = max(t[k] - t_last_obs, 0.0)
    model = 0.5 * MODEL_ACCEL_SIGMA_MPS2 * beyond**2
    margin_sigma = math.sqrt(max(var, 0.0) + SYSTEMATIC_SIGMA_M**2 + model**2)
    # A fitted path through the ground is no ball's, and one that misses the images by far
    # more than their errors is no model of them: such a fit decides nothing.
    dip = goal.ball_radius_m - float(np.min(pos[:, 2]))
    rms_all = _rms_px(r, sigma_px)
    if dip > GROUND_DIP_M or (float(r.chi2 / r.dof) > 9.0 and rms_all > 3.0) or rms_all > 6.0:
        margin_sigma = math.inf
    if t_hit is not None and t_hit < t_last_obs:
        # ... and one that the observations carry through a post or the bar is no ball's
        # either: the segment runs on past a contact with it (the ball deflected along the
        # rays of the cameras that still saw it), so its path beyond the woodwork, and the
        # crossing it may show there, is the model's, not the ball's.
        margin_sigma = math.inf
    crossing_t = crossing = crossing_sigma = None
    through_mouth = True
    inside = np.nonzero(depth >= 0.0)[0]
    if len(inside):
        j = int(inside[0])
        lo, hi = (t[j - 1], t[j]) if j > 0 else (t[0], t[0])
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if goal.box_depth_m(_interp(r, np.array([mid]))[0][0, :3]) >= 0.0:
                hi = mid
            else:
                lo = mid
        st, jc = _interp(r, np.array([hi]))
        st, jc = st[0], jc[0]
        crossing_t = hi + t_ref
        crossing = st[:3].copy()
        vel = st[3:6]
        grad_c = _depth_gradient(goal, crossing)
        along = crossing_along(vel, grad_c)
        # The crossing point moves with the path and with the crossing time it fixes: a
        # shift of the path by d moves it by (I - v g^T / g.v) d, which for a ball moving
        # nearly along the line (or falling while it creeps over it) is the shift across the
        # line times the ratio of the speeds. That holds for the fit's scatter, for each
        # camera's centre bias (the same in every frame, so not averaged out) and for what
        # the fit cannot see (calibration, the model past the last observation) alike.
        dcross = along @ jc[:3]
        extra = SYSTEMATIC_SIGMA_M**2 + (0.5 * MODEL_ACCEL_SIGMA_MPS2 *
                                         max(hi - t_last_obs, 0.0) ** 2) ** 2
        cc = dcross @ (cov + r.bias_covariance) @ dcross.T + extra * along @ along.T
        crossing_sigma = (math.sqrt(max(cc[0, 0], 0)), math.sqrt(max(cc[2, 2], 0)))
        through_mouth = entry_face(goal, _interp(r, np.array([lo]))[0][0, :3]) == (1, 0)
    rms = rms_all if len(sigma_px) else math.nan
    # The fitted path on the observed span (for the track output), with its uncertainty.
    t_out = np.arange(t_first, t_end + 1e-9, max(1.0 / 240.0, span / 200.0))
    st_out, jc_out = _interp(r, t_out)
    sig_out = np.sqrt(np.maximum(np.einsum("nij,jk,nik->n", jc_out[:, :3], cov,
                                           jc_out[:, :3]) / 3.0, 0.0) + SYSTEMATIC_SIGMA_M**2)
    # Past the last observation, to where the next contact may be.
    t_reach = np.linspace(t_last_obs, t_last_obs + reach_s, max(int(reach_s / 2.5e-4), 1) + 1)
    st_r, jc_r = _interp(r, t_reach)
    cov_r = np.einsum("nij,jk,nlk->nil", jc_r[:, :3], cov, jc_r[:, :3])
    cov_r = cov_r + (SYSTEMATIC_SIGMA_M**2 + (0.5 * MODEL_ACCEL_SIGMA_MPS2 * (t_reach
                     - t_last_obs) ** 2) ** 2)[:, None, None] * np.eye(3)
    if not math.isfinite(margin_sigma):
        cov_r = np.full_like(cov_r, np.inf)
    st_0, jc_0 = _interp(r, np.array([t_first]))
    cov_0 = jc_0[0, :3] @ cov @ jc_0[0, :3].T + SYSTEMATIC_SIGMA_M**2 * np.eye(3)
    if not math.isfinite(margin_sigma):
        cov_0 = np.full_like(cov_0, np.inf)
    return SegmentFit(
        track=track_id, segment=segment, rolling=rolling,
        observed_s=(t_first + t_ref, t_last_obs + t_ref), margin_m=margin,
        margin_sigma_m=margin_sigma, margin_t_s=float(t[k] + t_ref),
        margin_point_m=pos[k].copy(), crossing_t_s=crossing_t, crossing_m=crossing,
        crossing_sigma_m=crossing_sigma, rms_px=rms,
        chi2_dof=float(r.chi2 / r.dof), iterations=int(r.iterations),
        path_t_s=t_out + t_ref, path_m=st_out[:, :3], path_sigma_m=sig_out,
        reach_t_s=t_reach + t_ref, reach_m=st_r[:, :3], reach_v_mps=st_r[:, 3:6],
        reach_cov_m2=cov_r, start_v_mps=st_0[0, 3:6].copy(), start_cov_m2=cov_0,
        through_mouth=through_mouth)


def woodwork_hit(r: FitResult, goal: GoalFrame, t_first: float, t_end: float,
                 t_last_obs: float) -> float | None:
    """When a fitted path runs into a post or the bar, or None where it does not.

    The path runs into the woodwork where the ball's surface goes through a post's or the
    bar's by more than WOODWORK_SIGMAS standard errors of the path's position there (the fit's
    and the systematic error; past the last observation, the unmodelled acceleration's too):
    a ball that did that hit it, and its path from then on is not the model's. The time is
    where that run into it began (the surfaces first met).

    Arguments:
        r: the fit.
        goal: the goal frame.
        t_first, t_end: the span of the path, s (the fit's times).
        t_last_obs: the last observation, s.

    Returns:
        The time, s (the fit's), or None.
    """
    t = np.linspace(t_first, t_end, max(int((t_end - t_first) / 2.5e-4), 16) + 1)
    state, jac = _interp(r, t)
    clear = goal.post_bar_distance_m(state[:, :3]) - goal.ball_radius_m
    if not np.any(clear < 0.0):
        return None
    jp = jac[:, :3]
    var = np.einsum("nij,jk,nik->n", jp, r.covariance + r.bias_covariance, jp)
    model = 0.5 * MODEL_ACCEL_SIGMA_MPS2 * np.maximum(t - t_last_obs, 0.0) ** 2
    tol = WOODWORK_SIGMAS * np.sqrt(np.maximum(var, 0.0) + SYSTEMATIC_SIGMA_M**2 + model**2)
    hit = np.nonzero(clear < -tol)[0]
    if not len(hit):
        return None
    j = int(hit[0])
    while j > 0 and clear[j - 1] < 0.0:
        j -= 1
    return float(t[j])


def crossing_along(velocity_mps: np.ndarray, depth_gradient: np.ndarray) -> np.ndarray:
    """How a shift of the path moves where it crosses a surface: ``I - v g^T / (g . v)``.

    The crossing is where the depth (of gradient ``g``) reaches zero; a path shifted by
    ``d`` gets there ``g . d / (g . v)`` earlier, so the point moves by ``d`` less ``v``
    times that.

    Arguments:
        velocity_mps: the ball's velocity at the crossing, m/s.
        depth_gradient: the depth's gradient there (the surface's normal).

    Returns:
        ``(3, 3)``.
    """
    v = np.asarray(velocity_mps, float)
    g = np.asarray(depth_gradient, float)
    rate = float(g @ v)
    rate = rate if abs(rate) > 1e-6 else math.copysign(1e-6, rate)
    return np.eye(3) - np.outer(v, g) / rate


def entry_face(goal: GoalFrame, outside_m: np.ndarray) -> tuple[int, int]:
    """The face of the goal box nearest a centre just outside it, where a path enters.

    Arguments:
        goal: the goal frame.
        outside_m: a ball centre just outside the box, m.

    Returns:
        ``(axis, side)``: the axis (0 x, 1 y, 2 z) and 0 for the face at the axis's low
        end, 1 for the high one. ``(1, 0)`` is the goal mouth (the plane ``y = r`` behind
        the line).
    """
    lo, hi = goal._centre_box
    p = np.asarray(outside_m, float)
    below, above = lo - p, p - hi
    gap = np.where(np.isfinite(np.maximum(below, above)), np.maximum(below, above), -np.inf)
    axis = int(np.argmax(gap))
    return axis, int(above[axis] > below[axis])


def _depth_gradient(goal: GoalFrame, p: np.ndarray) -> np.ndarray:
    eps = 1e-6
    out = np.zeros(3)
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        out[i] = (goal.box_depth_m(p + d) - goal.box_depth_m(p - d)) / (2 * eps)
    return out


def too_fast(r: FitResult, limit_mps: float, t_s: float = 0.0) -> bool:
    """Whether a fit's speed at a time (since its reference time; 0: the contact it starts
    at) exceeds a limit by more than SPEED_LIMIT_SIGMAS of its standard errors."""
    state, jac = _interp(r, np.array([t_s]))
    v = state[0, 3:6]
    speed = float(np.linalg.norm(v))
    if speed <= limit_mps:
        return False
    u = v / speed
    j = u @ jac[0, 3:6]
    sigma = math.sqrt(max(float(j @ r.covariance @ j), 0.0))
    return speed - SPEED_LIMIT_SIGMAS * sigma > limit_mps


def passive_speed_limit(before: SegmentFit, t_next_s: float, frame_s: float,
                        goal: GoalFrame) -> float | None:
    """The fastest the ball can leave a contact with the ground, a post or the bar.

    Such a contact gives the ball no energy: it leaves no faster than it came, but for its
    spin's energy turned into speed (at most MAX_SPIN_RADPS; a hollow sphere's rotational
    energy is 1/3 m (w r)^2). The contact is at such a surface where the earlier segment's
    path meets it before the later segment's first observation, or within a frame after it
    (the ball's blob as it lands, flattened in its shadow or on the line, may leave the
    earlier path a frame early, and the tracker cut there). A contact off anything else (the
    net, a keeper, a player's boot, which may add speed) has no limit, nor a roll's (it
    touches the ground throughout).

    Arguments:
        before: the earlier segment's fit (its path followed past its last observation).
        t_next_s: the later segment's first observation, s.
        frame_s: the frame interval, s.
        goal: the goal frame.

    Returns:
        The speed, m/s, or None where the contact is not known to be at such a surface.
    """
    if (before.reach_t_s is None or before.rolling or not math.isfinite(before.margin_sigma_m)
            or not np.all(np.isfinite(before.reach_m))):
        return None
    span = before.reach_t_s <= t_next_s + frame_s + 1e-9
    pos, vel = before.reach_m[span], before.reach_v_mps[span]
    r = goal.ball_radius_m
    touch = (pos[:, 2] <= r) | (goal.post_bar_distance_m(pos) <= r)
    if not np.any(touch):
        return None
    v = float(np.linalg.norm(vel[int(np.argmax(touch))]))
    return math.sqrt(v * v + (2.0 / 3.0) * (MAX_SPIN_RADPS * r) ** 2)


def contact_knot(before: SegmentFit, t_next_s: float, v_next_mps: np.ndarray, goal: GoalFrame):
    """Where and when the contact between two segments happened, from the earlier one's fit.

    A contact changes the ball's velocity, never its position: the later segment starts
    where the earlier one's path meets the contact. Between the last observation before it
    (``before``'s) and the first after it (at ``t_next_s``), that is where the earlier path
    first touches a surface the goal frame knows (the ground, a post, the bar), or, for a
    contact off anything else (the net, a keeper, a boot), somewhere in that gap: then the
    position is known only to the velocity's change times half the gap.

    Arguments:
        before: the earlier segment's fit.
        t_next_s: the later segment's first observation, s.
        v_next_mps: the later segment's velocity near its start (a kinematic estimate), m/s.
        goal: the goal frame.

    Returns:
        ``(t_s, position_m, covariance_m2)``, or None where the earlier fit cannot say (no
        valid fit, or it does not reach the later segment).
    """
    if (before.reach_t_s is None or not math.isfinite(before.margin_sigma_m)
            or not np.all(np.isfinite(before.reach_cov_m2))):
        return None
    t = before.reach_t_s
    if t_next_s < t[0] - 1e-9 or t_next_s > t[-1] + 1e-9:
        return None
    span = t <= t_next_s + 1e-9
    pos, vel, cov = before.reach_m[span], before.reach_v_mps[span], before.reach_cov_m2[span]
    r = goal.ball_radius_m
    # (A ball rolling on the ground touches it throughout: its contact is something else.)
    woodwork = goal.post_bar_distance_m(pos) <= r
    if woodwork[0]:
        # The path touches a post or the bar already at the earlier segment's last
        # observation: the contact was then or before, and its last points may be the ball's
        # after it (a blob at the post placed across the posts by two rays nearly along
        # each other): where the path is then is not where the ball left (seed 511 off the
        # post: 108 mm from it, the next segment pinned there crossing the line 111 mm off).
        return None
    touch = ((pos[:, 2] <= r) | woodwork) & (not before.rolling)
    if np.any(touch):
        k = int(np.argmax(touch))
        return float(t[k]), pos[k].copy(), cov[k].copy()
    # Off something the judge does not model: the middle of the gap.
    k = len(pos) // 2
    half = 0.5 * (float(t[len(pos) - 1]) - float(t[0]))
    dv = float(np.linalg.norm(np.asarray(v_next_mps) - vel[k]))
    return float(t[k]), pos[k].copy(), cov[k] + (dv * half) ** 2 * np.eye(3)


def contact_knot_back(after: SegmentFit, t_prev_s: float, v_prev_mps: np.ndarray):
    """Where the contact that ended a segment happened, from the next segment's fit: its
    path at its first observation, followed back to the middle of the gap since the earlier
    segment's last observation (at ``t_prev_s``), with the change of velocity times half the
    gap in its covariance (the contact's moment in the gap is not known).

    Arguments:
        after: the later segment's fit.
        t_prev_s: the earlier segment's last observation, s.
        v_prev_mps: the earlier segment's velocity there, m/s.

    Returns:
        ``(t_s, position_m, covariance_m2)``, or None where the later fit cannot say.
    """
    if (after.start_cov_m2 is None or after.path_m is None or not len(after.path_m)
            or not math.isfinite(after.margin_sigma_m)
            or not np.all(np.isfinite(after.start_cov_m2))):
        return None
    t1 = after.observed_s[0]
    if not t_prev_s < t1:
        return None
    half = 0.5 * (t1 - t_prev_s)
    v1 = after.start_v_mps
    dv = float(np.linalg.norm(v1 - np.asarray(v_prev_mps)))
    p = after.path_m[0] - v1 * half
    return t1 - half, p, after.start_cov_m2 + (dv * half) ** 2 * np.eye(3)
