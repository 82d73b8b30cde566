"""A ball at rest: the tracker cuts it where it stopped, one camera sees it once, and no
goal needs every segment certainly short."""

import numpy as np
import pytest

from vision import Blob, GoalFrame, Point3, Tracker, camera_rig, project
from vision._reconstruct import triangulate_blobs
from vision._track import REST_MIN, Observation, best_split, ends_at_rest, rest_start

FPS = 240.0
RADIUS_M = 0.11


@pytest.fixture(scope="module")
def rig():
    goal = GoalFrame.from_preset("football")
    return goal, camera_rig(goal, 2, FPS, rng=np.random.default_rng(3))


def _observations(cameras, centres_m, rng, *, still_from=None, white_px=0.3, depth_sigma_m=0.008):
    """Observations of ball centres as both cameras see them: image centres with white
    noise (a ball at rest is located to 0.01-0.05 px frame to frame, a moving one to tenths),
    3D points with the blob's whole error (the same bias frame to frame)."""
    out = []
    bias = rng.normal(0.0, depth_sigma_m, 3)
    for i, c in enumerate(centres_m):
        t = i / FPS
        still = still_from is not None and i >= still_from
        blobs = {}
        for k, cam in enumerate(cameras):
            u, v = project(cam, c[None])[0]
            noise = rng.normal(0.0, 0.02 if still else white_px, 2)
            blobs[k] = Blob(u + noise[0], v + noise[1], 11.0, 0.0, 0.0, 380.0, 1.0, 90.0,
                            False, False, 1.08)
        cov = np.diag([0.004, depth_sigma_m, 0.004]) ** 2
        point = Point3(t, c + bias + (0 if still else rng.normal(0.0, 0.002, 3)), cov,
                       (0, 1))
        out.append(Observation(t, i, blobs, dict.fromkeys(blobs, t), point))
    return out


def _roll(speed_mps, n, y0=-0.2):
    y = y0 + speed_mps * np.arange(n) / FPS
    return np.stack([np.full(n, 0.5), y, np.full(n, RADIUS_M)], axis=1)


def test_a_stop_at_the_line_is_cut_where_the_ball_came_to_rest(rig):
    # Rolling at 2.2 m/s, stopped by the keeper's hands 3 mm before the whole ball is over
    # (centre at y = r - 3 mm), then still for 7 frames: the case that was judged a goal
    # (+15 +- 4 mm) by a path fitted through the stop.
    goal, cameras = rig
    rng = np.random.default_rng(0)
    moving = _roll(2.2, 14, y0=RADIUS_M - 0.003 - 2.2 * 14 / FPS)
    rest = np.repeat([[0.5, RADIUS_M - 0.003, RADIUS_M]], 7, axis=0)
    obs = _observations(cameras, np.concatenate([moving, rest]), rng, still_from=14)
    assert rest_start(obs) == 14
    # Seen as 3D points alone (each with the detector's bias, ~8 mm in depth) the stop
    # hides: the likelihood-ratio cut gains less than its threshold.
    cut, gain = best_split([o.point for o in obs], RADIUS_M)
    assert gain < 45.0
    tracker = Tracker(cameras, goal, [])
    from vision._track import Segment, Track

    track = Track(1)
    for o in obs:
        track.append(o)
    assert isinstance(track.segments[0], Segment)
    parts = tracker.refine(track, 0)
    assert parts == [0, 1]
    assert [len(track.segment_points(k)) for k in parts] == [14, 7]


@pytest.mark.parametrize("speed_mps", [0.5, 2.0, 12.0])
def test_a_moving_ball_is_never_at_rest(rig, speed_mps):
    _, cameras = rig
    rng = np.random.default_rng(1)
    obs = _observations(cameras, _roll(speed_mps, 30), rng, white_px=0.15)
    assert rest_start(obs) is None


def test_a_ball_at_rest_throughout_or_only_just_stopped_is_not_cut(rig):
    _, cameras = rig
    rng = np.random.default_rng(2)
    still = np.repeat([[0.5, 0.05, RADIUS_M]], 20, axis=0)
    assert rest_start(_observations(cameras, still, rng, still_from=0)) is None
    moving = _roll(2.0, 12)
    brief = np.repeat(moving[-1:], REST_MIN - 1, axis=0)
    obs = _observations(cameras, np.concatenate([moving, brief]), rng, still_from=12)
    assert rest_start(obs) is None


def _fit(segment, margin_m, sigma_m, at_rest=False, ends_at_rest=False):
    from vision import SegmentFit

    # As SegmentFitter sets them: a ball at rest throughout also ends at rest.
    return SegmentFit(1, segment, True, (0.0, 0.1), margin_m, sigma_m, 0.1,
                      np.array([0.0, 0.1, RADIUS_M]), None, None, None, 1.0, 1.0, 10,
                      at_rest=at_rest, ends_at_rest=ends_at_rest or at_rest)


def test_a_roll_that_ends_at_rest(rig):
    from vision._crossing import came_to_rest

    _, cameras = rig
    rng = np.random.default_rng(5)
    moving = _roll(2.0, 12)
    for n_still, expected in ((REST_MIN, True), (REST_MIN - 1, False)):
        rest = np.repeat(moving[-1:], n_still, axis=0)
        obs = _observations(cameras, np.concatenate([moving, rest]), rng, still_from=12)
        assert ends_at_rest(obs) is expected
        assert came_to_rest(True, None, obs) is expected
    assert not ends_at_rest(_observations(cameras, _roll(0.5, 30), rng))
    # A keeper's hands on the ball at rest: its blob jumps by a pixel from frame to frame, so
    # the images show no rest; the roll's fit, stopped, does (the rolling model's rest
    # speed), and one still rolling at 0.3 m/s has not.
    held = _observations(cameras, np.repeat(moving[-1:], 20, axis=0), rng, white_px=1.0)
    assert not ends_at_rest(held)
    assert came_to_rest(True, np.zeros((3, 3)), held)
    assert not came_to_rest(True, np.array([[0.0, 0.3, 0.0]]), held)
    assert not came_to_rest(False, np.zeros((3, 3)), held)  # a flight is never at rest


