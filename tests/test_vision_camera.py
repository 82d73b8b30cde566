"""The calibration file and the camera model, against OpenCV and closed forms."""

import json
import math

import cv2
import jax.numpy as jnp
import numpy as np
import pytest

from vision import (
    Calibration,
    CalibrationError,
    Camera,
    GoalSpec,
    apparent_radius_px,
    calibration_from_dict,
    intrinsics,
    load_calibration,
    look_at,
    pixel_rays,
    project,
    project_jax,
    save_calibration,
    solve_pose,
)
from vision._camera import padded_distortion, triangulate
from vision._detect import Blob
from vision._reconstruct import point_from_size, point_with_prior, triangulate_blobs


def _camera(dist=(-0.08, 0.03, 0.001, -0.0005, 0.01), position=(12.0, -1.0, 5.0),
            target=(0.0, 0.0, 1.0), name="cam0", size=(1280, 720)) -> Camera:
    rvec, tvec = look_at(position, target)
    return Camera(name, size, intrinsics(size, 40.0), np.array(dist), rvec, tvec, 240.0, 0.0)


def _file(cams=None) -> dict:
    cams = cams or [_camera()]
    return Calibration(tuple(cams), GoalSpec("football", 7.32, 2.44, 0.12), 0.11).to_dict()


def test_calibration_round_trip_and_unknown_keys(tmp_path):
    obj = _file([_camera(), _camera(name="cam1", position=(-10.0, -8.0, 6.0))])
    obj["vendor"] = {"anything": [1, 2]}
    obj["cameras"][0]["serial"] = "X123"
    obj["goal"]["colour"] = "white"
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(obj))
    calib = load_calibration(path)
    assert calib.names == ("cam0", "cam1")
    assert calib.ball_radius_m == 0.11 and calib.goal.width_m == 7.32
    np.testing.assert_allclose(calib.cameras[1].centre_m, [-10.0, -8.0, 6.0], atol=1e-9)
    out = tmp_path / "again.json"
    save_calibration(calib, out)
    again = load_calibration(out)
    for a, b in zip(calib.cameras, again.cameras, strict=True):
        np.testing.assert_allclose(a.K, b.K)
        np.testing.assert_allclose(a.rvec, b.rvec)
        assert a.fps == b.fps and a.t0_s == b.t0_s
    # The contract's keys exactly, no others.
    written = json.loads(out.read_text())
    assert set(written) == {"cameras", "goal", "ball"}
    assert set(written["cameras"][0]) == {"name", "image_size", "K", "dist", "rvec", "tvec",
                                          "fps", "t0"}


def test_calibration_defaults_from_the_preset():
    obj = _file()
    obj["goal"] = {"preset": "futsal"}
    del obj["ball"]
    calib = calibration_from_dict(obj)
    assert (calib.goal.width_m, calib.goal.height_m, calib.goal.line_width_m) == (3.0, 2.0, 0.08)
    assert calib.ball_radius_m == 0.10


@pytest.mark.parametrize("edit, message", [
    (lambda o: o.pop("cameras"), "'cameras' must be a non-empty list"),
    (lambda o: o["cameras"][0].pop("K"), "has no 'K'"),
    (lambda o: o["cameras"][0].update(K=[[1, 0, 0], [0, 1, 0]]), "K must be a 3x3"),
    (lambda o: o["cameras"][0].update(K=[[-5, 0, 1], [0, 5, 1], [0, 0, 1]]), "fx, fy > 0"),
    (lambda o: o["cameras"][0].update(dist=[0.1, 0.2, 0.3]), "dist must be a list of 4 or 5"),
    (lambda o: o["cameras"][0].update(fps=0), "fps = 0 is outside"),
    (lambda o: o["cameras"][0].update(image_size=[0, 720]), "image_size"),
    (lambda o: o["cameras"][0].update(rvec=[0, "x", 0]), "rvec[1] must be a number"),
    (lambda o: o["cameras"][0].update(dist=[float("nan"), 0, 0, 0, 0]),
     "dist[0] must be a finite number, got nan"),
    (lambda o: o["goal"].update(preset="rugby"), "valid presets are"),
    (lambda o: o["ball"].update(radius=5), "ball.radius = 5 is outside"),
])
def test_calibration_errors_name_the_key(edit, message, tmp_path):
    obj = _file()
    edit(obj)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(obj))
    with pytest.raises(CalibrationError) as info:
        load_calibration(path)
    text = str(info.value)
    assert message in text and "\n" not in text and str(path) in text


