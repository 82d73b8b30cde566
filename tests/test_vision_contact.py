"""The deepest point of a segment that a contact ended: where its fitted path meets the motion
after it (vision._contact), against a synthetic clearance whose contact falls between frames."""

from types import SimpleNamespace

import numpy as np
from helpers import fit_test_cameras

from kickopt._integrate import RK4
from kickopt._presets import GRAVITY_MPS2
from vision import Blob, GoalFrame, project
from vision._contact import contact_on_path, deepest_at_contact
from vision._crossing import SegmentFitter
from vision._motion import RollingBall, integrate_samples
from vision._reconstruct import Point3
from vision._track import Observation

GOAL = GoalFrame.from_preset("football")
R = GOAL.ball_radius_m
FPS = 120.0  # (the rate of the other fit tests: the same compiled fits serve)
POINT_SIGMA_M = 0.004


def _cams():
    return fit_test_cameras(FPS)


def _roll():
    # A ball rolling over the line at 5 m/s, 0.2 m from the goal's centre.
    y0 = np.array([0.2, -1.6, R, 0.0, 5.0, 0.0, -5.0 / R, 0.0, 0.0])
    _, ys, _ = integrate_samples(RollingBall(rolling_resistance=0.1), y0, -1e9,
                                 RK4(step_s=5e-4, t_max_s=0.6))
    ys = np.vstack([y0, np.asarray(ys)])
    return np.arange(len(ys)) * 5e-4, ys


def _clearance(margin_m=0.03, frames_short=1.4, v_out=(1.5, -9.0, 2.5), seen_from=1,
               cleared=True):
    """A roll cleared ``margin_m`` past the line: its segment's last observation
    ``frames_short`` frames before the contact (the defender's leg over the ball from then),
    the next frame's point still on the roll, the later ones on the clearance (the frames after the
    last before ``seen_from`` unseen; not ``cleared``: the roll goes on). Returns the segment's
    closed fit, the points after it, the contact's time and the clearance's position at a
    time."""
    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    ts, ys = _roll()
    t_c = float(np.interp(R + margin_m, ys[:, 1], ts))
    p_c = np.array([np.interp(t_c, ts, ys[:, j]) for j in range(3)])

    def roll_at(t):
        return np.array([np.interp(t, ts, ys[:, j]) for j in range(3)])

    def out_at(t):
        d = t - t_c
        return p_c + np.array(v_out) * d + np.array([0.0, 0.0, -0.5 * GRAVITY_MPS2 * d * d])

    rng = np.random.default_rng(3)
    t_last = t_c - frames_short / FPS
    window = []
    for i, t in enumerate(np.arange(t_last - 0.3, t_last + 1e-9, 1 / FPS)):
        p = roll_at(t)
        blobs = {}
        for k, cam in enumerate(cams):
            r = cam.focal_px * R / float(p @ cam.R[2] + cam.tvec[2])
            uv = project(cam, p[None])[0] + rng.normal(0.0, 0.3, 2)
            blobs[k] = Blob(uv[0], uv[1], r, 0.0, 0.0, np.pi * r * r, 1.0, 60.0, False, False,
                            0.3)
        point = Point3(t, p + rng.normal(0.0, POINT_SIGMA_M, 3),
                       np.eye(3) * POINT_SIGMA_M**2, tuple(blobs))
        window.append(Observation(t, i, blobs, {k: t for k in blobs}, point))
    track = SimpleNamespace(id=1, segment_points=lambda k: window)
    fit = fitter.fit(track, 0, closed=True)
    after = []
    for n in range(seen_from, seen_from + 11):
        t = t_last + n / FPS
        p = roll_at(t) if t <= t_c or not cleared else out_at(t)
        after.append(Point3(t, p + rng.normal(0.0, POINT_SIGMA_M, 3),
                            np.eye(3) * POINT_SIGMA_M**2, (0, 1)))
    return fit, after, t_c, out_at


def test_a_clearance_past_the_line_is_judged_at_the_contact_between_frames():
    fit, after, t_c, _ = _clearance()
    # The segment ends 1.4 frames (58 mm at 5 m/s) before the contact: its own margin, even
    # followed half a frame on, is short of the line, and no goal.
    assert fit.margin_m < 0.0
    assert fit.margin_m + 3.0 * fit.margin_sigma_m > 0.0  # (uncertain)
    contact = contact_on_path(fit, after, GOAL)
    assert contact is not None
    assert abs(contact.t_s - t_c) < 0.25 / FPS
    assert contact.interval_s[0] <= t_c + 0.1 / FPS and t_c - 0.1 / FPS <= contact.interval_s[1]
    deepest = deepest_at_contact(fit, after, GOAL)
    err = deepest.margin_m - 0.03
    assert abs(err) < 3.0 * deepest.margin_sigma_m
    assert abs(err) < 0.01
    assert deepest.margin_m - 3.0 * deepest.margin_sigma_m > 0.0  # a goal
    # Its uncertainty is no smaller than the fit's own (the cameras' biases move both).
    assert deepest.margin_sigma_m >= fit.margin_sigma_m
    assert deepest.margin_t_s == contact.t_s
    # The fit's path, short of the line, has no crossing; followed to the contact it has,
    # where the roll crossed (the centre at y = r), within its error.
    ts, ys = _roll()
    assert fit.crossing_m is None
    assert fit.observed_s[1] < deepest.crossing_t_s < contact.t_s
    assert abs(deepest.crossing_t_s - float(np.interp(R, ys[:, 1], ts))) < 0.2 / FPS
    x_true = float(np.interp(deepest.crossing_t_s, ts, ys[:, 0]))
    assert abs(deepest.crossing_m[0] - x_true) < 3.0 * deepest.crossing_sigma_m[0]
    assert deepest.through_mouth