def test_no_goal_needs_every_segment_certainly_short():
    from vision._decision import no_goal_doubt

    deepest = _fit(1, -0.035, 0.004)  # the approach, seen by both cameras to 4 mm
    far = _fit(0, -2.4, 0.007)
    assert no_goal_doubt([far, deepest], deepest) is None
    # The ball at rest after it, seen by one camera: 42 mm short, but to 16 mm.
    rest = _fit(2, -0.042, 0.016, at_rest=True)
    assert no_goal_doubt([far, deepest, rest], deepest) is rest
    assert no_goal_doubt([far, deepest, _fit(2, -0.042, 0.013, at_rest=True)], deepest) is None
    assert no_goal_doubt([deepest, _fit(2, -0.042, float("inf"), at_rest=True)], deepest) is None
    # A clearance's first four frames, loosely fitted while moving: its ends are its
    # neighbours' (seen better there), so it leaves no doubt.
    assert no_goal_doubt([deepest, _fit(2, -0.098, 0.044)], deepest) is None
    # A roll on past the approach's last frame (a keeper's hands hiding it from one camera)
    # that ends at rest, seen by the other alone: its rest is the last word on the margin.
    held = _fit(2, -0.022, 1.29, ends_at_rest=True)
    assert no_goal_doubt([far, deepest, held], deepest) is held
    assert no_goal_doubt([far, deepest, _fit(2, -0.022, 1.29)], deepest) is None


def test_one_camera_sees_a_ball_at_rest_once(rig):
    # A ball at rest on the line, one camera 10 m in front of the goal and 5 m up looking at
    # it: a pixel of the blob's error moves the ray's meeting with the ground (the plane of
    # the ball's centre) by (L^2 + H^2) / (H f) along the view, L and H the horizontal and
    # vertical distances from the camera, f the focal length in px: that, times the blob's
    # error, is added to the margin's, however many frames repeat the measurement.
    from types import SimpleNamespace

    from vision import Camera, intrinsics, look_at
    from vision._crossing import SegmentFitter

    goal, _ = rig
    size = (1280, 720)
    K = intrinsics(size, 60.0)
    ball = np.array([0.0, 0.1, RADIUS_M])
    position = np.array([0.0, -10.0, 5.0])
    rvec, tvec = look_at(position, ball)
    camera = Camera("cam0", size, K, np.zeros(5), rvec, tvec, FPS, 0.0)
    u, v = project(camera, ball[None])[0]
    blob = Blob(u, v, 11.0, 0.0, 0.0, 380.0, 1.0, 90.0, False, False, 0.8)
    window = [Observation(i / FPS, i, {0: blob}, {0: i / FPS},
                          Point3(i / FPS, ball, np.eye(3) * 1e-4, (0,))) for i in range(40)]
    fit = _fit(2, float(goal.box_depth_m(ball)), 0.003)
    me = SimpleNamespace(cameras=(camera,), goal=goal)
    out = SegmentFitter._lone_rest_doubt(me, fit, window, 0)
    L, H = 10.1, 5.0 - RADIUS_M
    per_px = (L**2 + H**2) / (H * K[0, 0])
    added = np.sqrt(out.margin_sigma_m**2 - 0.003**2)
    assert added == pytest.approx(per_px * 0.8, rel=0.02)


def _flight(t_s):
    """A shot in the air towards the goal (gravity only), centres at the times, m."""
    t = np.asarray(t_s)[:, None]
    return (np.array([0.6, -7.0, 0.4]) + np.array([0.4, 20.0, 3.5]) * t
            + 0.5 * np.array([0.0, 0.0, -9.81]) * t * t)


def _blob(cam, p, rng, sigma_px=0.5):
    u, v = project(cam, p[None])[0] + rng.normal(0.0, 0.3, 2)
    return Blob(u, v, 11.0, 0.0, 0.0, 380.0, 1.0, 90.0, False, False, sigma_px)


def _lone_track(cameras, rng, n_pairs, n_lone, scale, contact=False):
    """A track seen by both cameras for ``n_pairs`` instants, then by camera 0 alone for
    ``n_lone``, those points ``scale`` times as far from camera 0 as the ball (the depth the
    track's own prediction gave them); ``contact``: the lone ones a new segment."""
    from vision._reconstruct import triangulate_blobs
    from vision._track import Track

    track = Track(1)
    c0 = cameras[0].centre_m
    times = np.arange(n_pairs + n_lone) / FPS
    for i, (t, p) in enumerate(zip(times, _flight(times), strict=True)):
        if i < n_pairs:
            blobs = {k: _blob(cam, p, rng) for k, cam in enumerate(cameras)}
            point = triangulate_blobs(cameras, blobs, t)
        else:
            blobs = {0: _blob(cameras[0], p, rng)}
            point = Point3(t, c0 + scale * (p - c0), 0.01**2 * np.eye(3), (0,))
        track.append(Observation(t, i, blobs, dict.fromkeys(blobs, t), point),
                     new_segment=contact and i == n_pairs)
    return track