def test_calibration_file_problems(tmp_path):
    with pytest.raises(CalibrationError, match="no such file"):
        load_calibration(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="not JSON"):
        load_calibration(bad)


def test_project_jax_matches_opencv():
    for dist in [(0.0, 0.0, 0.0, 0.0, 0.0), (-0.2, 0.08, 0.002, -0.001, -0.01),
                 (-0.1, 0.01, 0.0, 0.0, 0.0, 0.02, 0.0, 0.001)]:
        cam = _camera(dist=dist)
        rng = np.random.default_rng(1)
        pts = rng.uniform([-4, -3, 0], [4, 2, 2.5], (50, 3))
        expected = project(cam, pts)
        got = project_jax(jnp.asarray(pts), jnp.asarray(cam.R), jnp.asarray(cam.tvec),
                          jnp.asarray(cam.K), jnp.asarray(padded_distortion(cam)))
        np.testing.assert_allclose(np.asarray(got), expected, atol=1e-7)


def test_look_at_and_rays():
    cam = _camera(dist=(0, 0, 0, 0, 0))
    # The target is on the optical axis: it projects to the principal point.
    np.testing.assert_allclose(project(cam, np.array([[0.0, 0.0, 1.0]]))[0],
                               cam.K[:2, 2], atol=1e-9)
    # Up in the pitch frame is up in the image (smaller v).
    above = project(cam, np.array([[0.0, 0.0, 2.0]]))[0]
    assert above[1] < cam.K[1, 2]
    cam = _camera()
    pts = np.array([[1.0, 0.5, 0.3], [-2.0, -1.0, 2.0], [3.0, 1.5, 0.11]])
    rays = pixel_rays(cam, project(cam, pts))
    for p, d in zip(pts, rays, strict=True):
        rel = p - cam.centre_m
        # The ray through the projection of a point passes through it.
        assert np.linalg.norm(rel - np.dot(rel, d) * d) < 1e-6


def test_apparent_radius_on_axis():
    cam = _camera(dist=(0, 0, 0, 0, 0), position=(0.0, -20.0, 1.0), target=(0.0, 0.0, 1.0))
    r = apparent_radius_px(cam, np.array([[0.0, 0.0, 1.0]]), 0.11)[0]
    d = 20.0
    # A sphere on the axis: a circle of radius f tan(asin(r / d)).
    assert r == pytest.approx(cam.focal_px * math.tan(math.asin(0.11 / d)), rel=1e-6)


def test_solve_pose_recovers_a_known_pose():
    cam = _camera()
    goal_points = np.array([[-3.66, -0.06, 0.0], [3.66, -0.06, 0.0], [-3.66, -0.06, 2.44],
                            [3.66, -0.06, 2.44], [-9.16, -5.5, 0.0], [9.16, -5.5, 0.0],
                            [0.0, -11.0, 0.0], [-3.78, -0.06, 2.56]])
    rng = np.random.default_rng(0)
    image = project(cam, goal_points) + rng.normal(0.0, 0.3, (len(goal_points), 2))
    pose = solve_pose(goal_points, image, cam.K, cam.dist)
    assert pose.rms_px < 0.6
    centre = -cv2.Rodrigues(pose.rvec)[0].T @ pose.tvec
    assert np.linalg.norm(centre - cam.centre_m) < 0.05
    with pytest.raises(ValueError, match="one line"):
        line = np.array([[x, 0.0, 0.0] for x in np.linspace(-3, 3, 6)])
        solve_pose(line, project(cam, line), cam.K, cam.dist)
    with pytest.raises(ValueError, match="at least 4"):
        solve_pose(goal_points[:3], image[:3], cam.K, cam.dist)


