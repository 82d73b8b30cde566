"""The judge's physics fit: kickopt's dynamics fitted to image observations, against known
trajectories (the optax L-BFGS variant is compared in benchmarks/bench_judge.py)."""

import numpy as np
import pytest
from helpers import fit_test_cameras

from kickopt import Aero
from vision import GoalFrame, project
from vision._crossing import SegmentFitter, assess
from vision._fit import CameraStack, fit_segment, initial_theta, pad_observations
from vision._motion import RollingBall, integrate_samples
from vision._path import BallPath, law10_truth
from vision._script import build_path

GOAL = GoalFrame.from_preset("football")
AERO = Aero(radius_m=0.11, mass_kg=0.43)


FPS = 120.0  # the rate of the end-to-end tests: the same compiled fits serve both


def _cams():
    return fit_test_cameras(FPS)


def _fit(fitter, theta0, cams, obs):
    # One segment's fit, its result as numpy arrays.
    r = fit_segment(fitter, theta0, AERO, CameraStack.from_cameras(cams), obs)
    return type(r)(*(np.asarray(v) for v in r))


def _assess_window(r, rolling, times, sigma_px):
    # The margin and crossing of a fit over ``times`` (observed throughout; two cameras, each
    # centre's error ``sigma_px``).
    span = times[-1] - times[0]
    return assess(r, GOAL, 1, 0, rolling, times[0], 0.0, span, span,
                  np.full(2 * len(times), sigma_px))


def _observe(path: BallPath, cams, times, sigma, rng, size, with_size=False, knot=None,
             end_knot=None, seen_by=None, reads_low_m=0.0, **pad):
    cam_i, ts, uv, sig, rad, srad = [], [], [], [], [], []
    for k, cam in enumerate(cams):
        if seen_by is not None and k not in seen_by:
            continue
        # Centres that read ``reads_low_m`` below the ball's (a shaded underside).
        p = path.position_at(times) - np.array([0.0, 0.0, reads_low_m])
        depth = p @ cam.R[2] + cam.tvec[2]
        cam_i += [k] * len(times)
        ts += list(times - times[0])
        uv += list(project(cam, p) + rng.normal(0.0, sigma, (len(times), 2)))
        sig += [sigma] * len(times)
        r = cam.focal_px * 0.11 / depth
        rad += list(r * (1 + rng.normal(0.0, 0.02, len(times))))
        srad += list(0.02 * r) if with_size else [np.inf] * len(times)
    return pad_observations(np.array(cam_i), np.array(ts), np.array(uv), np.array(sig),
                            np.array(rad), np.array(srad), size, knot=knot, end_knot=end_knot,
                            **pad)


def test_fit_recovers_a_curling_shot_and_its_crossing():
    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    # A shot with sidespin into the goal (kickopt's aero flight, scripted net contact).
    y0 = np.array([1.5, -9.0, 0.5, -2.0, 24.0, 3.0, 0.0, 0.0, 40.0])
    path = build_path("football", GOAL, y0, duration_s=0.6)
    truth = law10_truth(path, GOAL)
    assert truth.goal
    t_cross = truth.crossing_t_s
    times = np.arange(t_cross - 0.25, t_cross + 0.02, 1 / FPS)
    rng = np.random.default_rng(3)
    obs = _observe(path, cams, times, 0.4, rng, fitter.max_obs)
    p0, v0 = path.state_at(times[0])
    theta0 = initial_theta(False, p0 + rng.normal(0, 0.05, 3), v0 * 1.03)
    r = _fit(fitter.air, theta0, cams, obs)
    sd = np.sqrt(np.diag(r.covariance))
    # The launch state within four standard errors of the truth; the errors are millimetres.
    assert np.all(np.abs(r.theta[:3] - p0) < 4 * sd[:3] + 1e-4)
    assert np.all(sd[:3] < 0.005)
    assert r.chi2 / r.dof == pytest.approx(1.0, abs=0.25)
    fit = _assess_window(r, False, times, 0.4)
    assert fit.crossing_t_s == pytest.approx(t_cross, abs=2e-4)
    err = np.array(fit.crossing_m) - np.array(truth.crossing_m)
    assert abs(err[0]) < 4 * fit.crossing_sigma_m[0] and abs(err[2]) < 4 * fit.crossing_sigma_m[1]
    assert np.hypot(err[0], err[2]) < 0.005