def _pair(cameras, t, p_ball, p_other, rng):
    """Camera 0's blob of the ball with camera 1's of whatever is at ``p_other``."""
    from vision._reconstruct import triangulate_blobs

    blobs = {0: _blob(cameras[0], p_ball, rng), 1: _blob(cameras[1], p_other, rng)}
    return Observation(t, 0, blobs, dict.fromkeys(blobs, t),
                       triangulate_blobs(cameras, blobs, t))


def test_a_lone_cameras_depth_is_corrected_by_two_pairs_of_the_ball(rig):
    # Camera 0 alone from the first frame, its points 30 % too deep (camera 1 started late):
    # two re-acquired pairs of the ball, 17 ms apart, move every lone point onto the ball.
    goal, cameras = rig
    rng = np.random.default_rng(5)
    tracker = Tracker(cameras, goal, [None, None])
    track = _lone_track(cameras, rng, 0, 30, 1.3)
    times = (30 + np.array([3, 7])) / FPS
    truth = _flight(np.arange(30) / FPS)
    before = np.array([o.point.position_m for o in track.observations]) - truth
    assert np.min(np.linalg.norm(before, axis=1)) > 1.0
    first, second = (_pair(cameras, t, p, p, rng)
                     for t, p in zip(times, _flight(times), strict=True))
    assert not tracker._corrects_lone(track, first)  # one pair is not enough
    assert tracker._corrects_lone(track, second)
    after = np.array([o.point.position_m for o in track.observations]) - truth
    assert np.max(np.linalg.norm(after, axis=1)) < 0.05


def test_a_lone_cameras_track_is_not_moved_by_a_pair_with_another_object(rig):
    goal, cameras = rig
    c0 = cameras[0].centre_m
    # "still": another ball at rest in the net, on a track camera 0 has followed alone from
    # the first frame (its blob does not move in camera 1). The others: something on camera
    # 0's rays at 0.6 of the ball's distance, moving along with them (a path scaled about
    # camera 0 projects as the ball's does) where both cameras placed the ball before:
    # "joined", 40 frames before in the same segment (as far as a ball can go since, but no
    # one motion joins those points, the lone rays since and these); "contact", 12 frames
    # before, a contact between (only the speed from there is known: too far).
    cases = (("still", 0, 30, False), ("joined", 20, 40, False), ("contact", 20, 12, True))
    for name, n_pairs, n_lone, contact in cases:
        times = (n_pairs + n_lone + np.array([3, 7])) / FPS
        ball = _flight(times)
        other = (np.array([[-2.1, 1.16, 0.11]] * 2) if name == "still"
                 else c0 + 0.6 * (ball - c0))
        rng = np.random.default_rng(6)
        tracker = Tracker(cameras, goal, [None, None])
        track = _lone_track(cameras, rng, n_pairs, n_lone, 1.3 if name == "still" else 1.0,
                            contact)
        kept = [o.point.position_m.copy() for o in track.observations]
        for t, p, q in zip(times, ball, other, strict=True):
            assert not tracker._corrects_lone(track, _pair(cameras, t, p, q, rng)), name
        assert all(np.array_equal(o.point.position_m, k)
                   for o, k in zip(track.observations, kept, strict=True)), name
        # The ball's own pairs then correct the same track (those of the other object
        # still within the time the pairs are kept).
        later = times + 8 / FPS
        first, second = (_pair(cameras, t, p, p, rng)
                         for t, p in zip(later, _flight(later), strict=True))
        tracker._corrects_lone(track, first)
        assert tracker._corrects_lone(track, second), name


def _bounce(t_s, t_bounce=20 / FPS):
    """A ball coming down behind the line at 15 m/s and bouncing there (restitution 0.6,
    three fifths of its speed along the ground kept: a hollow sphere that rolls off the
    ground), gravity only; centres at the times, m."""
    t = np.asarray(t_s)[:, None] - t_bounce
    g = 0.5 * np.array([0.0, 0.0, -9.81]) * t * t
    p_b = np.array([-1.5, 0.2, RADIUS_M])
    v_in, v_out = np.array([-6.0, 2.0, -15.0]), np.array([-3.6, 1.2, 9.0])
    return p_b + np.where(t < 0.0, v_in, v_out) * t + g


def test_a_lone_camera_after_a_bounce_two_cameras_saw_follows_the_flight_not_its_rays(rig):
    # Both cameras see the ball come down; from the bounce on, camera 1 alone. Its points'
    # depths are the prediction's: the earlier motion runs into the ground, and its first
    # points after the bounce lie where their rays meet the ground, so a fit of those
    # points is a roll along the rays, faster and faster as the ball rises (the line rig's
    # bar-511, benchmarks/README.md). The contact, placed by the pairs before it, and the
    # rays since give the flight.
    from vision._track import Track, ray_only

    goal, cameras = rig
    rng = np.random.default_rng(8)
    tracker = Tracker(cameras, goal, [None, None])
    track = Track(1)
    times = np.arange(32) / FPS
    c1 = cameras[1].centre_m
    for i, (t, p) in enumerate(zip(times, _bounce(times), strict=True)):
        if i < 20:
            blobs = {k: _blob(cam, p, rng) for k, cam in enumerate(cameras)}
            point = triangulate_blobs(cameras, blobs, t)
        else:
            blobs = {1: _blob(cameras[1], p, rng)}
            d = p - c1
            point = Point3(t, c1 + (RADIUS_M - c1[2]) / d[2] * d, 0.01**2 * np.eye(3), (1,))
        obs = Observation(t, i, blobs, dict.fromkeys(blobs, t), point)
        if len(blobs) == 1:
            obs.ray = ray_only(cameras[1], obs)
        track.append(obs, new_segment=i == 20)
        if i == 20:
            track.segments[-1].contact = tracker._contact(track)
    point, (mean, sigma), on_ground = track.segments[-1].contact
    assert not on_ground  # it came down at 15 m/s: it bounces
    assert np.linalg.norm(point.position_m - _bounce(np.array([point.t_s]))[0]) < 0.02
    assert np.all(np.abs(mean - np.array([-3.6, 1.2, 9.0])) < 2.0 * sigma)
    t_next = 34 / FPS
    truth = _bounce(np.array([t_next]))[0]
    predicted = track.kinematics(RADIUS_M).predict(t_next)[0]
    assert np.linalg.norm(predicted - truth) < 0.05
    # Without the contact: the roll along the rays' meetings with the ground.
    track.segments[-1].contact = None
    track._kin_key = None
    rolled = track.kinematics(RADIUS_M)
    assert rolled.on_ground
    assert np.linalg.norm(rolled.predict(t_next)[0] - truth) > 0.3