def test_triangulation_exact_and_from_size():
    cams = (_camera(), _camera(name="cam1", position=(-9.0, -9.0, 6.0)))
    p = np.array([1.2, -0.4, 0.9])

    def blob(cam):
        u, v = project(cam, p[None])[0]
        rad = cam.focal_px * 0.11 / float(p @ cam.R[2] + cam.tvec[2])
        return Blob(u, v, rad, 0.0, 0.0, 1.0, 1.0, 1.0, False, False, 0.3)

    point = triangulate_blobs(cams, {0: blob(cams[0]), 1: blob(cams[1])}, 0.0)
    np.testing.assert_allclose(point.position_m, p, atol=1e-6)
    q, _ = triangulate(cams, [project(c, p[None])[0] for c in cams])
    np.testing.assert_allclose(q, p, atol=1e-6)
    # One camera: the depth from the apparent size puts the point back on its ray.
    single = point_from_size(cams[0], 0, blob(cams[0]), 0.11, 0.0)
    np.testing.assert_allclose(single.position_m, p, atol=1e-3)
    assert single.covariance.trace() > point.covariance.trace()


def test_one_camera_and_a_prior_never_under_the_ground():
    # One camera's ray and the track's prediction: the prior gives the depth along the ray,
    # unless that puts the ball's centre under the ground (then where the ray meets the plane
    # z = r).
    cam = _camera()
    p = np.array([0.4, 0.05, 0.11])
    u, v = project(cam, p[None])[0]
    blob = Blob(u, v, 12.0, 0.0, 0.0, 1.0, 1.0, 1.0, False, False, 1.0)
    d = (p - cam.centre_m) / np.linalg.norm(p - cam.centre_m)
    cov = np.diag([0.05, 0.05, 0.05]) ** 2
    for shift in (-0.3, 0.3):  # the prior 30 cm along the ray, nearer or farther
        prior = p + shift * d
        free = point_with_prior(cam, 0, blob, prior, cov, 0.0)
        assert np.linalg.norm(free.position_m - prior) < 0.01  # the prior's depth
        held = point_with_prior(cam, 0, blob, prior, cov, 0.0, 0.11)
        if prior[2] < 0.11:
            np.testing.assert_allclose(held.position_m, p, atol=1e-6)
        else:
            np.testing.assert_allclose(held.position_m, free.position_m)


@pytest.mark.parametrize("vz_sigma", [None, math.inf])
def test_a_ball_at_rest_seen_by_one_camera_stays_put(vz_sigma, monkeypatch):
    # A ball at rest on the ground that one camera alone sees (the same pixel every frame):
    # its points take their depth along the ray from the track's prediction. A ball on the
    # ground does not move up or down; without that in the kinematics, a small speed along
    # the (descending) ray sustains itself (the prediction moves the next point on) and the
    # ball walks along its ray.
    import vision._track as track

    if vz_sigma is not None:
        monkeypatch.setattr(track, "GROUND_VZ_SIGMA_MPS", vz_sigma)
    cam = _camera(position=(-9.0, -9.0, 6.0))
    p = np.array([-1.6, 0.01, 0.11])
    u, v = project(cam, p[None])[0]
    blob = Blob(u, v, 12.0, 0.0, 0.0, 1.0, 1.0, 1.0, False, False, 1.8)
    d = (p - cam.centre_m) / np.linalg.norm(p - cam.centre_m)
    # A segment begins (the keeper's hands stopped the ball) with two lone points 1 cm apart
    # along the ray.
    pts = [track.Point3(k / 240.0, p + 0.01 * k * d, 0.03**2 * np.eye(3), (0,))
           for k in range(2)]
    for k in range(2, 2 + 240):
        t = k / 240.0
        kin = track.kinematic_fit(pts[-14:], 0.11)
        prior, cov = kin.predict(t)
        pts.append(point_with_prior(cam, 0, blob, prior, cov + 0.05**2 * np.eye(3), t, 0.11))
    walk = float(np.linalg.norm(pts[-1].position_m - p))
    if vz_sigma is None:
        assert walk < 0.01
    else:
        assert walk > 0.05