def test_a_contact_short_of_the_line_keeps_the_clearance_short():
    fit, after, t_c, _ = _clearance(margin_m=-0.03)
    deepest = deepest_at_contact(fit, after, GOAL)
    assert abs(deepest.margin_m + 0.03) < 3.0 * deepest.margin_sigma_m
    assert deepest.margin_m + 3.0 * deepest.margin_sigma_m < 0.0  # no goal
    assert deepest.crossing_m is None


def test_no_contact_is_placed_beyond_the_path_followed():
    # The segment's last observation 4.5 frames before the contact (the ball unseen behind
    # the defender meanwhile): the contact is beyond the three frames the fitted path is
    # followed past its end, where that path is not known; the fit stands as it is.
    fit, after, t_c, _ = _clearance(frames_short=4.5, seen_from=5)
    assert contact_on_path(fit, after, GOAL) is None
    assert deepest_at_contact(fit, after, GOAL) is fit


def test_a_path_that_goes_on_has_no_contact_deeper_than_its_stated_error():
    # No contact: the points after the segment go on along the roll (a cut the tracker made
    # in one path). Whatever meeting is found, its depth is the roll's there within the
    # stated error.
    fit, after, t_c, _ = _clearance(cleared=False)
    ts, ys = _roll()
    deepest = deepest_at_contact(fit, after, GOAL)
    true_depth = float(np.interp(deepest.margin_t_s, ts, ys[:, 1])) - R
    assert abs(deepest.margin_m - true_depth) < 3.0 * deepest.margin_sigma_m


def test_the_judge_gives_the_clearance_past_the_line_at_its_contact():
    # The whole judge's end of play on the tracked clearance: the roll's segment, its last
    # observation 1.4 frames before the contact (the next frame's ball hidden by the
    # defender's leg), and the clearance's segment. On main the margin is the roll's fit's,
    # short of the line, and the play uncertain; taken at the contact, it is the goal the
    # clearance came too late to stop.
    from vision._calibration import Calibration, GoalSpec
    from vision._decision import Verdict
    from vision._judge import Judge, _TrackState
    from vision._reconstruct import triangulate_blobs
    from vision._track import Segment, Track

    cams = _cams()
    judge = Judge(Calibration(cams, GoalSpec("football", 7.32, 2.44, 0.12), R))
    ts, ys = _roll()
    t_c = float(np.interp(R + 0.03, ys[:, 1], ts))
    p_c = np.array([np.interp(t_c, ts, ys[:, j]) for j in range(3)])
    v_out = np.array([1.5, -9.0, 2.5])
    t_last = t_c - 1.4 / FPS
    times = np.arange(t_last - 0.4, t_last + 12.5 / FPS, 1.0 / FPS)
    rng = np.random.default_rng(4)
    track = Track(1)
    for i, t in enumerate(times):
        if t_last + 1e-9 < t <= t_c:
            continue  # (the leg over the ball)
        if t <= t_c:
            p = np.array([np.interp(t, ts, ys[:, j]) for j in range(3)])
        else:
            d = t - t_c
            p = p_c + v_out * d + np.array([0.0, 0.0, -0.5 * GRAVITY_MPS2 * d * d])
        blobs = {}
        for k, cam in enumerate(cams):
            u, v = project(cam, p[None])[0] + rng.normal(0.0, 0.3, 2)
            r = cam.focal_px * R / float(p @ cam.R[2] + cam.tvec[2])
            blobs[k] = Blob(u, v, r, 0.0, 0.0, np.pi * r * r, 1.0, 90.0, False, False, 0.3)
        point = triangulate_blobs(cams, blobs, t)
        track.observations.append(Observation(t, i, blobs, {0: t, 1: t}, point,
                                              0 if t <= t_last + 1e-9 else 1))
    n0 = sum(o.segment == 0 for o in track.observations)
    track.segments = [Segment(0, 0, n0 - 1, closed=True),
                      Segment(1, n0, len(track.observations) - 1, closed=True)]
    for s in track.segments:
        s.refined = (s.first, s.last)
    state = judge.states.setdefault(1, _TrackState(seen_outside=True, relevant=True))
    depth = GOAL.box_depth_m(np.array([o.point.position_m for o in track.observations]))
    i_deep = int(np.argmax(depth))
    state.deepest_raw = (float(depth[i_deep]), 0.005, track.observations[i_deep].t_s, i_deep)
    state.deepest_point = track.observations[i_deep].point.position_m.copy()
    own = judge._fit(track, 0, closed=True)
    judge._fit(track, 1, closed=True)
    assert own.margin_m < 0.0 < own.margin_m + 3.0 * own.margin_sigma_m  # short: uncertain
    (d,) = judge._finalise(track, state, None)
    assert d.verdict is Verdict.GOAL
    assert abs(d.margin_m - 0.03) < 3.0 * d.uncertainty_m
    assert abs(d.margin_m - 0.03) < 0.01