def _search_track(cameras, centres_m, times_s, rng, sigma_px):
    """A candidate's track as the searches (60 a second) build it: both cameras' blobs of
    the centres with white noise of ``sigma_px``, triangulated."""
    from vision._reconstruct import triangulate_blobs
    from vision._track import Track

    track = Track(1)
    for t, p in zip(times_s, centres_m, strict=True):
        blobs = {}
        for k, cam in enumerate(cameras):
            u, v = project(cam, p[None])[0] + rng.normal(0.0, sigma_px, 2)
            blobs[k] = Blob(u, v, 11.0, 0.0, 0.0, 380.0, 1.0, 90.0, False, False, sigma_px)
        track.append(Observation(t, 0, blobs, dict.fromkeys(blobs, t),
                                 triangulate_blobs(cameras, blobs, t)))
    return track


def _confirmed_after(tracker, track):
    # How many of the track's searches it took to be taken for the ball (None: never).
    from vision._track import Track

    grown = Track(track.id)
    for obs in track.observations:
        grown.append(obs)
        if tracker._is_ball(grown):
            return len(grown.observations)
    return None


def test_an_object_carried_behind_the_line_is_not_a_ball_in_flight(rig):
    # A ball-sized sphere carried across the goal at 3 m/s, 1.2 m up, 0.4 s (24 searches),
    # its heights to 8 mm (1 px): level, slower than a kick and off the ground, it could only
    # pass as a ball by gravity's test, whose error over the first tenth of a second (2-3
    # m/s^2) let a level path through in 28 % of such tracks. A ball dropping at the same
    # speed and noise is still taken for one within as many searches as before (median 10).
    goal, cameras = rig
    tracker = Tracker(cameras, goal, [None, None])
    times = np.arange(24) / 60.0
    carried = np.array([-3.0, 0.5, 1.2]) + np.array([3.0, 0.0, 0.0]) * times[:, None]
    dropping = (np.array([0.5, -1.5, 1.5]) + np.array([0.5, 3.0, 3.0]) * times[:, None]
                + 0.5 * np.array([0.0, 0.0, -9.81]) * times[:, None] ** 2)
    taken = [_confirmed_after(tracker, _search_track(cameras, carried, times,
                                                     np.random.default_rng(s), 1.0))
             for s in range(40)]
    assert taken == [None] * 40
    balls = [_confirmed_after(tracker, _search_track(cameras, dropping, times,
                                                     np.random.default_rng(s), 1.0))
             for s in range(40)]
    assert None not in balls and np.median(balls) <= 10


def test_a_jump_beyond_a_candidates_reach_starts_its_motion_afresh():
    # A candidate's track seen twice 1/15 s apart at 19 m/s; the next search 0.117 s later:
    # no contact adds speed, so the ball is within 19 m/s (and its error, and gravity's
    # gain) of its last point, never at a round object 4.4 m away (38 m/s), which the
    # fastest kick's reach (45 m/s) would have let in.
    from vision._track import MAX_SPEED_MPS, _beyond_reach, _reach_speed_mps, kinematic_fit

    cov = np.diag([0.006, 0.006, 0.006]) ** 2
    points = [Point3(0.0125, np.array([-2.50, -5.00, 1.27]), cov, (0, 1)),
              Point3(0.0792, np.array([-2.79, -3.76, 1.27]), cov, (0, 1))]
    kin = kinematic_fit(points, RADIUS_M)
    t = 0.1958
    dt = t - points[-1].t_s
    ball_later = Point3(t, kin.predict(t)[0], cov, (0, 1))
    decoy = Point3(t, np.array([-2.67, 0.65, 1.22]), cov, (0, 1))
    assert not _beyond_reach(kin, points[-1], ball_later, dt)
    assert _beyond_reach(kin, points[-1], decoy, dt)
    jump = np.linalg.norm(decoy.position_m - points[-1].position_m)
    assert jump < MAX_SPEED_MPS * dt + 0.25
    # One point says nothing of the speed: the fastest kick's reach.
    assert _reach_speed_mps(kinematic_fit(points[:1], RADIUS_M), dt) == MAX_SPEED_MPS