def test_background_median_and_noise_match_numpy():
    # The detector's exact shortcuts for its first background: the per-pixel median of a few
    # frames (a sorting network) and the MAD of a frame difference (histograms), against
    # numpy's own median, for odd and even counts and a noise level known in advance.
    import itertools

    from vision._detect import difference_mad, pixel_median

    # The five-frame network: every order of five values (and ties, below).
    for perm in itertools.permutations(range(5)):
        assert pixel_median([np.full((1, 1), 10 * p, np.uint8) for p in perm])[0, 0] == 20
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 4, 5, 5):
        planes = [rng.integers(0, 256 if n < 5 else 4, (31, 47), dtype=np.uint8)
                  for _ in range(n)]
        expected = np.median(np.stack(planes), axis=0)
        np.testing.assert_array_equal(pixel_median(planes), expected)
    a = rng.integers(40, 200, (360, 640), dtype=np.uint8)
    b = np.clip(a + rng.normal(0.0, 20.0, a.shape).round(), 0, 255).astype(np.uint8)
    d = b.astype(np.float64) - a
    assert difference_mad(a, b) == np.median(np.abs(d - np.median(d)))
    # Gaussian noise of 20 DN: its MAD is 20 x 0.6745 (to within the integers' rounding).
    assert abs(difference_mad(a, b) - 20.0 * 0.6745) < 0.6


def test_enclosing_fit_finds_a_known_streak():
    # A disc of radius 9 px swept 14 px along 30 degrees: its outline's fit recovers the
    # middle, the length and the radius whatever the start.
    from vision._detect import enclosing_fit

    angle, length, radius, centre = math.radians(30.0), 14.0, 9.0, np.array([60.2, 41.7])
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-d[1], d[0]])
    th = np.linspace(0.0, 2 * math.pi, 80, endpoint=False)
    ends = np.where(np.cos(th)[:, None] >= 0, 0.5 * length, -0.5 * length) * d
    pts = centre + ends + radius * (np.cos(th)[:, None] * d + np.sin(th)[:, None] * n)
    for robust in ("asym", "tukey"):
        u, v, fitted_length, r = enclosing_fit(pts, (59.0, 43.0), angle, 10.0, radius, 0.5,
                                               robust=robust, iterations=12, inward_px=0.0)
        assert math.hypot(u - centre[0], v - centre[1]) < 0.01
        assert abs(fitted_length - length) < 0.02 and abs(r - radius) < 0.02


def test_small_solves_match_numpy():
    # vision._linalg: LAPACK's dgesv without numpy's per-call overhead, against numpy's
    # solve and inverse, and a singular matrix refused as numpy refuses it.
    from vision._linalg import inv, solve

    rng = np.random.default_rng(5)
    for n in (3, 4, 9):
        a = rng.normal(size=(n, 3 * n))
        m = a @ a.T + 1e-3 * np.eye(n)
        b = rng.normal(size=n)
        np.testing.assert_allclose(solve(m, b), np.linalg.solve(m, b), rtol=1e-12)
        np.testing.assert_allclose(inv(m) @ m, np.eye(n), atol=1e-9)
    with pytest.raises(np.linalg.LinAlgError):
        solve(np.zeros((3, 3)), np.ones(3))