def _roll_to_rest_2cm_over(x_m=0.3):
    # A ball rolling to rest 2 cm past the line (rolling resistance 0.13): its launch speed
    # bisected so that it stops at y = r + 0.02.
    model = RollingBall(rolling_resistance=0.13)
    from kickopt._integrate import RK4

    y0 = np.array([x_m, -2.0, 0.11, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    lo, hi = 0.5, 5.0
    integ = RK4(step_s=2e-3, t_max_s=4.0)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        y0[4], y0[6] = mid, -mid / 0.11
        _, ys, _ = integrate_samples(model, y0, -1e9, integ)
        lo, hi = (mid, hi) if np.asarray(ys)[-1, 1] < 0.13 else (lo, mid)
    _, ys, _ = integrate_samples(model, y0, -1e9, integ)
    ts = np.arange(1, len(ys) + 1) * 2e-3
    states = np.vstack([y0, np.asarray(ys)])
    return BallPath(np.concatenate([[0.0], ts]), states[:, :3], states[:, 3:6], states[:, 6:9],
                    np.zeros(len(states), int))


def test_rolling_fit_and_the_stopping_margin():
    # A ball rolling to rest 2 cm past the line (rolling resistance 0.13, not the prior's 0.1).
    cams = _cams()
    path = _roll_to_rest_2cm_over()
    truth = law10_truth(path, GOAL)
    assert truth.margin_m == pytest.approx(0.02, abs=1e-3)
    fitter = SegmentFitter(cams, GOAL, "football")
    # The judge's window: the last 0.3 s before the ball comes to rest (at about 2.3 s).
    t_rest = float(path.t_s[np.argmax(np.linalg.norm(path.velocity_mps, axis=1) < 0.02)])
    times = np.arange(t_rest - fitter.window_s + 0.01, t_rest, 1 / FPS)
    rng = np.random.default_rng(5)
    obs = _observe(path, cams, times, 0.4, rng, fitter.max_obs)
    p0, v0 = path.state_at(times[0])
    r = _fit(fitter.ground, initial_theta(True, p0, v0), cams, obs)
    fit = _assess_window(r, True, times, 0.4)
    assert fit.margin_m == pytest.approx(0.02, abs=max(4 * fit.margin_sigma_m, 0.002))
    assert fit.margin_sigma_m < 0.005


def test_a_roll_whose_centres_read_low_in_both_cameras_keeps_its_margin():
    # A ball on the ground is darkest where it meets the grass, in every camera: its centres
    # read low, here by a quarter of its radius in both views of the corners rig, near the
    # post. Held at the ball's radius, the roll turns that into depth along the rays (the
    # margin 5-6 mm short) and misses the images by 3 times their noise; solving for the
    # apparent height (two cameras tell it from depth) keeps the margin and finds the height
    # the centres read at.
    from vision._scenes import camera_rig

    cams = camera_rig(GOAL, 2, FPS, jitter=0.0, rig="corners")
    path = _roll_to_rest_2cm_over(x_m=2.3)
    truth = law10_truth(path, GOAL)
    assert truth.margin_m == pytest.approx(0.02, abs=1e-3)
    fitter = SegmentFitter(cams, GOAL, "football")
    t_rest = float(path.t_s[np.argmax(np.linalg.norm(path.velocity_mps, axis=1) < 0.02)])
    times = np.arange(t_rest - 0.15, t_rest + 0.14, 1 / FPS)  # the roll and the rest
    low = 0.25 * 0.11
    fits = {}
    for prior in (1e-3, 0.25 * 0.11):
        obs = _observe(path, cams, times, 0.4, np.random.default_rng(5), fitter.max_obs,
                       reads_low_m=low, height_prior_m=prior)
        p0, v0 = path.state_at(times[0])
        r = _fit(fitter.ground, initial_theta(True, p0, v0), cams, obs)
        fits[prior] = (r, _assess_window(r, True, times, 0.4))
    r_held, held = fits[1e-3]
    r_free, free = fits[0.25 * 0.11]
    assert truth.margin_m - held.margin_m > 0.004
    assert np.sqrt(r_held.chi2 / r_held.dof) > 2.5
    assert free.margin_m == pytest.approx(truth.margin_m, abs=0.0015)
    assert free.margin_sigma_m <= held.margin_sigma_m
    assert np.sqrt(r_free.chi2 / r_free.dof) < 1.2
    assert r_free.theta[2] == pytest.approx(-low, abs=0.002)
    assert r_free.dof == r_held.dof - 1


def _judged_rest(cams, path, times, offsets_px, monkeypatch=None):
    # SegmentFitter.fit on a track of a roll observed at ``times`` by every camera, each
    # camera's centres moved by its ``offsets_px`` (u, v); with ``monkeypatch``, the apparent
    # height held at the ball's radius.
    from vision import Blob, _crossing
    from vision._reconstruct import triangulate_blobs
    from vision._track import Observation, Segment, Track

    if monkeypatch is not None:
        monkeypatch.setattr(_crossing, "APPARENT_HEIGHT_PRIOR_RADII", 0.001)
    rng = np.random.default_rng(11)
    track = Track(1)
    for i, t in enumerate(times):
        p = path.position_at(np.array([t]))
        blobs = {}
        for k, cam in enumerate(cams):
            u, v = project(cam, p)[0] + np.asarray(offsets_px[k]) + rng.normal(0.0, 0.3, 2)
            r = cam.focal_px * 0.11 / float(p[0] @ cam.R[2] + cam.tvec[2])
            blobs[k] = Blob(u, v, r, 0.0, 0.0, 3.1 * r * r, 1.0, 90.0, False, False, 0.3)
        point = triangulate_blobs(cams, blobs, t)
        track.observations.append(Observation(t, i, blobs, {0: t, 1: t}, point, 0))
    track.segments = [Segment(0, 0, len(times) - 1, closed=False)]
    fit = SegmentFitter(cams, GOAL, "football").fit(track, 0, closed=False)
    if monkeypatch is not None:
        monkeypatch.undo()
    return fit


def test_the_judge_solves_for_the_apparent_height_only_where_it_explains_the_images(
        monkeypatch):
    # Both cameras' centres low by the contact's shade (about 2.5 px here, a quarter of the
    # ball's radius lower): the judge's fit solves for the height, and the margin is right.
    # One camera's centres off alone (a keeper's hand over its view of the ball): no common
    # height explains that, and the fit is the one held at the radius, as before.
    from vision._scenes import camera_rig

    cams = camera_rig(GOAL, 2, FPS, jitter=0.0, rig="corners")
    path = _roll_to_rest_2cm_over(x_m=2.3)
    truth = law10_truth(path, GOAL)
    t_rest = float(path.t_s[np.argmax(np.linalg.norm(path.velocity_mps, axis=1) < 0.02)])
    times = np.arange(t_rest - 0.15, t_rest + 0.14, 1 / FPS)
    p_rest = path.position_at(np.array([t_rest]))
    low = []
    for cam in cams:  # the image shift of a ball a quarter of its radius lower
        uv = project(cam, np.vstack([p_rest, p_rest - [0.0, 0.0, 0.25 * 0.11]]))
        low.append(uv[1] - uv[0])
    shaded = _judged_rest(cams, path, times, low)
    shaded_held = _judged_rest(cams, path, times, low, monkeypatch)
    assert shaded.margin_m == pytest.approx(truth.margin_m, abs=0.0015)
    assert abs(shaded_held.margin_m - truth.margin_m) > 0.004
    assert shaded.rms_px < 0.6 < 1.5 < shaded_held.rms_px
    hand = [(0.0, 0.0), (4.0, -3.0)]
    covered = _judged_rest(cams, path, times, hand)
    covered_held = _judged_rest(cams, path, times, hand, monkeypatch)
    assert covered.margin_m == covered_held.margin_m
    assert covered.margin_sigma_m == covered_held.margin_sigma_m


def _segment_fit(**kw):
    from vision._crossing import SegmentFit

    base = dict(track=1, segment=0, rolling=False, observed_s=(0.0, 0.1), margin_m=-1.0,
                margin_sigma_m=0.003, margin_t_s=0.1, margin_point_m=np.zeros(3),
                crossing_t_s=None, crossing_m=None, crossing_sigma_m=None, rms_px=0.5,
                chi2_dof=1.0, iterations=5)
    base.update(kw)
    return SegmentFit(**base)


def test_contact_knot_is_where_the_earlier_path_meets_the_ground():
    from vision._crossing import contact_knot

    # A falling ball (vacuum parabola) seen last at t = 0.1 s, 2 cm above the ground.
    g, r = 9.81, GOAL.ball_radius_m
    vz0 = -3.0
    z_last = r + 0.02
    t = np.linspace(0.1, 0.125, 101)
    tau = t - 0.1
    pos = np.stack([np.full_like(t, 0.5), -2.0 + 10.0 * tau, z_last + vz0 * tau - 0.5 * g * tau**2],
                   axis=1)
    vel = np.stack([np.zeros_like(t), np.full_like(t, 10.0), vz0 - g * tau], axis=1)
    cov = np.tile(np.eye(3) * 1e-6, (len(t), 1, 1))
    before = _segment_fit(reach_t_s=t, reach_m=pos, reach_v_mps=vel, reach_cov_m2=cov)
    t_c, p_c, c_c = contact_knot(before, 0.1083, np.array([0.0, 9.0, 2.5]), GOAL)
    # Closed form: z_last + vz0 tau - g tau^2 / 2 = r.
    tau_c = (vz0 + np.sqrt(vz0**2 + 2 * g * 0.02)) / g
    assert t_c == pytest.approx(0.1 + tau_c, abs=3e-4)  # the reach path's spacing, 0.25 ms
    assert p_c[2] == pytest.approx(r, abs=1e-3)
    np.testing.assert_allclose(c_c, np.eye(3) * 1e-6)
    # Off something the frame does not model (no surface in the gap): the gap's middle,
    # with the change of velocity over half the gap in its uncertainty.
    high = pos + np.array([0.0, 0.0, 1.0])
    before = _segment_fit(reach_t_s=t, reach_m=high, reach_v_mps=vel, reach_cov_m2=cov)
    t_c, p_c, c_c = contact_knot(before, 0.104, vel[0] + np.array([0.0, -10.0, 0.0]), GOAL)
    assert t_c == pytest.approx(0.102, abs=3e-4)
    assert np.sqrt(c_c[0, 0]) == pytest.approx(10.0 * 0.002, rel=0.05)
    # No valid fit before, or a gap beyond its reach: no knot.
    assert contact_knot(_segment_fit(margin_sigma_m=np.inf, reach_t_s=t, reach_m=pos,
                                     reach_v_mps=vel, reach_cov_m2=cov), 0.105, vel[0],
                        GOAL) is None
    assert contact_knot(before, 0.2, vel[0], GOAL) is None


def test_knot_pins_a_one_camera_segment_after_a_contact():
    # The ball leaves the bar downwards into the goal; one camera sees it (the other's view
    # is blocked by the post), so depth along its rays comes from gravity alone. The
    # contact's position, from the segment before, pins the start of the path.
    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    y0 = np.array([-0.4, -0.18, 2.37, -2.1, 3.0, -15.3, -11.0, 0.0, 12.0])
    path = build_path("football", GOAL, y0, duration_s=0.2)
    truth = law10_truth(path, GOAL)
    assert truth.goal
    times = np.arange(0.0, 0.14, 1 / FPS)
    # (Both cameras in the stack, observations from the second only: the same problem as a
    # one-camera stack, and the same compiled fit as the other tests.)
    stack = CameraStack.from_cameras(cams)
    p0, v0 = path.state_at(times[0])
    theta0 = initial_theta(False, p0 + np.array([0.1, 0.1, -0.05]), v0 * 0.95)
    errors = {}
    t_end = times[-1] + 0.5 / FPS
    end = (t_end, path.position_at(t_end) - 0.002, np.eye(3) * 0.003**2)
    for name, knots in (("none", (None, None)),
                        ("knot", ((0.0, y0[:3] + 0.002, np.eye(3) * 0.003**2), None)),
                        ("both", ((0.0, y0[:3] + 0.002, np.eye(3) * 0.003**2), end))):
        data = _observe(path, cams, times, 0.5, np.random.default_rng(7), fitter.max_obs,
                        knot=knots[0], end_knot=knots[1], seen_by=(1,))
        r = fit_segment(fitter.air, theta0, AERO, stack, data)
        r = type(r)(*(np.asarray(v) for v in r))
        fit = assess(r, GOAL, 1, 0, False, times[0], 0.0, t_end, times[-1], np.full(len(times),
                                                                                     0.5))
        cross = (np.inf if fit.crossing_m is None else
                 np.hypot(*(np.asarray(fit.crossing_m) - truth.crossing_m)[[0, 2]]))
        errors[name] = (np.linalg.norm(r.theta[:3] - p0), cross)
    # Without the knot the depth along the camera's rays is free (metres off here); with it
    # the start is within the knot's few millimetres, but the velocity along the rays is
    # not pinned (the crossing 7 cm off, as the bar clip of benchmarks/README.md); with the
    # contact that ended the segment pinned too, the crossing is within the 15 mm.
    assert errors["knot"][0] < 0.008
    assert errors["none"][0] > 0.05
    assert errors["both"][1] < 0.015
    assert errors["knot"][1] > 3 * errors["both"][1]


def test_passive_speed_limit_is_the_landing_speed_and_its_spins_energy():
    from vision._crossing import MAX_SPIN_RADPS, passive_speed_limit

    # A ball falling at 15 m/s (and 6 m/s along the ground) seen last 1 cm above the ground:
    # it lands 0.7 ms on, in the gap before the next segment's first observation or within a
    # frame after it; it leaves no faster than it came but for its spin's energy.
    r = GOAL.ball_radius_m
    t = np.linspace(0.1, 0.1125, 51)
    tau = t - 0.1
    vel = np.stack([np.full_like(t, -6.0), np.full_like(t, 2.0), -15.0 - 9.81 * tau], axis=1)
    pos = np.array([-1.9, 0.1, r + 0.01]) + np.cumsum(vel * (t[1] - t[0]), axis=0) - vel[0] \
        * (t[1] - t[0])
    before = _segment_fit(reach_t_s=t, reach_m=pos, reach_v_mps=vel,
                          reach_cov_m2=np.tile(np.eye(3) * 1e-6, (len(t), 1, 1)))
    k = int(np.argmax(pos[:, 2] <= r))
    v_in = float(np.linalg.norm(vel[k]))
    limit = np.sqrt(v_in**2 + (2.0 / 3.0) * (MAX_SPIN_RADPS * r) ** 2)
    for t_next in (0.1042, 0.1004):  # after the landing; just before it (within a frame)
        assert passive_speed_limit(before, t_next, 1 / 240, GOAL) == pytest.approx(limit)
    assert limit < v_in + 1.5
    # Off something in the air (the net, a keeper, a boot: it may add speed), or after a
    # roll (on the ground throughout), or from a fit that holds nothing: no limit.
    high = _segment_fit(reach_t_s=t, reach_m=pos + np.array([0.0, 0.0, 1.0]), reach_v_mps=vel,
                        reach_cov_m2=before.reach_cov_m2)
    assert passive_speed_limit(high, 0.1042, 1 / 240, GOAL) is None
    rolled = _segment_fit(rolling=True, reach_t_s=t, reach_m=pos, reach_v_mps=vel,
                          reach_cov_m2=before.reach_cov_m2)
    assert passive_speed_limit(rolled, 0.1042, 1 / 240, GOAL) is None
    lost = _segment_fit(margin_sigma_m=np.inf, reach_t_s=t, reach_m=pos, reach_v_mps=vel,
                        reach_cov_m2=before.reach_cov_m2)
    assert passive_speed_limit(lost, 0.1042, 1 / 240, GOAL) is None


def _lone_bounce_window(n_frames):
    # A ball leaving the ground just behind the line upwards into the goal (a bounce off the
    # bar's rebound), seen by the oblique camera alone, every blob 0.85 of the ball's size;
    # the tracker's points where the rays meet the ground: a lone camera's prediction from
    # the bounce's first frames is a roll along them (benchmarks/README.md, bar-511).
    from types import SimpleNamespace

    from vision import Blob
    from vision._reconstruct import Point3
    from vision._track import Observation

    cams = _cams()
    cam = cams[1]
    y0 = np.array([-1.2, 0.15, 0.11, -2.5, 1.5, 8.0, 0.0, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=0.5)
    times = np.arange(1, n_frames + 1) / FPS
    rng = np.random.default_rng(11)
    window = []
    for i, t in enumerate(times):
        p = path.position_at(np.array([t]))
        u, v = project(cam, p)[0] + rng.normal(0.0, 0.3, 2)
        radius = 0.85 * cam.focal_px * 0.11 / float(p[0] @ cam.R[2] + cam.tvec[2])
        blob = Blob(u, v, radius * (1 + rng.normal(0.0, 0.03)), 0.0, 0.0, 380.0, 1.0, 90.0,
                    False, False, 0.3)
        ray = p[0] - cam.centre_m
        on_ground = cam.centre_m + (0.11 - cam.centre_m[2]) / ray[2] * ray
        window.append(Observation(t, i, {1: blob}, {1: t},
                                  Point3(t, on_ground, np.eye(3) * 0.05**2, (1,))))
    deepest = float(np.max(GOAL.box_depth_m(path.position_at(np.linspace(0.0, times[-1],
                                                                          400)))))
    # The bounce, placed by both cameras before it (a few millimetres).
    knot = (0.0, y0[:3] + 0.003, np.eye(3) * 0.005**2)
    return SimpleNamespace(id=1, segment_points=lambda k: window), knot, y0, deepest, cams


def test_a_lone_cameras_flight_from_a_contact_two_cameras_placed_is_pinned_by_it():
    # 0.3 s of the flight after the bounce. A path scaled about the camera by the ball's
    # size's spread (15 %) projects to the same images, so the contact's position from the
    # camera's own earlier fit leaves the margin to that scale: +-1.4 m, uncertain. Placed by
    # two cameras, the contact is a point of the path this camera's scale cannot move: the
    # scale is known to its few millimetres over its 15 m, and the goal is certain.
    track, knot, _, deepest, cams = _lone_bounce_window(36)
    fitter = SegmentFitter(cams, GOAL, "football")
    own = fitter.fit(track, 0, closed=False, after_flight=True, knot=knot)
    assert own.margin_m - 3 * own.margin_sigma_m < 0.0
    pinned = fitter.fit(track, 0, closed=False, after_flight=True, knot=knot, pins=(True, False))
    assert not pinned.rolling and pinned.lone
    assert pinned.margin_m - 3 * pinned.margin_sigma_m > 0.0
    assert abs(pinned.margin_m - deepest) < 3 * pinned.margin_sigma_m
    assert pinned.margin_sigma_m < 0.1


def test_a_lone_roll_faster_than_the_ball_left_the_ground_is_not_the_balls():
    # Six frames after the bounce: the rays' meetings with the ground run away from the
    # camera as the ball rises, a roll along them explains the images (its extra unknowns
    # spared, the model kept), and the flight's velocity along the rays is not yet known.
    # The roll is far faster than the 8.5 m/s the ball left the ground at: no bounce adds
    # speed. Without that bound the roll's margin (+0.7 m) is held only by the flight's
    # doubt; with it the flight is the ball's, its margin within its error of the truth.
    track, knot, y0, deepest, cams = _lone_bounce_window(6)
    fitter = SegmentFitter(cams, GOAL, "football")
    unbound = fitter.fit(track, 0, closed=False, after_flight=True, knot=knot,
                         pins=(True, False))
    assert unbound.rolling and unbound.margin_m > deepest + 0.3
    assert unbound.margin_m - 3 * unbound.margin_sigma_m < 0.0
    bound = fitter.fit(track, 0, closed=False, after_flight=True, knot=knot, pins=(True, False),
                       speed_limit_mps=float(np.linalg.norm(y0[3:6])) + 1.0)
    assert not bound.rolling
    assert abs(bound.margin_m - deepest) < 3 * bound.margin_sigma_m


def test_goal_on_a_segment_begun_inside_reports_the_crossing_of_the_one_before():
    from vision._decision import Verdict, decision_from_fit

    # Off the bar and down behind the line: the segment after the bounce is certain (deep
    # inside), its first observation already in the goal; the crossing is the earlier one's.
    crossed = _segment_fit(segment=1, observed_s=(0.28, 0.41), margin_m=0.05,
                           crossing_t_s=0.378, crossing_m=np.array([-0.59, 0.11, 0.80]),
                           crossing_sigma_m=(0.01, 0.03))
    inside = _segment_fit(segment=2, observed_s=(0.421, 0.45), margin_m=0.3,
                          crossing_t_s=0.421, crossing_m=np.array([-0.69, 0.24, 0.1]),
                          crossing_sigma_m=(0.02, 0.02))
    d = decision_from_fit(inside, Verdict.GOAL, 108, 0.45, earlier=[crossed, inside])
    assert (d.t_s, d.x_m, d.z_m) == (0.378, -0.59, 0.80)
    assert d.margin_m == 0.3 and d.extra["crossing_segment"] == 1
    # Nothing crossed before it: its crossing was not observed, and says so.
    d = decision_from_fit(inside, Verdict.GOAL, 108, 0.45, earlier=[inside])
    assert d.t_s == 0.421 and d.extra["crossing_observed"] is False


def test_a_goal_on_a_segment_just_split_off_inside_fits_the_one_that_crossed(monkeypatch):
    # A ball stopped by the keeper just behind the line: the tracker saw no break at the
    # hands, the split is found when the goal is (the segment cut in two there), and the
    # goal rests on the part after the contact, which began inside. The part before it,
    # which crossed the line, has no fit yet: it is fitted then, and its crossing reported.
    from vision._calibration import Calibration, GoalSpec
    from vision._decision import Verdict
    from vision._judge import Judge, _TrackState
    from vision._track import Observation, Segment, Track
    from vision._video import Frame

    R = GOAL.ball_radius_m
    judge = Judge(Calibration(_cams(), GoalSpec("football", 7.32, 2.44, 0.12), R))
    track = Track(1)
    for k in range(10):
        track.observations.append(Observation(k * 0.01, k, {}, {}, None, 0 if k < 6 else 1))
    track.segments = [Segment(0, 0, 5, closed=True), Segment(1, 6, 9)]
    crossed = _segment_fit(segment=0, observed_s=(0.0, 0.05), margin_m=0.02,
                           crossing_t_s=0.04, crossing_m=np.array([-2.7, R, R]),
                           crossing_sigma_m=(0.004, 0.002))
    inside = _segment_fit(segment=1, observed_s=(0.06, 0.09), margin_m=0.03,
                          crossing_t_s=0.06, crossing_m=np.array([-2.75, 0.13, 0.09]),
                          crossing_sigma_m=(0.01, 0.008))
    fitted = []

    def fit(track, segment, closed, end_knot=None):
        fitted.append(segment)
        judge.states[track.id].fits[segment] = crossed
        return crossed

    monkeypatch.setattr(judge, "_fit", fit)
    state = judge.states.setdefault(1, _TrackState(seen_outside=True))
    state.fits[1] = inside
    frame = Frame(0, 9, 0.09, np.zeros((2, 2), np.uint8), None, None, 0.0)
    (d,) = judge._emit_goal(track, state, inside, frame)
    assert fitted == [0] and d.verdict is Verdict.GOAL
    assert (d.t_s, d.extra["crossing_segment"]) == (0.04, 0)
    assert d.margin_m == 0.03  # the certain margin is still the later segment's


def test_a_goal_needs_its_path_seen_entering_through_the_mouth(monkeypatch):
    # A segment whose fit puts it wholly behind the line from its first observation (the
    # ball after the keeper's hands, or a round object carried behind the line): a goal on it
    # needs the track seen crossing into the mouth, on the segment before or at the contact
    # between them. (Stub fits: what is tested is the judge's use of the points.)
    from vision._calibration import Calibration, GoalSpec
    from vision._decision import Verdict
    from vision._judge import UNSEEN_ENTRY, Judge, _TrackState
    from vision._reconstruct import Point3
    from vision._track import Observation, Segment, Track
    from vision._video import Frame

    R = GOAL.ball_radius_m
    cov = np.eye(3) * 0.004**2

    def judged(before, after, cameras=(0, 1), crossing_sigma_m=(0.01, 0.01)):
        # ``before``, ``after``: (t, x, y, z) rows of the two segments' points, seen by
        # ``cameras``; the later segment's fit states its crossing to ``crossing_sigma_m``.
        judge = Judge(Calibration(_cams(), GoalSpec("football", 7.32, 2.44, 0.12), R))
        monkeypatch.setattr(judge, "_fit", lambda *a, **k: None)
        track = Track(1)
        for k, (t, *p) in enumerate(list(before) + list(after)):
            track.observations.append(Observation(t, k, {}, {}, Point3(t, np.array(p), cov,
                                                                        cameras),
                                                  int(k >= len(before))))
        n = len(before)
        track.segments = [Segment(0, 0, n - 1, closed=True),
                          Segment(1, n, len(track.observations) - 1)]
        first = after[0]
        inside = _segment_fit(segment=1, observed_s=(first[0], after[-1][0]), margin_m=0.05,
                              margin_sigma_m=0.005, crossing_t_s=first[0],
                              crossing_m=np.array(first[1:]),
                              crossing_sigma_m=crossing_sigma_m)
        state = judge.states.setdefault(1, _TrackState(seen_outside=True, relevant=True,
                                                       deepest_raw=(0.05, 0.005, 0.5, 5)))
        state.fits[1] = inside
        frame = Frame(0, len(track.observations), after[-1][0], np.zeros((2, 2), np.uint8),
                      None, None, 0.0)
        early = judge._emit_goal(track, state, inside, frame)
        return early, judge._finalise(track, state, frame)

    def rows(t0, p0, v, n):
        return [(t0 + i / 240, *(np.asarray(p0) + np.asarray(v) * (i / 240))) for i in range(n)]

    # Rolling over the line at 3 m/s into the keeper's hands at y = 0.09 (the whole ball not
    # yet over), pushed on to rest 5 cm behind it: the crossing is at the contact.
    before = rows(0.0, (2.68, 0.09 - 3.0 * 30 / 240, R), (0.0, 3.0, 0.0), 31)
    after = rows(31 / 240, (2.68, 0.10, R), (0.0, 1.5, 0.0), 20)
    (goal,), _ = judged(before, after)
    assert goal.verdict is Verdict.GOAL and goal.extra["crossing_at_contact"] == [0, 1]
    assert goal.x_m == pytest.approx(2.68) and goal.z_m == pytest.approx(R)
    assert goal.extra["crossing_sigma_m"] == [0.01, 0.01]
    # The later part's fit says where its path began to 1 mm, but the ball crossed between
    # the two points either side of the line, each known to 4 mm: the crossing's error is
    # theirs, interpolated (about 3 mm), not the fit's.
    (goal,), _ = judged(before, after, crossing_sigma_m=(0.001, 0.001))
    assert all(0.0025 < s < 0.004 for s in goal.extra["crossing_sigma_m"])
    # The same seen by one camera along the line: its points lie where the track's
    # prediction put them along its rays, and the later part's fit, from the ball's size,
    # places it to 1.9 m across the posts (a 60 fps clip's shot, benchmarks/README.md): it
    # may have gone round the post.
    early, (last,) = judged(before, after, cameras=(0,), crossing_sigma_m=(1.9, 0.8))
    assert early == [] and last.verdict is Verdict.UNCERTAIN and last.reason == UNSEEN_ENTRY
    # (Placed to 5 cm by the same fit, it is the goal it was.)
    (goal,), _ = judged(before, after, cameras=(0,), crossing_sigma_m=(0.05, 0.02))
    assert goal.verdict is Verdict.GOAL and goal.extra["crossing_at_contact"] == [0, 1]
    # The same beside the post (x = 3.8 m: round the frame, into the side netting): none.
    shift = np.array([0.0, 1.12, 0.0, 0.0])
    early, (last,) = judged([tuple(np.add(p, shift)) for p in before],
                            [tuple(np.add(p, shift)) for p in after])
    assert early == [] and last.verdict is Verdict.UNCERTAIN and last.reason == UNSEEN_ENTRY
    # A wrong pairing far out at 10 m/s, then a round object carried at 3.7 m/s behind the
    # line, 1.2 m up: they cannot be one ball (5.5 m in 0.1 s), so nothing entered the goal.
    early, (last,) = judged(rows(0.0, (-2.5, -5.0, 1.27), (0.0, 10.0, 0.0), 3),
                            rows(0.1, (-2.67, 0.64, 1.22), (3.7, 0.0, 0.0), 40))
    assert early == [] and last.verdict is Verdict.UNCERTAIN and last.reason == UNSEEN_ENTRY
    # The same jump inside the earlier segment (the object behind the line followed on in
    # it): the two points either side of the line are 5.6 m apart, no crossing seen.
    carried = rows(0.1, (-2.67, 0.64, 1.22), (3.7, 0.0, 0.0), 43)
    early, (last,) = judged(rows(0.0, (-2.5, -5.0, 1.27), (0.0, 10.0, 0.0), 3) + carried[:3],
                            carried[3:])
    assert early == [] and last.verdict is Verdict.UNCERTAIN and last.reason == UNSEEN_ENTRY


def test_no_goal_where_the_crossing_may_have_been_round_the_post(monkeypatch):
    # Deep in the goal, its crossing fitted from one camera along the line: 0.77 m from the
    # middle, but 2.3 m uncertain across the posts (the camera's depth): the ball may have
    # gone round the post into the side netting. No goal now, uncertain at the play's end.
    # The same crossing known to 5 mm is a goal, next to the post too.
    from vision._calibration import Calibration, GoalSpec
    from vision._decision import Verdict
    from vision._judge import MOUTH_DOUBT, Judge, _TrackState
    from vision._track import Track
    from vision._video import Frame

    R = GOAL.ball_radius_m
    judge = Judge(Calibration(_cams(), GoalSpec("football", 7.32, 2.44, 0.12), R))
    monkeypatch.setattr(judge, "_decides", lambda *a: True)
    frame = Frame(0, 9, 0.5, np.zeros((2, 2), np.uint8), None, None, 0.0)
    inner = GOAL.outer_half_width_m - R

    def judged(x_m, sigma_m):
        fit = _segment_fit(observed_s=(0.2, 0.5), margin_m=0.89, margin_sigma_m=0.02,
                           crossing_t_s=0.36, crossing_m=np.array([x_m, R, 0.56]),
                           crossing_sigma_m=sigma_m)
        state = _TrackState(seen_outside=True, relevant=True,
                            deepest_raw=(0.89, 0.02, 0.4, 5))
        state.fits[0] = fit
        judge.states[1] = state
        return judge._emit_goal(Track(1), state, fit, frame), state

    early, state = judged(0.77, (2.27, 0.7))
    assert early == []
    (last,) = judge._finalise(Track(1), state, frame)
    assert last.verdict is Verdict.UNCERTAIN and last.reason == MOUTH_DOUBT
    for x in (0.77, inner - 0.02):
        (goal,), _ = judged(x, (0.005, 0.005))
        assert goal.verdict is Verdict.GOAL
    assert judged(inner - 0.01, (0.005, 0.005))[0] == []


def test_a_path_into_the_goal_box_from_above_is_no_crossing_of_the_line():
    from vision._crossing import entry_face
    from vision._decision import started_inside

    # Just before the line between the posts the box is entered through the goal mouth; above
    # the bar's top, beside the post or behind the net, through its other faces.
    r, top = GOAL.ball_radius_m, GOAL.top_m - GOAL.ball_radius_m
    assert entry_face(GOAL, (0.5, r - 0.01, 1.0)) == (1, 0)
    assert entry_face(GOAL, (0.5, 1.0, top + 0.01)) == (2, 1)
    assert entry_face(GOAL, (-GOAL.outer_half_width_m, 1.0, 1.0)) == (0, 0)
    assert entry_face(GOAL, (0.5, GOAL.depth_m, 1.0)) == (1, 1)
    # A ball behind the line coming down from the roof net (after a contact in the goal):
    # its fitted path enters the box through its top, after the first observation. The
    # whole ball was behind the line all along; that is no crossing of it.
    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    times = np.arange(0.0, 0.12, 1 / FPS)

    def fitted(y0):
        path = build_path("football", GOAL, y0, duration_s=0.2)
        obs = _observe(path, cams, times, 0.4, np.random.default_rng(4), fitter.max_obs)
        r_fit = fit_segment(fitter.air, initial_theta(False, y0[:3], y0[3:6]), AERO,
                            CameraStack.from_cameras(cams), obs)
        r_fit = type(r_fit)(*(np.asarray(v) for v in r_fit))
        return path, assess(r_fit, GOAL, 1, 0, False, 0.0, 0.0, times[-1], times[-1],
                            np.full(2 * len(times), 0.4))

    path, fit = fitted(np.array([1.9, 1.6, top + 0.08, -0.5, -1.0, -2.5, 0.0, 0.0, 0.0]))
    assert not path.contacts
    assert fit.crossing_t_s is not None and fit.crossing_t_s > times[0] + 0.01
    assert fit.margin_m > 0.0 and not fit.through_mouth and started_inside(fit)
    # The same fit of a ball coming over the line in front of it is a crossing.
    _, fit = fitted(np.array([0.5, -0.6, 1.0, 0.0, 12.0, 0.0, 0.0, 0.0, 0.0]))
    assert fit.crossing_t_s is not None and fit.through_mouth and not started_inside(fit)


def test_segments_join_only_where_one_ball_could_have_moved():
    from vision._judge import segments_join
    from vision._reconstruct import Point3

    def points(t0, p0, v, n, cov):
        return [Point3(t0 + i / 240, np.asarray(p0) + np.asarray(v) * (i / 240), cov, (0, 1))
                for i in range(n)]

    tight = np.eye(3) * 0.003**2
    r = GOAL.ball_radius_m
    # A bounce off the keeper: the ball turns round where it was (position continuous).
    before = points(0.0, (0.0, -1.0, 1.0), (0.0, 20.0, 0.0), 8, tight)
    end = before[-1].position_m + np.array([0.0, 20.0 / 240, 0.0])
    after = points(8 / 240, end, (0.0, -10.0, 2.0), 8, tight)
    assert segments_join(before, after, r)
    # The "ball" after a 17 ms gap is a metre to the side: at 20 m/s it could have moved
    # 33 cm. Another object.
    after = points(4 / 240 + 7 / 240, end + np.array([1.0, 0.0, 0.0]), (0.0, 20.0, 0.0), 8,
                   tight)
    assert not segments_join(before, after, r)
    # The same jump along a lone camera's ray (its depth known to a metre there): it may be
    # the ball, placed wrongly along the ray.
    ray = np.diag([1.0, 0.003**2, 0.003**2])
    after = points(4 / 240 + 7 / 240, end + np.array([1.0, 0.0, 0.0]), (0.0, 20.0, 0.0), 8,
                   ray)
    assert segments_join(before, after, r)


def test_contact_knot_back_is_the_next_segment_followed_back_to_the_gap():
    from vision._crossing import contact_knot_back

    # The ball at rest against the keeper's hands from 0.71 s; the segment before was last
    # seen at 0.70 s rolling at 3 m/s.
    after = _segment_fit(segment=2, observed_s=(0.71, 0.9), path_m=np.array([[1.8, 0.09, 0.11]]),
                         start_v_mps=np.zeros(3), start_cov_m2=np.eye(3) * 0.002**2)
    t, p, cov = contact_knot_back(after, 0.70, np.array([0.0, 3.0, 0.0]))
    assert t == pytest.approx(0.705)
    np.testing.assert_allclose(p, [1.8, 0.09, 0.11])
    # Where in the gap the contact was is unknown: the speed lost times half the gap.
    assert np.sqrt(cov[1, 1]) == pytest.approx(np.hypot(0.002, 3.0 * 0.005))
    assert contact_knot_back(_segment_fit(margin_sigma_m=np.inf, path_m=np.zeros((1, 3)),
                                          start_v_mps=np.zeros(3), start_cov_m2=np.eye(3)),
                             0.05, np.zeros(3)) is None


def test_contacts_after_the_goal_end_segments_of_the_written_track():
    # A ball that bounces behind the line after the goal was given, then stops in the net:
    # the tracker saw no break at either (its local fit bent across them), and nothing is left
    # to decide. The written track (`kickopt judge --track`, the input of `kickopt fit`) is
    # still cut at both contacts (the later, larger one found first: the part before it is
    # searched again), within a sample; the same flight without contacts stays one segment.
    from vision._calibration import Calibration, GoalSpec
    from vision._decision import Decision, Verdict
    from vision._judge import Judge, _TrackState
    from vision._reconstruct import Point3
    from vision._track import Observation, Track

    R = GOAL.ball_radius_m
    g = 9.80665
    dt, n, bounce, net = 1.0 / 240.0, 60, 24, 44  # the contacts between samples k-1 and k
    t_b, t_n = (bounce - 0.5) * dt, (net - 0.5) * dt
    z0 = R + 0.15
    v0 = np.array([1.0, 20.0, (R - z0 + 0.5 * g * t_b**2) / t_b])  # reaches the ground at t_b
    p_b = np.array([0.5, -2.0, z0]) + v0 * t_b + np.array([0.0, 0.0, -0.5 * g * t_b**2])
    v_b = np.array([0.8, 16.0, 2.0])  # off the ground: slower, upwards
    p_n = p_b + v_b * (t_n - t_b) + np.array([0.0, 0.0, -0.5 * g * (t_n - t_b)**2])
    v_n = np.array([0.1, -1.0, 0.0])  # the net stops it

    def position(t, contacts=True):
        if t < t_b or not contacts:
            return np.array([0.5, -2.0, z0]) + v0 * t + np.array([0.0, 0.0, -0.5 * g * t * t])
        if t < t_n:
            return p_b + v_b * (t - t_b) + np.array([0.0, 0.0, -0.5 * g * (t - t_b)**2])
        return p_n + v_n * (t - t_n) + np.array([0.0, 0.0, -0.5 * g * (t - t_n)**2])

    rng = np.random.default_rng(3)
    sigma = 0.005
    cov = sigma**2 * np.eye(3)

    def written_segments(contacts):
        judge = Judge(Calibration(_cams(), GoalSpec("football", 7.32, 2.44, 0.12), R))
        track = Track(1, confirmed=True)
        for k in range(n):
            t = k * dt
            p = position(t, contacts) + rng.normal(0.0, sigma, 3)
            track.append(Observation(t, k, {}, {}, Point3(t, p, cov, (0, 1))))
        judge.tracker.history = [track]
        state = judge.states.setdefault(1, _TrackState(seen_outside=True, relevant=True))
        state.goal = Decision(Verdict.GOAL, 0.05, 12, 0.05, 0.5, 0.3, 0.05, 0.003, 1)
        assert judge.finish() == []
        rows = judge.track_rows()
        starts = [k for k in range(n) if k == 0 or rows[k][5] != rows[k - 1][5]]
        assert [s.first for s in track.segments] == starts
        return starts

    starts = written_segments(True)
    assert len(starts) == 3 and starts[0] == 0
    assert abs(starts[1] - bounce) <= 1 and abs(starts[2] - net) <= 1
    assert written_segments(False) == [0]


def test_crossing_along_moves_the_crossing_as_a_shifted_line_does():
    from vision._crossing import crossing_along

    # A straight path p0 + v t crossing the plane y = r; shifted by d, it crosses where the
    # closed form puts it (t = (r - p0_y - d_y) / v_y), for a ball falling while it creeps
    # over the line and one moving almost along it.
    r = GOAL.ball_radius_m
    rng = np.random.default_rng(11)
    for v in (np.array([0.5, 3.0, -15.0]), np.array([-18.0, 3.0, 0.0])):
        p0 = np.array([0.2, -0.3, 1.5])
        cross = p0 + v * (r - p0[1]) / v[1]
        along = crossing_along(v, np.array([0.0, 1.0, 0.0]))
        for _ in range(3):
            d = rng.normal(0.0, 0.01, 3)
            moved = p0 + d + v * (r - p0[1] - d[1]) / v[1]
            np.testing.assert_allclose(along @ d, moved - cross, atol=1e-12)
        # 1 mm across the line is 5-6 mm of the crossing along the motion.
        assert np.linalg.norm(along @ np.array([0.0, 1e-3, 0.0])) > 5e-3


def _bar_drop():
    # A ball come off the bar's underside: falling at 15 m/s, creeping over the line at
    # 3 m/s (the plan's bar clips: benchmarks/README.md, Round 10).
    y0 = np.array([0.4, -0.04, 2.2, 0.6, 3.0, -15.0, 0.0, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=0.12)
    truth = law10_truth(path, GOAL)
    assert truth.goal and truth.crossing_t_s < 0.1
    return path, truth


def test_bias_covariance_is_what_constant_camera_offsets_do_to_the_fit():
    from vision._fit import CENTRE_BIAS_RADII

    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    stack = CameraStack.from_cameras(cams)
    path, _ = _bar_drop()
    times = np.arange(0.0, 0.11, 1 / FPS)
    p0, v0 = path.state_at(times[0])
    theta0 = initial_theta(False, p0, v0)
    clean = _observe(path, cams, times, 0.0, np.random.default_rng(0), fitter.max_obs)
    clean = clean._replace(sigma_px=np.where(np.asarray(clean.mask), 0.5, 1.0))
    base = fit_segment(fitter.air, theta0, AERO, stack, clean)
    base = type(base)(*(np.asarray(v) for v in base))
    # Independent of the propagation: refit with each camera's centres moved by
    # CENTRE_BIAS_RADII of their radius along one axis (finite differences of the whole fit).
    cov = np.zeros((9, 9))
    for k in range(len(cams)):
        for a in range(2):
            uv = np.asarray(clean.uv_px).copy()
            mine = np.asarray(clean.camera) == k
            uv[mine, a] += CENTRE_BIAS_RADII * np.asarray(clean.radius_px)[mine]
            moved = fit_segment(fitter.air, base.theta, AERO, stack, clean._replace(uv_px=uv))
            d = np.asarray(moved.theta) - base.theta
            cov += np.outer(d, d)
    sd_fd, sd = np.sqrt(np.diag(cov))[:6], np.sqrt(np.diag(base.bias_covariance))[:6]
    np.testing.assert_allclose(sd, sd_fd, rtol=0.05, atol=2e-5)
    assert sd[:3].max() > 1e-3  # millimetres of position from a fraction of a pixel


def test_the_crossing_sigma_covers_a_camera_bias_off_the_bar():
    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    path, truth = _bar_drop()
    times = np.arange(0.0, 0.11, 1 / FPS)
    rng = np.random.default_rng(7)
    obs = _observe(path, cams, times, 0.3, rng, fitter.max_obs)
    # Each camera's centres off by a tenth of the ball's radius the same way in every frame
    # (shading's pull towards the lit side: up to 0.13 radii measured on rendered clips).
    uv = np.asarray(obs.uv_px).copy()
    cam = np.asarray(obs.camera)
    rad = np.asarray(obs.radius_px)
    uv[cam == 0] += 0.07 * rad[cam == 0, None] * np.array([1.0, -1.0])
    uv[cam == 1] += 0.07 * rad[cam == 1, None] * np.array([-1.0, -1.0])
    obs = obs._replace(uv_px=uv)
    p0, v0 = path.state_at(times[0])
    r = _fit(fitter.air, initial_theta(False, p0, v0), cams, obs)
    fit = _assess_window(r, False, times, 0.3)
    err = np.array(fit.crossing_m) - np.array(truth.crossing_m)
    # The bias moves the crossing by centimetres down the fall ...
    assert abs(err[2]) > 0.01
    # ... and the stated errors say so (the fit's scatter alone: a few millimetres).
    assert abs(err[0]) < 3 * fit.crossing_sigma_m[0] and abs(err[2]) < 3 * fit.crossing_sigma_m[1]


def test_the_margin_sigma_holds_each_camera_bias_as_refits_move_it():
    # Each camera's centre bias (the same in every frame) moves the margin as it moves the
    # crossing: its share of the margin's stated variance is what refits with every camera's
    # centres moved by CENTRE_BIAS_RADII of their radius do to the margin (finite
    # differences of the whole fit and of the deepest point's search).
    from vision._fit import CENTRE_BIAS_RADII

    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    path, _ = _bar_drop()
    times = np.arange(0.0, 0.11, 1 / FPS)
    clean = _observe(path, cams, times, 0.0, np.random.default_rng(0), fitter.max_obs)
    clean = clean._replace(sigma_px=np.where(np.asarray(clean.mask), 0.5, 1.0))
    p0, v0 = path.state_at(times[0])
    base = _fit(fitter.air, initial_theta(False, p0, v0), cams, clean)
    fit = _assess_window(base, False, times, 0.5)
    scatter = _assess_window(base._replace(bias_covariance=0.0 * base.bias_covariance), False,
                             times, 0.5)
    var_fd = 0.0
    for k in range(len(cams)):
        for a in range(2):
            uv = np.asarray(clean.uv_px).copy()
            mine = np.asarray(clean.camera) == k
            uv[mine, a] += CENTRE_BIAS_RADII * np.asarray(clean.radius_px)[mine]
            moved = _fit(fitter.air, base.theta, cams, clean._replace(uv_px=uv))
            var_fd += (_assess_window(moved, False, times, 0.5).margin_m - fit.margin_m) ** 2
    stated = np.sqrt(fit.margin_sigma_m**2 - scatter.margin_sigma_m**2)
    assert np.sqrt(var_fd) > 1e-3  # millimetres of margin from a fraction of a pixel
    np.testing.assert_allclose(stated, np.sqrt(var_fd), rtol=0.1)


def test_one_camera_fits_a_ball_at_rest_whose_blob_reads_large_on_the_ground():
    # A ball stopped 1 cm over the line, seen by one camera only (the other blocked), whose
    # blob reads 1.3 times the ball (merged with a keeper's glove, say): its size puts it
    # 1.5 m up the ray, in the air. The ray meets the ground within the size's range, so
    # the roll is tried too, and it explains a ball that does not move: it lies on the
    # ground where that ray meets it, 1 cm over the line.
    from types import SimpleNamespace

    from vision import Blob
    from vision._reconstruct import point_from_size
    from vision._track import Observation

    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    ball = np.array([0.5, 0.0, 0.11])
    ball[1] += 0.01 - float(GOAL.box_depth_m(ball))
    cam = cams[1]
    depth = ball @ cam.R[2] + cam.tvec[2]
    rng = np.random.default_rng(3)
    window = []
    for i in range(30):
        t = i / FPS
        u, v = project(cam, ball[None])[0] + rng.normal(0.0, 0.02, 2)
        blob = Blob(u, v, 1.3 * cam.focal_px * 0.11 / depth, 0.0, 0.0, 380.0, 1.0, 90.0,
                    False, False, 0.5)
        point = point_from_size(cam, 1, blob, 0.11, t)
        window.append(Observation(t, i, {1: blob}, {1: t}, point))
    assert np.median([o.point.position_m[2] for o in window]) > 0.11 + 0.3
    track = SimpleNamespace(id=1, segment_points=lambda k: window)
    fit = fitter.fit(track, 0, closed=False)
    assert fit.rolling and fit.at_rest and np.isfinite(fit.margin_sigma_m)
    assert abs(fit.margin_m - 0.01) < 0.005
    assert abs(fit.margin_m - 0.01) < 3 * fit.margin_sigma_m


def _partly_seen_clearance(part_bias_share=None, monkeypatch=None):
    # A ball rolling over the line, cleared 6 cm past it (the contact ends the segment): the
    # camera along the line loses it 0.4 m short (a dim ball over the white line), and the
    # oblique one sees a part of it, 0.6 of its radius, its centre 0.3 radii off towards the
    # field in every frame (the stress-240 clearance: benchmarks/README.md).
    from types import SimpleNamespace

    import vision._fit as fit_module
    from vision import Blob
    from vision._reconstruct import Point3
    from vision._track import Observation

    if part_bias_share is not None:
        monkeypatch.setattr(fit_module, "PART_BIAS_SHARE", part_bias_share)
    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    model = RollingBall(rolling_resistance=0.1)
    from kickopt._integrate import RK4

    y0 = np.array([0.2, -1.4, 0.11, 0.0, 3.0, 0.0, -3.0 / 0.11, 0.0, 0.0])
    _, ys, _ = integrate_samples(model, y0, -1e9, RK4(step_s=1e-3, t_max_s=1.0))
    ys = np.vstack([y0, np.asarray(ys)])
    ts = np.arange(len(ys)) * 1e-3
    t_clear = float(np.interp(0.11 + 0.06, ys[:, 1], ts))
    rng = np.random.default_rng(11)
    window = []
    for i, t in enumerate(np.arange(t_clear - 0.3, t_clear, 1 / FPS)):
        p = np.array([np.interp(t, ts, ys[:, j]) for j in range(3)])
        blobs = {}
        for k, cam in enumerate(cams):
            if k == 0 and p[1] > -0.4:
                continue
            r = cam.focal_px * 0.11 / float(p @ cam.R[2] + cam.tvec[2])
            uv = project(cam, p[None])[0] + rng.normal(0.0, 0.3, 2)
            part = 1.0
            if k == 1:
                toward = project(cam, (p - [0.0, 0.1, 0.0])[None])[0] - project(cam, p[None])[0]
                uv = uv + 0.3 * r * toward / np.linalg.norm(toward)
                part = 0.6
            blobs[k] = Blob(uv[0], uv[1], part * r, 0.0, 0.0, np.pi * (part * r) ** 2, 1.0,
                            60.0, False, False, 0.6 if k == 0 else 1.5, edge_fit=True)
        point = Point3(t, p, np.eye(3) * 1e-4, tuple(blobs))
        window.append(Observation(t, i, blobs, {k: t for k in blobs}, point))
    track = SimpleNamespace(id=1, segment_points=lambda k: window)
    return fitter.fit(track, 0, closed=True)


def test_a_part_of_the_ball_seen_the_same_way_in_every_frame_widens_the_margin(monkeypatch):
    # Its centre's bias (the same in every frame: no number of frames averages it out) is a
    # share of the part it misses; without that share the stated margin does not hold.
    fit = _partly_seen_clearance()
    err = fit.margin_m - 0.06
    assert err < -0.02  # centimetres short: the oblique camera's depth is its centre
    assert abs(err) < 3.0 * fit.margin_sigma_m
    shading_only = _partly_seen_clearance(0.0, monkeypatch)
    assert shading_only.margin_m == pytest.approx(fit.margin_m, abs=1e-6)
    assert abs(err) > 3.0 * shading_only.margin_sigma_m


def test_a_closed_segment_followed_to_its_contact_stops_at_the_ground():
    # A ball dropping at 15 m/s behind the line, its segment closed by the bounce: its last
    # observation a millisecond before the ground, the path followed half a frame on (to the
    # contact) would run 30 mm into the ground at 120 frames/s, and a path through the ground
    # decides nothing. Followed to where it meets the ground, it is the ball's.
    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    y0 = np.array([0.4, 0.05, 1.5, 0.6, 3.0, -15.0, 0.0, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=0.12)
    t_ground = float(path.t_s[np.argmax(path.position_m[:, 2] <= GOAL.ball_radius_m + 1e-4)])
    times = (t_ground - 0.001) - np.arange(0.0, t_ground - 0.002, 1 / FPS)[::-1]
    obs = _observe(path, cams, times, 0.3, np.random.default_rng(2), fitter.max_obs)
    p0, v0 = path.state_at(times[0])
    r = _fit(fitter.air, initial_theta(False, p0, v0), cams, obs)
    span = times[-1] - times[0]
    fit = assess(r, GOAL, 1, 0, False, times[0], 0.0, span + 0.5 / FPS, span,
                 np.full(2 * len(times), 0.3))
    # (The margin to the bounce: the deepest the centre got before it.)
    before = path.t_s <= t_ground
    deepest = float(np.max(GOAL.box_depth_m(path.position_m[before])))
    assert np.isfinite(fit.margin_sigma_m)
    assert abs(fit.margin_m - deepest) < 4 * fit.margin_sigma_m + 0.002


def _lone_flight_window(radius_factor, n_frames):
    # A shot into the top of the goal seen by the oblique camera alone (the other's view of
    # the ball lost), every blob ``radius_factor`` of the ball's size (shading, blur and
    # compression shrink it alike in every frame) with 3 % scatter: the tracker's points at
    # the depths those sizes give. Ends ``n_frames`` frames after the whole ball crossed.
    from types import SimpleNamespace

    from vision import Blob
    from vision._reconstruct import point_from_size
    from vision._track import Observation

    cams = _cams()
    cam = cams[1]
    y0 = np.array([-1.0, -9.0, 1.2, -1.0, 15.0, 3.5, 0.0, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=1.0)
    truth = law10_truth(path, GOAL)
    assert truth.goal and truth.crossing_m[2] > 1.0
    times = truth.crossing_t_s + np.arange(-60, n_frames) / 240.0
    rng = np.random.default_rng(5)
    window = []
    for i, t in enumerate(times):
        p = path.position_at(np.array([t]))
        u, v = project(cam, p)[0] + rng.normal(0.0, 0.3, 2)
        r = radius_factor * cam.focal_px * 0.11 / float(p[0] @ cam.R[2] + cam.tvec[2])
        blob = Blob(u, v, r * (1 + rng.normal(0.0, 0.03)), 0.0, 0.0, 380.0, 1.0, 90.0,
                    False, False, 0.3)
        window.append(Observation(t, i, {1: blob}, {1: t}, point_from_size(cam, 1, blob,
                                                                           0.11, t)))
    return SimpleNamespace(id=1, segment_points=lambda k: window), truth, cams


def test_a_lone_cameras_flight_is_scaled_by_gravity_not_by_a_shrunken_blob():
    # Every blob 0.8 of the ball: the sizes put the flight 1.25 times as far up the rays,
    # where it skims the ground. The common factor of the sizes is the fit's to find, so
    # gravity's curvature scales the path: the crossing where the ball crossed, in the
    # air, not a roll along the ground 2 m away (an MPEG-4 clip's shot, benchmarks/README.md).
    track, truth, cams = _lone_flight_window(0.8, 12)
    assert np.median([o.point.position_m[2] for o in track.segment_points(0)]) < 0.5
    fit = SegmentFitter(cams, GOAL, "football").fit(track, 0, closed=False)
    assert not fit.rolling
    error = np.asarray(fit.crossing_m)[[0, 2]] - np.asarray(truth.crossing_m)[[0, 2]]
    assert np.all(np.abs(error) < 3 * np.asarray(fit.crossing_sigma_m))
    # (Gravity's scale is known to a few per cent, a vertical Magnus force held only by its
    # prior: 0.8 m at 12 m here; the roll put the crossing 3 m off.)
    assert np.hypot(*error) < 1.0


def test_a_lone_cameras_short_window_does_not_rule_out_the_air():
    # The same shot seen over 6 frames about its crossing (25 ms): gravity moves it less than
    # a pixel, so the images cannot tell the roll its sizes suggest from the flight it is; a
    # roll is then no ball known to be on the ground, and its margin's error holds the
    # depth's scale.
    # (The roll explains the images to 0.3 px, its ball 0.38 m short of the line: main said
    # so to 1 cm, of a ball 0.19 m past it.)
    track, truth, cams = _lone_flight_window(0.8, 3)
    window = track.segment_points(0)[-6:]
    track.segment_points = lambda k: window
    fit = SegmentFitter(cams, GOAL, "football").fit(track, 0, closed=False)
    assert fit.margin_m + 3 * fit.margin_sigma_m > 0.0


def test_a_segment_whose_latest_window_fails_is_fitted_where_it_passed_the_goal():
    # A wide shot 0.3 m outside the post flies on behind the goal and bounces there, three
    # frames before the track's segment ends (too few to split off). The segment's fit is of
    # its latest 0.3 s, which holds the bounce: no path explains it, and the ball's pass by
    # the goal, 0.4 s earlier, is not in it. Where it came nearest the goal is one camera's
    # point (the other lost the ball there: its depth is 0.39 m uncertain), so without a fit
    # there the play was uncertain (the stand rig's wide shot, benchmarks/README.md). The
    # window about that pass is fitted instead: no goal, its margin where the ball passed.
    from vision import Blob
    from vision._calibration import Calibration, GoalSpec
    from vision._decision import Verdict
    from vision._judge import Judge, _TrackState
    from vision._reconstruct import triangulate_blobs
    from vision._track import Observation, Segment, Track

    cams = _cams()
    R = GOAL.ball_radius_m
    judge = Judge(Calibration(cams, GoalSpec("football", 7.32, 2.44, 0.12), R))
    y0 = np.array([-4.1, -5.0, 0.9, 0.0, 16.0, 3.0, 0.0, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=1.0)
    truth = law10_truth(path, GOAL)
    t_bounce = min(t for t, surface in path.contacts if surface == "ground")
    assert not truth.goal and -0.5 < truth.margin_m < -0.3
    times = np.arange(0.0, t_bounce + 3.5 / FPS, 1.0 / FPS)
    rng = np.random.default_rng(3)
    track = Track(1)
    for i, t in enumerate(times):
        p = path.position_at(np.array([t]))
        blobs = {}
        for k, cam in enumerate(cams):
            u, v = project(cam, p)[0] + rng.normal(0.0, 0.3, 2)
            r = cam.focal_px * R / float(p[0] @ cam.R[2] + cam.tvec[2])
            blobs[k] = Blob(u, v, r, 0.0, 0.0, 3.1 * r * r, 1.0, 90.0, False, False, 0.3)
        point = triangulate_blobs(cams, blobs, t)
        track.observations.append(Observation(t, i, blobs, {0: t, 1: t}, point, 0))
    track.segments = [Segment(0, 0, len(times) - 1, closed=True)]
    state = judge.states.setdefault(1, _TrackState(seen_outside=True, relevant=True))
    depth = GOAL.box_depth_m(path.position_at(times))
    i_near = int(np.argmax(depth))
    state.deepest_raw = (float(depth[i_near]), 0.39, float(times[i_near]), i_near)
    state.deepest_point = path.position_at(times[i_near:i_near + 1])[0]
    latest = judge._fit(track, 0, closed=True)
    assert not np.isfinite(latest.margin_sigma_m)
    (d,) = judge._finalise(track, state, None)
    assert d.verdict is Verdict.NO_GOAL and np.isfinite(d.uncertainty_m)
    assert abs(d.margin_m - truth.margin_m) < 3 * d.uncertainty_m + 0.002


def _plain_levenberg_marquardt(self, theta0, aero, cams, obs, count_rejected=False):
    # The fit's Levenberg-Marquardt written as one step an iteration, every iteration
    # differentiating at its theta (a rejected step's too): what `TrackFitter` computes.
    import jax
    import jax.numpy as jnp

    from vision._fit import HUBER_DELTA

    def evaluate(th):
        res, grid, rate = self._residuals_and_grid(th, aero, cams, obs)
        stacked = jnp.concatenate([res.ravel(), self._knot(grid, rate, obs),
                                   self._prior(th, obs)])
        return (stacked, grid), (stacked, res, grid, rate)

    def robust_cost(r):
        a = jnp.abs(r)
        return jnp.sum(jnp.where(a <= HUBER_DELTA, 0.5 * r * r,
                                 HUBER_DELTA * (a - 0.5 * HUBER_DELTA)))

    def body(carry):
        theta, lam, it, progress, rejected, _ = carry
        (jac, j_grid), (r, res, grid, rate) = jax.jacfwd(evaluate, has_aux=True)(theta)
        a = jnp.abs(r)
        w = jnp.where(a <= HUBER_DELTA, 1.0, HUBER_DELTA / jnp.maximum(a, 1e-12))
        jw = jac * w[:, None]
        hess = jac.T @ jw
        grad = jw.T @ r
        damped = hess + lam * (jnp.diag(jnp.diag(hess)) + 1e-9 * jnp.eye(9))
        step = -jnp.linalg.solve(damped, grad)
        current = robust_cost(r)
        new_cost = robust_cost(evaluate(theta + step)[1][0])
        better = new_cost < current
        lam = jnp.where(better, lam * 0.3, lam * 5.0)
        progress = jnp.where(better, (current - new_cost) / jnp.maximum(new_cost, 1e-12), 1.0)
        progress = jnp.where(lam > 1e8, 0.0, progress)
        return (jnp.where(better, theta + step, theta), lam, it + 1, progress,
                rejected + jnp.where(better, 0, 1), (theta, jac, w, res, grid, rate, j_grid))

    m, n_grid = obs.mask.shape[0], self.num_steps + 1
    z = theta0.dtype
    blank = (theta0, jnp.zeros((3 * m + 15, 9), z), jnp.zeros((3 * m + 15,), z),
             jnp.zeros((m, 3), z), jnp.zeros((n_grid, 9), z), jnp.zeros((n_grid, 9), z),
             jnp.zeros((n_grid, 9, 9), z))
    init = (theta0, jnp.asarray(1e-3, z), jnp.asarray(0), jnp.asarray(1.0, z),
            jnp.asarray(0), blank)
    _, _, it, _, rejected, last = jax.lax.while_loop(
        lambda c: (c[2] < self.max_iterations) & (c[3] > 1e-7), body, init)
    return last, rejected if count_rejected else it


def test_rejected_steps_reuse_the_derivatives_and_the_fit_is_the_plain_one():
    # A ball at rest 2 cm over the line fitted in the air (the judge fits both models near
    # the ground): its spin is not seen, and the damped steps are rejected again and again
    # as the fit creeps along. The judge's loop differentiates only where a step was taken;
    # its fit must be the one-step-an-iteration loop's, iteration for iteration.
    from vision._fit import TrackFitter

    class Plain(TrackFitter):
        def _levenberg_marquardt(self, theta0, aero, cams, obs):
            return _plain_levenberg_marquardt(self, theta0, aero, cams, obs)

    class Rejections(TrackFitter):
        def _levenberg_marquardt(self, theta0, aero, cams, obs):
            return _plain_levenberg_marquardt(self, theta0, aero, cams, obs, True)

    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    ball = np.array([0.3, 0.0, 0.11])
    ball[1] += 0.02 - float(GOAL.box_depth_m(ball))
    times = np.arange(0.0, fitter.window_s, 1 / FPS)
    path = BallPath(times, np.tile(ball, (len(times), 1)), np.zeros((len(times), 3)),
                    np.zeros((len(times), 3)), np.zeros(len(times), int))
    obs = _observe(path, cams, times, 0.3, np.random.default_rng(11), fitter.max_obs)
    theta0 = initial_theta(False, ball + 0.01, (0.1, 0.05, 0.0))
    a = fitter.air
    kw = dict(rolling=a.rolling, step_s=a.step_s, num_steps=a.num_steps)
    judged, plain = _fit(a, theta0, cams, obs), _fit(Plain(**kw), theta0, cams, obs)
    assert int(_fit(Rejections(**kw), theta0, cams, obs).iterations) >= 5
    assert int(judged.iterations) == int(plain.iterations)
    for name in ("theta", "covariance", "chi2", "grid_state", "residuals", "bias_covariance"):
        np.testing.assert_allclose(getattr(judged, name), getattr(plain, name), rtol=1e-9,
                                   atol=1e-12, err_msg=name)


def test_a_lone_cameras_rest_after_a_roll_not_yet_fitted_is_placed_on_the_ground():
    # A ball rolls towards the line, seen by both cameras, and is stopped 10 cm short by the
    # keeper, whose body then hides it from camera 0. The roll was far from the goal, so it
    # has no fit yet when the rest (camera 1 alone) is fitted: its own points say it ended on
    # the ground, so the ball at rest lies where camera 1's ray meets the ground, not
    # anywhere up that ray as a ball just down from a flight (into the net) might.
    from vision import Blob
    from vision._calibration import Calibration, GoalSpec
    from vision._judge import Judge, _TrackState
    from vision._reconstruct import Point3
    from vision._track import Observation, Segment, Track

    R = GOAL.ball_radius_m
    cams = _cams()
    judge = Judge(Calibration(cams, GoalSpec("football", 7.32, 2.44, 0.12), R))
    rest = np.array([0.4, R - 0.1, R])  # the whole ball 10 cm short of the line's rear edge
    rng = np.random.default_rng(5)
    track = Track(1)
    n_roll, n_rest = 40, 40
    for i in range(n_roll + n_rest):
        t = i / FPS
        p = rest + np.array([0.0, min(t - n_roll / FPS, 0.0) * 2.0, 0.0])
        seen = (0, 1) if i < n_roll else (1,)
        blobs = {}
        for k in seen:
            cam = cams[k]
            # (A still ball's blob is steady to a few hundredths of a pixel.)
            u, v = project(cam, p[None])[0] + rng.normal(0.0, 0.3 if i < n_roll else 0.03, 2)
            r = cam.focal_px * R / float(p @ cam.R[2] + cam.tvec[2])
            blobs[k] = Blob(u, v, r, 0.0, 0.0, np.pi * r * r, 1.0, 90.0, False, False, 0.5)
        # Two cameras' points triangulated (a few mm); camera 1's alone at its prediction.
        point = Point3(t, p + rng.normal(0.0, 0.003, 3), np.eye(3) * 0.003**2, seen)
        track.observations.append(Observation(t, i, blobs, {k: t for k in seen}, point,
                                              0 if i < n_roll else 1))
    track.segments = [Segment(0, 0, n_roll - 1, closed=True),
                      Segment(1, n_roll, n_roll + n_rest - 1)]
    judge.states[1] = _TrackState(seen_outside=True)
    fit = judge._fit(track, 1, closed=False)
    assert fit.rolling and fit.at_rest
    # Up camera 1's ray by the size's 15 % the ball would be a metre off: on the ground, the
    # margin is one ray's meeting with it, within a few centimetres.
    assert fit.margin_sigma_m < 0.03
    assert abs(fit.margin_m + 0.1) < 3 * fit.margin_sigma_m


def test_a_segment_followed_far_past_the_goal_is_judged_on_the_window_nearest_it(monkeypatch):
    # A lob over the bar, followed on behind the goal by a camera behind the net: the
    # segment's fit is of its latest window, 1.7 m beyond the goal box, and holds. The window
    # about the point nearest the box is fitted again and kept, since its path comes nearer
    # (the no-goal's margin is how near the ball came, not where it was last seen); a refit
    # that comes no nearer leaves the fit as it was.
    from vision._calibration import Calibration, GoalSpec
    from vision._judge import Judge, _TrackState
    from vision._reconstruct import Point3
    from vision._track import Observation, Segment, Track

    R = GOAL.ball_radius_m
    judge = Judge(Calibration(_cams(), GoalSpec("football", 7.32, 2.44, 0.12), R))
    track = Track(1)
    times = np.arange(0.0, 0.8, 1 / 240)
    for i, t in enumerate(times):
        # Level over the bar at 2.8 m, from 3 m in front of the line to 4.7 m behind it.
        p = np.array([0.0, -3.0 + 9.6 * t, 2.8])
        track.observations.append(Observation(t, i, {}, {}, Point3(t, p, np.eye(3) * 1e-6, ())))
    track.segments = [Segment(0, 0, len(times) - 1)]
    depth = GOAL.box_depth_m(np.array([o.point.position_m for o in track.observations]))
    t_near = times[int(np.argmax(depth))]
    latest = _segment_fit(observed_s=(0.5, times[-1]), margin_m=-1.7)
    calls = []
    for near_margin, kept in ((-0.25, -0.25), (-1.9, -1.7)):
        def fit(track, segment, closed, until_s=None, end_knot=None, margin=near_margin):
            calls.append(until_s)
            judge.states[1].fits[segment] = _segment_fit(
                observed_s=(until_s - judge.fitter.window_s, until_s), margin_m=margin)
            return judge.states[1].fits[segment]

        monkeypatch.setattr(judge, "_fit", fit)
        state = judge.states[1] = _TrackState(seen_outside=True)
        state.fits[0] = latest
        judge._refit_nearest(track, state)
        assert state.fits[0].margin_m == kept
    assert calls == [pytest.approx(t_near + 0.5 * judge.fitter.window_s)] * 2
    # A fit whose window holds the nearest point is not fitted again.
    calls.clear()
    state.fits[0] = _segment_fit(observed_s=(t_near - 0.05, times[-1]), margin_m=-0.3)
    judge._refit_nearest(track, state)
    assert calls == [] and state.fits[0].margin_m == -0.3


def _shot_at_the_post():
    # A shot at the left post (the flight of a looks-240 clip's, whose ball deflected along the
    # one camera that still saw it): the flight as it would go on were the post not there,
    # the times from 0.25 s before it runs into the post, and when that is.
    import dataclasses

    unobstructed = dataclasses.replace(GOAL, width_m=GOAL.width_m + 2.0)
    y0 = np.array([-0.954, -9.112, 0.11, -6.894, 20.503, 4.015, 9.50, 3.19, -16.33])
    path = build_path("football", unobstructed, y0, duration_s=0.7)
    into = GOAL.post_bar_distance_m(path.position_m) < GOAL.ball_radius_m
    t_post = float(path.t_s[int(np.argmax(into))])
    crossing = law10_truth(path, unobstructed)
    assert into.any() and crossing.goal and crossing.crossing_t_s > t_post
    # (Round the real post's inner face and on, inside the real goal's mouth: a goal if the
    # path were the ball's.)
    assert abs(crossing.crossing_m[0]) < GOAL.width_m / 2
    return path, t_post, crossing.crossing_t_s


def test_a_path_through_the_post_is_no_balls():
    # Seen up to its crossing of the line, the path runs through the post on the way: the
    # ball hit the post there (deflected along the rays), so the fit decides nothing; seen to
    # a frame before the post and followed on, the path stops at the post, short of the line.
    # (Fails on main: a goal, +18 mm, its crossing 14 mm inside the post's face.)
    from vision._crossing import woodwork_hit

    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    path, t_post, t_cross = _shot_at_the_post()
    rng = np.random.default_rng(5)
    for t_last, seen_through in ((t_cross + 0.5 / FPS, True), (t_post - 1.0 / FPS, False)):
        times = np.arange(t_last - 0.25, t_last + 1e-9, 1 / FPS)
        obs = _observe(path, cams, times, 0.4, rng, fitter.max_obs)
        p0, v0 = path.state_at(times[0])
        r = _fit(fitter.air, initial_theta(False, p0, v0), cams, obs)
        span = times[-1] - times[0]
        t_end = (t_cross - times[0]) + 2.0 / FPS
        t_hit = woodwork_hit(r, GOAL, 0.0, t_end, span)
        assert t_hit is not None and abs(t_hit + times[0] - t_post) < 0.002
        fit = assess(r, GOAL, 1, 0, False, times[0], 0.0, t_end, span,
                     np.full(2 * len(times), 0.4))
        if seen_through:
            assert fit.margin_sigma_m == np.inf
        else:
            assert np.isfinite(fit.margin_sigma_m) and fit.crossing_m is None
            assert fit.margin_m < -GOAL.ball_radius_m / 2
            assert fit.margin_t_s <= t_post + 1e-3


def test_a_path_that_passes_the_post_is_not_cut_there():
    # The same flight 0.1 m further from the post (its surface clear of the post's by 3 cm
    # or more): nowhere does it run into the woodwork.
    import dataclasses

    from vision._crossing import woodwork_hit

    cams = _cams()
    fitter = SegmentFitter(cams, GOAL, "football")
    path, t_post, t_cross = _shot_at_the_post()
    shifted = dataclasses.replace(path, position_m=path.position_m + np.array([0.1, 0.0, 0.0]))
    clear = GOAL.post_bar_distance_m(shifted.position_m) - GOAL.ball_radius_m
    assert clear.min() > 0.03
    times = np.arange(t_cross - 0.25, t_cross + 1.0 / FPS, 1 / FPS)
    obs = _observe(shifted, cams, times, 0.4, np.random.default_rng(6), fitter.max_obs)
    p0, v0 = shifted.state_at(times[0])
    r = _fit(fitter.air, initial_theta(False, p0, v0), cams, obs)
    span = times[-1] - times[0]
    assert woodwork_hit(r, GOAL, 0.0, span, span) is None
    fit = assess(r, GOAL, 1, 0, False, times[0], 0.0, span, span, np.full(2 * len(times), 0.4))
    assert np.isfinite(fit.margin_sigma_m) and fit.crossing_m is not None


def _shot_with_an_unmodelled_pull(accel_mps2):
    # An 18 m/s shot (kickopt's aero flight) whose ball also feels a constant acceleration the
    # model leaves out (``accel_mps2``, m/s^2: a drag crisis, a spin's decay), seen by both
    # cameras over the judge's 0.3 s window to 3 frames past its crossing; the crossing on
    # that path, located to 10 microseconds.
    from types import SimpleNamespace

    from vision import Blob
    from vision._reconstruct import Point3
    from vision._track import Observation

    cams = _cams()
    y0 = np.array([-2.0, -7.0, 0.2, 2.5, 18.0, 6.0, 0.0, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=1.0)
    t_model = law10_truth(path, GOAL).crossing_t_s
    times = np.arange(0.0, t_model + 3 / FPS, 1 / FPS)
    times = times[times >= times[-1] - 0.3]

    def at(t):
        return path.position_at(t) + 0.5 * np.asarray(accel_mps2) * (t - times[0])[:, None] ** 2

    dense = np.arange(times[0], times[-1], 1e-5)
    inside = GOAL.box_depth_m(at(dense)) >= 0.0
    assert inside[-1] and not inside[0]
    crossing = at(dense[[int(np.argmax(inside))]])[0]
    rng = np.random.default_rng(4)
    window = []
    for i, t in enumerate(times):
        p = at(np.array([t]))
        blobs = {}
        for k, cam in enumerate(cams):
            u, v = project(cam, p)[0] + rng.normal(0.0, 0.4, 2)
            radius = 0.9 * cam.focal_px * 0.11 / float(p[0] @ cam.R[2] + cam.tvec[2])
            blobs[k] = Blob(u, v, radius, 0.0, 0.0, 380.0, 1.0, 90.0, False, False, 0.4)
        window.append(Observation(t, i, blobs, {0: t, 1: t},
                                  Point3(t, p[0], np.eye(3) * 0.01**2, (0, 1))))
    return SimpleNamespace(id=1, segment_points=lambda k: window), crossing, cams


def test_a_goals_crossing_from_its_path_fitted_near_it():
    # The model's own error (MODEL_ACCEL_SIGMA_MPS2, 3 m/s^2 against the flight: more drag
    # than the model's, as in a drag crisis) bends the ball's path from the fitted one by
    # millimetres a tenth of a second away: the whole window fitted as exact misses the
    # crossing by over 5 mm, outside 1.5 of its stated errors; fitted near the crossing (each
    # centre's error widened by that bend over its time from it) the crossing is within 4 mm
    # of the truth and within 2 of its stated errors.
    from vision._crossing import MODEL_ACCEL_SIGMA_MPS2

    v0 = np.array([2.5, 18.0, 6.0])
    pull = -MODEL_ACCEL_SIGMA_MPS2 * v0 / np.linalg.norm(v0)
    track, crossing, cams = _shot_with_an_unmodelled_pull(pull)
    fitter = SegmentFitter(cams, GOAL, "football")
    whole = fitter.fit(track, 0, closed=False)
    near = fitter.fit(track, 0, closed=False, near_s=whole.crossing_t_s)
    miss = [np.array(f.crossing_m - crossing)[[0, 2]] for f in (whole, near)]
    assert np.hypot(*miss[0]) > 0.005
    assert np.any(np.abs(miss[0]) > 1.5 * np.array(whole.crossing_sigma_m))
    assert np.hypot(*miss[1]) < 0.004
    assert np.all(np.abs(miss[1]) < 2.0 * np.array(near.crossing_sigma_m))


def test_model_sigma_px_is_the_unmodelled_accelerations_bend_in_the_image():
    from vision._crossing import MODEL_ACCEL_SIGMA_MPS2, model_sigma_px

    # 0.1 s away at 125 px/m: a t^2 / 2 = 15 mm, 1.9 px.
    assert model_sigma_px(0.1, 125.0) == pytest.approx(0.5 * MODEL_ACCEL_SIGMA_MPS2 * 0.01 * 125)
    assert model_sigma_px(-0.1, 125.0) == model_sigma_px(0.1, 125.0)
    assert model_sigma_px(0.0, 125.0) == 0.0


def test_a_goals_crossing_is_the_refits_only_where_its_errors_grow_by_half_at_most(monkeypatch):
    # The decision's crossing (x = 1.0 m, errors 6 and 4 mm) against refits near it: one that
    # places it 3 mm away with errors 1.2 times as large stands; one whose errors are twice
    # as large (the observations near the crossing place it poorly: 2cam-240 shot-1601) does
    # not, nor one outside the mouth by its errors.
    from vision._calibration import Calibration, GoalSpec
    from vision._decision import Decision, Verdict
    from vision._judge import NEAR_SIGMA_GROWTH, Judge
    from vision._track import Segment, Track

    R = GOAL.ball_radius_m
    judge = Judge(Calibration(_cams(), GoalSpec("football", 7.32, 2.44, 0.12), R))
    track = Track(1)
    track.segments = [Segment(0, 0, 0)]
    first = _segment_fit(margin_m=0.05, crossing_t_s=0.2, crossing_m=np.array([1.0, R, 1.0]),
                         crossing_sigma_m=(0.006, 0.004))
    cases = [((1.003, 1.0), 1.2, 1.003), ((1.02, 1.0), 2.0, 1.0), ((3.66, 1.0), 1.0, 1.0)]
    assert 1.2 < NEAR_SIGMA_GROWTH < 2.0
    for (x, z), growth, kept_x in cases:
        near = _segment_fit(margin_m=0.05, crossing_t_s=0.201, crossing_m=np.array([x, R, z]),
                            crossing_sigma_m=(0.006 * growth, 0.004 * growth))
        monkeypatch.setattr(judge, "_fit", lambda *a, near=near, **k: near)
        decision = Decision(Verdict.GOAL, 0.2, 10, 0.21, 1.0, 1.0, 0.05, 0.005, 1, "",
                            extra={"crossing_sigma_m": [0.006, 0.004]})
        judge._crossing_near(track, first, decision, closed=False)
        assert decision.x_m == kept_x
        assert decision.extra["crossing_sigma_m"][0] == round(
            0.006 * (growth if kept_x != 1.0 else 1.0), 4)


def test_contact_knot_is_where_the_earlier_path_meets_the_post_not_one_already_on_it():
    # A ball at 20 m/s straight at the left post (its axis at x = -3.72, y = -0.06; the
    # ball's surface meets the post's 0.05 m in front of its axis line, the two 0.1 m apart
    # across): seen last 2.5 ms before it meets the post, the contact is where the path
    # meets it. Seen last at the post already (seed 511 off the post: the ball's last point
    # there was after the contact, placed across the posts by two rays nearly along each
    # other), the path then is not where the ball left: no knot.
    from vision._crossing import contact_knot

    r = GOAL.ball_radius_m
    x, z = -3.62, 1.0
    y_meet = -0.06 - np.sqrt((r + 0.06) ** 2 - 0.1**2)
    for t_to_post, knot in ((0.0025, True), (-0.001, False)):
        t = np.linspace(0.1, 0.125, 101)
        y = y_meet - 20.0 * t_to_post + 20.0 * (t - 0.1)
        pos = np.stack([np.full_like(t, x), y, np.full_like(t, z)], axis=1)
        vel = np.tile([0.0, 20.0, 0.0], (len(t), 1))
        cov = np.tile(np.eye(3) * 1e-6, (len(t), 1, 1))
        before = _segment_fit(reach_t_s=t, reach_m=pos, reach_v_mps=vel, reach_cov_m2=cov)
        found = contact_knot(before, 0.1083, np.array([8.0, 10.0, 0.0]), GOAL)
        assert (found is not None) == knot
        if knot:
            assert found[0] == pytest.approx(0.1 + t_to_post, abs=3e-4)
            assert GOAL.post_bar_distance_m(found[1]) == pytest.approx(r, abs=0.006)