def test_sporadic_ray_misses_are_not_a_rig_out_of_sync(rig):
    # A degraded video's wrong blob now and then (one instant in 16) over a long live stream
    # is counted, never taken for cameras out of sync, however many it adds up to; the misses
    # of a rig out of sync, instant after instant, are.
    from vision._track import RAY_DISAGREE, RAY_WINDOW

    goal, cameras = rig
    tracker = Tracker(cameras, goal, [None, None])
    for i in range(240 * 60):
        tracker._rays_checked(i % 16 == 15)
    assert tracker.ray_rejects == 240 * 60 // 16 and not tracker.rays_disagree
    # Two wrong blobs in a row, and a third soon after, still not.
    for missed in [True, True, False, False, True] + [False] * RAY_WINDOW:
        tracker._rays_checked(missed)
    assert not tracker.rays_disagree
    assert tracker.disagree_misses == RAY_DISAGREE  # (every instant a pair: 240 + 240)
    for _ in range(RAY_DISAGREE - 1):
        tracker._rays_checked(True)
    assert not tracker.rays_disagree
    tracker._rays_checked(True)
    assert tracker.rays_disagree
    # Once out of sync, the rig stays so (decisions since are not to be trusted).
    for _ in range(2 * RAY_WINDOW):
        tracker._rays_checked(False)
    assert tracker.rays_disagree


def _along_the_post(x_m, times_s):
    # A ball at 20 m/s straight at the goal line, 1 m up, ``x_m`` across (the left post's
    # axis is at x = -3.72 m, y = -0.06 m: its surface 0.06 m round it), reaching the line's
    # plane y = 0 at 20 frames.
    t = np.asarray(times_s)[:, None]
    return np.array([x_m, -20.0 * 20 / FPS, 1.0]) + np.array([0.0, 20.0, 0.0]) * t


def test_a_lone_cameras_point_is_not_taken_on_a_motion_through_the_post(rig):
    # Both cameras see the ball for 14 frames, 5 before it would meet the post. Followed
    # on, its motion runs into the post (the ball hit it); a lone camera's point from then on
    # would be placed on that motion (deflected along its rays, the ball's images keep to
    # it: the looks-240 post clips, benchmarks/README.md). 0.3 m further in, it does not.
    from vision._track import Track

    goal, cameras = rig
    rng = np.random.default_rng(9)
    tracker = Tracker(cameras, goal, [None, None])
    times = np.arange(14) / FPS
    for x_m, hits in ((-3.62, True), (-3.32, False)):
        track = Track(1)
        for i, (t, p) in enumerate(zip(times, _along_the_post(x_m, times), strict=True)):
            blobs = {k: _blob(cam, p, rng) for k, cam in enumerate(cameras)}
            track.append(Observation(t, i, blobs, dict.fromkeys(blobs, t),
                                     triangulate_blobs(cameras, blobs, t)))
        kin = track.kinematics(RADIUS_M)
        # (The post's surface meets the ball's at y = -0.06 - 0.17 cos: about frame 16.)
        clear = goal.post_bar_distance_m(_along_the_post(x_m, np.arange(40) / FPS)) - RADIUS_M
        assert (clear.min() < 0) == hits and (not hits or 14 < np.argmax(clear < 0) < 19)
        assert not tracker._into_woodwork(track, kin, 14 / FPS)
        assert tracker._into_woodwork(track, kin, 20 / FPS) == hits
        assert tracker._into_woodwork(track, kin, 30 / FPS) == hits


def test_a_lone_rest_far_wide_of_the_goal_leaves_no_goal_in_no_doubt(rig):
    # Off the post and away: the ball rolls to rest 10 m wide of the goal, seen by one camera,
    # its depth along the rays known to 15 %: the margin's error, the spread at one error of
    # the scale either way (3.4 m: seed 524 off the post), puts the line within 3 of them, but
    # no scale within 3 errors brings the ball into the goal box. A rest 2 cm short, one camera
    # along the line, is still in doubt.
    import dataclasses

    from vision._crossing import SegmentFitter
    from vision._decision import no_goal_doubt

    goal, cameras = rig
    fitter = SegmentFitter(cameras, goal, "football")
    deepest = _fit(0, -0.34, 0.005)
    for at_m, doubt in (((10.2, -1.5, RADIUS_M), False), ((0.5, RADIUS_M - 0.02, RADIUS_M), True)):
        p = np.array([at_m] * 5)
        rest = dataclasses.replace(_fit(2, float(goal.box_depth_m(p[0])), 0.01, at_rest=True),
                                   path_m=p, lone=True)
        rest = fitter._depth_scale_doubt(rest, cameras[1], rolling=True)
        assert rest.margin_m + 3.0 * rest.margin_sigma_m >= 0.0
        assert (rest.scaled_depth_m >= 0.0) == doubt
        assert (no_goal_doubt([deepest, rest], deepest) is rest) == doubt


class _Searched:
    """A detector whose whole-frame search finds the given blobs."""

    ready = True

    def __init__(self, blobs):
        self.blobs = blobs

    def search(self, frame, max_candidates=6):
        return list(self.blobs)


def test_the_followed_balls_point_pending_after_a_contact_is_no_candidates(rig):
    # The first point after a post's deflection waits (pending) for the next to start the
    # ball's new segment. A search at that instant finds the ball and a round object moving
    # behind the line: the ball's blobs are the followed ball's, not a candidate's (a decoy's
    # track given them was "seen outside the goal", and a goal could rest on it).
    from types import SimpleNamespace

    from vision._camera import pinhole_radius_px
    from vision._track import StepResult, Track

    goal, cameras = rig
    rng = np.random.default_rng(8)
    times = np.arange(12) / FPS
    ball = Track(1)
    for i, (t, p) in enumerate(zip(times, _flight(times), strict=True)):
        blobs = {k: _blob(cam, p, rng) for k, cam in enumerate(cameras)}
        ball.append(Observation(t, i, blobs, dict.fromkeys(blobs, t),
                                triangulate_blobs(cameras, blobs, t)))
    ball.confirmed = True
    t = 12 / FPS
    p_ball = np.array([-1.0, -0.3, 1.0])  # off the post, back into the field
    p_decoy = np.array([-1.5, 0.8, 1.2])  # behind the line

    def seen(cam, p):
        u, v = project(cam, p[None])[0]
        r = float(pinhole_radius_px(cam, p, RADIUS_M))
        return Blob(u, v, r, 0.0, 0.0, np.pi * r * r, 1.0, 90.0, False, False, 0.5)

    own = {k: seen(cam, p_ball) for k, cam in enumerate(cameras)}
    frames = [SimpleNamespace(t_s=t, index=12) for _ in cameras]
    for pending in (True, False):
        tracker = Tracker(cameras, goal, [_Searched([own[k], seen(cam, p_decoy)])
                                          for k, cam in enumerate(cameras)])
        tracker.ball = ball
        ball.pending = (Observation(t, 12, own, dict.fromkeys(own, t),
                                    triangulate_blobs(cameras, own, t)), np.zeros(3)) \
            if pending else None
        tracker._search(frames, t, 12, StepResult(t, ball))
        found = [tr.last.point.position_m for tr in tracker.tentative]
        near_ball = [np.linalg.norm(q - p_ball) < 0.1 for q in found]
        assert any(np.linalg.norm(q - p_decoy) < 0.1 for q in found)
        # (Without a point of the ball's at the instant, its blobs are a candidate's: the
        # search finds what is there.)
        assert any(near_ball) is not pending


class _Measured:
    """A detector that measures the given blob (None: nothing) wherever it is asked, finds
    ``found`` in a whole frame, and says of any disc what ``background`` says, noting the
    discs asked about."""

    ready = True

    def __init__(self, blob, background, found=()):
        self.blob, self.background, self.found, self.asked = blob, background, found, []

    def search(self, frame, max_candidates=6):
        return list(self.found)

    def measure(self, frame, u0, v0, reach_px, expected_radius_px, **kwargs):
        return self.blob

    def shows_background(self, frame, u, v, ball_radius_px, reach_px=0.0):
        self.asked.append((u, v, ball_radius_px, reach_px))
        return self.background


def test_a_lone_cameras_point_where_another_camera_sees_nothing_notes_its_empty_disc(rig):
    # Camera 0 alone sees a ball-sized blob where the flight goes; camera 1, which saw the
    # ball until now, finds no blob. Where camera 1 shows its background alone about the
    # point (camera 0's blob another object carried on by the prediction, or the point off
    # along its ray), the point is kept with camera 1's empty disc (for the judge: a fitted
    # path through such discs is no ball's); where something is there (a player in front of
    # the ball, a blur it cannot measure), with none. Where camera 1 shows nothing there but
    # sees the ball elsewhere (the point's depth, the prediction's, off after a contact), the
    # two cameras' blobs place it at once.
    from types import SimpleNamespace

    from vision._camera import pinhole_radius_px
    from vision._track import StepResult, Track

    goal, cameras = rig
    t = 12 / FPS
    p_next = _flight(np.array([t]))[0]
    for background, elsewhere in ((True, False), (False, False), (True, True)):
        rng = np.random.default_rng(9)
        track = Track(1)
        times = np.arange(12) / FPS
        for i, (ti, p) in enumerate(zip(times, _flight(times), strict=True)):
            blobs = {k: _blob(cam, p, rng) for k, cam in enumerate(cameras)}
            track.append(Observation(ti, i, blobs, dict.fromkeys(blobs, ti),
                                     triangulate_blobs(cameras, blobs, ti)))
        track.confirmed = True
        seen = _blob(cameras[0], p_next, rng)
        found = [_blob(cameras[1], p_next, rng)] if elsewhere else []
        detectors = [_Measured(seen, False), _Measured(None, background, found)]
        tracker = Tracker(cameras, goal, detectors)
        tracker.ball = track
        frames = [SimpleNamespace(t_s=t, index=12) for _ in cameras]
        tracker._follow(frames, t, 12, StepResult(t, track))
        (u, v, radius, reach), = detectors[1].asked
        uv = project(cameras[1], p_next[None])[0]
        assert np.hypot(u - uv[0], v - uv[1]) < 2.0
        assert radius == pytest.approx(pinhole_radius_px(cameras[1], p_next, RADIUS_M), rel=0.05)
        assert 0.0 < reach < 4.0 * radius
        assert track.misses == 0 and len(track.observations) == 13
        last = track.last
        if elsewhere:
            assert set(last.blobs) == {0, 1} and last.empty == ()
            assert np.linalg.norm(last.point.position_m - p_next) < 0.02
            continue
        assert set(last.blobs) == {0}
        assert np.linalg.norm(last.point.position_m - p_next) < 0.05
        if background:
            (disc,) = last.empty
            assert disc.camera == 1 and disc.t_s == t
            assert (disc.u_px, disc.v_px, disc.reach_px) == pytest.approx((u, v, reach))
        else:
            assert last.empty == ()


def test_a_fitted_path_through_another_cameras_empty_discs_is_no_balls(rig):
    # Camera 0 alone followed something along its rays; camera 1 showed its background alone
    # about the tracker's points. A path fitted through those points would have been seen by
    # camera 1: no ball's. The ball's own path along the same rays, 0.6 m nearer camera 0
    # (the depth the physics gives it, not the tracker's prediction), passes elsewhere in
    # camera 1's frame; two empty discs alone say nothing.
    from types import SimpleNamespace

    from vision._judge import EMPTY_MIN, Judge
    from vision._track import EmptyDisc, Track

    goal, cameras = rig
    rng = np.random.default_rng(2)
    times = np.arange(20) / FPS
    path = _flight(times)
    c0 = cameras[0].centre_m
    nearer = path - 0.6 * (path - c0) / np.linalg.norm(path - c0, axis=1)[:, None]

    def track_with(n_empty):
        track = Track(1)
        for i, (t, p) in enumerate(zip(times, path, strict=True)):
            blobs = {0: _blob(cameras[0], p, rng)}
            u, v = project(cameras[1], p[None])[0]
            empty = (EmptyDisc(1, t, float(u), float(v), 12.0),) if i >= 20 - n_empty else ()
            track.append(Observation(t, i, blobs, {0: t},
                                     Point3(t, p, 0.01**2 * np.eye(3), (0,)), empty=empty))
        return track

    from vision._judge import EMPTY_PATH

    judge = SimpleNamespace(cameras=cameras, states={})
    judge._through_empty = lambda track, fit: Judge._through_empty(judge, track, fit)
    for fitted, n_empty, through in ((path, 10, True), (nearer, 10, False),
                                     (path, EMPTY_MIN - 1, False), (path, EMPTY_MIN, True)):
        fit = SimpleNamespace(path_t_s=times, path_m=fitted, segment=0)
        track = track_with(n_empty)
        assert Judge._through_empty(judge, track, fit) is through
        # A goal on such a path is in doubt, for that reason.
        doubt = Judge._goal_doubt(judge, track, fit, SimpleNamespace(extra={}))
        assert doubt == (EMPTY_PATH if through else None)


def test_a_segment_carried_level_through_the_goal_is_no_balls_flight(rig):
    # Two cameras' points of something moving across the goal behind the line: level at
    # 1.6 m and 3 m/s (a round object carried there), it is no ball's flight, nor falling
    # slower than the air can hold a ball up at its speed; falling freely (or faster: a
    # bounce in it) it is; at rest (in the net's bulge), or seen for 50 ms, it says nothing.
    from types import SimpleNamespace

    from vision._judge import Judge
    from vision._track import Track

    goal, cameras = rig
    rng = np.random.default_rng(12)

    def carried(accel_z, speed_mps=3.0, duration_s=0.2):
        t = np.arange(int(duration_s * FPS)) / FPS
        track = Track(1)
        for i, ti in enumerate(t):
            p = np.array([-1.5 + speed_mps * ti, 0.6, 1.6 + 0.5 * accel_z * ti * ti])
            p = p + rng.normal(0.0, 0.004, 3)
            blobs = {k: _blob(cam, p, rng) for k, cam in enumerate(cameras)}
            track.append(Observation(ti, i, blobs, dict.fromkeys(blobs, ti),
                                     Point3(ti, p, 0.004**2 * np.eye(3), (0, 1))))
        return Judge._carried(SimpleNamespace(goal=goal), track, 0)

    assert carried(0.0)
    assert not carried(-9.81)
    # Lift of 4 m/s^2: a ball's at 20 m/s (backspin), no ball's at 3 m/s (at most 0.2).
    assert not carried(-9.81 + 4.0, speed_mps=20.0)
    assert carried(-9.81 + 4.0)
    assert not carried(-40.0)  # faster than gravity: a ball's path with a bounce in it
    assert carried(3.0)  # carried upwards
    assert not carried(0.0, speed_mps=0.0)
    assert not carried(0.0, duration_s=0.05)


class _PartMeasured:
    """A detector that measures, wherever it is asked, the part of the ball it was given (no
    disc placed by its edge, as where the codec left only the lit cap), its centre's error
    grown by the part it misses as the detector grows it."""

    ready = True

    def __init__(self, blob):
        self.blob = blob

    def measure(self, frame, u0, v0, reach_px, expected_radius_px, **kwargs):
        import dataclasses

        missing = max(0.0, expected_radius_px - self.blob.radius_px)
        return dataclasses.replace(self.blob, sigma_px=self.blob.sigma_px + 1.5 * missing)


def _part(cam, p, share, lift_m=0.0):
    # A whole-frame search's blob (its error from its own outline: the ball's size is not
    # known there) of a part ``share`` of the ball's radius, its centre ``lift_m`` high.
    from vision._camera import pinhole_radius_px

    u, v = project(cam, (p + np.array([0.0, 0.0, lift_m]))[None])[0]
    r = share * float(pinhole_radius_px(cam, p, RADIUS_M))
    return Blob(u, v, r, 0.0, 0.0, np.pi * r * r, 0.9, 40.0, False, False, 0.8)


def test_parts_of_the_ball_in_both_cameras_whose_rays_meet_are_taken_for_it(rig):
    # On heavily compressed video both cameras see only the ball's lit cap, 0.35-0.5 of its
    # radius, which no disc of its size is placed through: no pair passed the size test and
    # the ball was never followed (a lob over the bar, a roll stopped short, judged nothing).
    # Where the parts' rays meet within 3 cm they are the ball; where one camera's part is
    # of something 0.12 m on (its ray misses the other's by 5 cm), or a sliver (a quarter
    # of the ball's radius, whose centre may be most of a radius off), not; nor where the
    # rays meet on the ground (a shadow, in every camera), or behind the line (what the net
    # cuts into parts).
    from types import SimpleNamespace

    goal, cameras = rig
    t = 0.05
    p = np.array([0.6, -4.0, 3.6])
    frames = [SimpleNamespace(t_s=t, index=12) for _ in cameras]

    def pairs(blobs):
        tracker = Tracker(cameras, goal, [_PartMeasured(b) for b in blobs])
        found = tracker._hypotheses([[b] for b in blobs], frames, t)
        return [q for q, seen, _ in found if set(seen) == {0, 1}]

    (q,) = pairs([_part(cameras[0], p, 0.47, 0.02), _part(cameras[1], p, 0.36, 0.02)])
    assert np.linalg.norm(q.position_m - p) < 0.04
    assert pairs([_part(cameras[0], p, 0.47),
                  _part(cameras[1], p + np.array([0.0, 0.12, 0.0]), 0.36)]) == []
    assert pairs([_part(cameras[0], p, 0.47), _part(cameras[1], p, 0.25)]) == []
    shadow = np.array([0.6, -4.0, 0.0])
    assert pairs([_part(cameras[0], shadow, 0.47), _part(cameras[1], shadow, 0.36)]) == []
    in_goal = np.array([-0.8, 0.6, 1.5])
    assert pairs([_part(cameras[0], in_goal, 0.47), _part(cameras[1], in_goal, 0.36)]) == []
    # (Whole blobs there are pairs: a ball on the ground or in the goal is seen.)
    for q in (shadow + np.array([0.0, 0.0, RADIUS_M]), in_goal):
        assert len(pairs([_part(cameras[0], q, 1.0), _part(cameras[1], q, 1.0)])) == 1


def test_a_roll_seen_as_parts_of_the_ball_reading_high_is_a_ball_on_the_ground(rig):
    # A slow roll on heavily compressed video: both cameras' blobs are the ball's upper
    # 0.7 of its radius (the shaded lower side lost), so its points read 3 cm above the
    # ground, neither on it (within 2 cm) nor flying: it was never taken for a ball. The
    # part's slack takes it as rolling; the same points from whole-ball blobs are no roll.
    from vision._track import Track

    goal, cameras = rig
    tracker = Tracker(cameras, goal, [None, None])
    times = np.arange(24) / 60.0
    centres = np.array([-0.9, -2.4, RADIUS_M]) + np.array([-0.2, 1.2, 0.0]) * times[:, None]
    for share, taken in ((0.7, True), (1.0, False)):
        rng = np.random.default_rng(4)
        track = Track(1)
        grown = []
        for t, c in zip(times, centres, strict=True):
            blobs = {k: _part(cam, c, share, 0.03) for k, cam in enumerate(cameras)}
            for b in blobs.values():
                b.u += rng.normal(0.0, 0.3)
                b.v += rng.normal(0.0, 0.3)
            track.append(Observation(t, 0, blobs, dict.fromkeys(blobs, t),
                                     triangulate_blobs(cameras, blobs, t)))
            grown.append(tracker._is_ball(track))
        assert any(grown) is taken


def test_rays_that_meet_lower_than_any_balls_centre_are_no_pair(rig):
    # A roll followed by both cameras; at the next instant camera 0 sees the ball and camera
    # 1 only a mark on the grass (a shadow) where camera 0's ray through the ball meets the
    # ground: the two rays meet there exactly, 0.11 m below where the ball's centre can be.
    # That is no pair: camera 0's blob is kept alone, its depth the roll's, not the mark's.
    # Nor do two such marks make a candidate where no ball is followed.
    from types import SimpleNamespace

    from vision._camera import pinhole_radius_px
    from vision._track import StepResult, Track

    goal, cameras = rig
    rng = np.random.default_rng(5)
    times = np.arange(13) / FPS
    centres = _roll(2.0, 13, y0=-1.0)
    track = Track(1)
    for i in range(12):
        blobs = {k: _blob(cam, centres[i], rng) for k, cam in enumerate(cameras)}
        track.append(Observation(times[i], i, blobs, dict.fromkeys(blobs, times[i]),
                                 triangulate_blobs(cameras, blobs, times[i])))
    track.confirmed = True
    t, ball = times[12], centres[12]
    c0 = cameras[0].centre_m
    mark = c0 + (ball - c0) * (c0[2] / (c0[2] - ball[2]))  # camera 0's ray at z = 0
    assert abs(mark[2]) < 1e-9 and np.linalg.norm(mark - ball) < 0.45

    def seen(cam, p, radius_at=None):
        u, v = project(cam, p[None])[0]
        r = float(pinhole_radius_px(cam, p if radius_at is None else radius_at, RADIUS_M))
        return Blob(u, v, r, 0.0, 0.0, np.pi * r * r, 1.0, 60.0, False, False, 0.5)

    detectors = [_Measured(seen(cameras[0], ball), False),
                 _Measured(seen(cameras[1], mark, ball), False)]
    tracker = Tracker(cameras, goal, detectors)
    tracker.ball = track
    frames = [SimpleNamespace(t_s=t, index=12) for _ in cameras]
    tracker._follow(frames, t, 12, StepResult(t, track))
    assert track.pending is None and len(track.observations) == 13
    assert set(track.last.blobs) == {0}
    assert np.linalg.norm(track.last.point.position_m - ball) < 0.05
    marks = [[seen(cam, mark)] for cam in cameras]
    found = Tracker(cameras, goal, [None, None])._hypotheses(marks, frames, t)
    assert all(len(seen_by) == 1 for _, seen_by, _ in found)
