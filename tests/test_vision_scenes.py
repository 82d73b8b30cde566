"""Ball paths, Law 10 truth, scripted contacts, the renderer and the detector."""

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from vision import BallDetector, BallPath, GoalFrame, law10_truth, make_scene, project
from vision._camera import apparent_radius_px, pinhole_radius_px, pixel_rays
from vision._detect import _frame_tubes, enclosing_fit
from vision._render import CameraRenderer
from vision._scenes import camera_rig
from vision._script import GROUND_RESTITUTION, Stop, build_path
from vision._video import Frame

GOAL = GoalFrame.from_preset("football")
R = GOAL.ball_radius_m


def _line_path(p0, v, duration=1.0, n=201):
    t = np.linspace(0.0, duration, n)
    p = np.asarray(p0) + np.outer(t, v)
    return BallPath(t, p, np.tile(v, (n, 1)), np.zeros((n, 3)), np.zeros(n, int))


def test_hermite_path_is_exact_for_a_cubic():
    t = np.linspace(0.0, 1.0, 11)
    p = np.stack([t**3, 2 * t**2, -t], axis=1)
    v = np.stack([3 * t**2, 4 * t, -np.ones_like(t)], axis=1)
    path = BallPath(t, p, v, np.zeros_like(p), np.zeros(len(t), int))
    tq = np.array([0.033, 0.5555, 0.91])
    np.testing.assert_allclose(path.position_at(tq),
                               np.stack([tq**3, 2 * tq**2, -tq], axis=1), atol=1e-12)
    again = BallPath.from_csv(path.to_csv())
    np.testing.assert_allclose(again.position_at(tq), path.position_at(tq), atol=1e-5)


def test_law10_truth_on_simple_paths():
    # Straight into the goal at 20 m/s, 1 m up in the middle: the whole ball is over when the
    # centre reaches y = r, 0.5 s + r / 20 after it started 10 m out.
    truth = law10_truth(_line_path([0.0, -10.0, 1.0], [0.0, 20.0, 0.0]), GOAL)
    assert truth.goal
    assert truth.crossing_t_s == pytest.approx((10.0 + R) / 20.0, abs=1e-6)
    np.testing.assert_allclose(truth.crossing_m, [0.0, R, 1.0], atol=1e-6)
    # Deepest inside the box: half way between the line (y = r) and the net (y = D - r).
    assert truth.margin_m == pytest.approx((GOAL.depth_m - 2 * R) / 2.0, abs=1e-3)
    # Outside the posts (into the side netting): never a goal, whatever its depth.
    wide = law10_truth(_line_path([4.2, -10.0, 1.0], [0.0, 20.0, 0.0]), GOAL)
    assert not wide.goal and wide.margin_m < -0.2


@pytest.mark.parametrize("margin", [0.03, -0.03, 0.012])
def test_stopped_path_margin_is_the_scripted_one(margin):
    y0 = np.array([0.5, -4.0, R, 0.0, 5.0, 0.0, -5.0 / R, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=2.0, scripted=(Stop(R + margin),))
    truth = law10_truth(path, GOAL)
    assert truth.goal == (margin > 0)
    assert truth.margin_m == pytest.approx(margin, abs=2e-4)
    assert path.contacts[0][1] == "keeper"


def test_ground_bounce_restitution():
    # Dropped from 2 m: at the bounce the vertical velocity reverses with the restitution,
    # and the fall matches free fall with drag (scipy's DOP853 on the same aero model).
    from scipy.integrate import solve_ivp

    from kickopt import Aero

    y0 = np.array([0.0, -8.0, 2.0 + R, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    path = build_path("football", GOAL, y0, duration_s=1.6)
    assert path.contacts[0][1] == "ground"
    k = int(np.nonzero(path.segment == 1)[0][0])
    v_in, v_out = path.velocity_mps[k - 1], path.velocity_mps[k]
    assert path.t_s[k - 1] == path.t_s[k]
    assert v_out[2] == pytest.approx(-GROUND_RESTITUTION * v_in[2], rel=1e-9)
    aero = Aero(radius_m=R, mass_kg=0.43)
    import jax

    # (Compiled once: DOP853 calls it thousands of times.)
    field = jax.jit(lambda y: aero.vector_field(0.0, y))

    def rhs(t, y):
        return np.asarray(field(y))

    def ground(t, y):
        return y[2] - R

    ground.terminal, ground.direction = True, -1
    ref = solve_ivp(rhs, (0, 3), y0, method="DOP853", rtol=1e-11, atol=1e-12, events=ground)
    assert path.contacts[0][0] == pytest.approx(ref.t_events[0][0], abs=2e-5)
    assert v_in[2] == pytest.approx(ref.y_events[0][0][5], rel=1e-4)


def test_scene_families_and_cli_list_agree():
    from vision._cli import SCENES
    from vision._scenes import SCENE_FAMILIES

    assert tuple(sorted(SCENE_FAMILIES)) == SCENES


def _yuv(bgr):
    import av

    h, w = bgr.shape[:2]
    frame = av.VideoFrame.from_ndarray(bgr, format="bgr24").reformat(format="yuv420p")
    planes = [np.frombuffer(p, np.uint8).reshape(-1, p.line_size) for p in frame.planes]
    return (planes[0][:h, :w].copy(), planes[1][: h // 2, : w // 2].copy(),
            planes[2][: h // 2, : w // 2].copy())


def test_renderer_puts_the_ball_where_the_camera_model_says():
    scene = make_scene("stopped", seed=2, margin_m=0.05, cams=1, fps=60.0,
                       image_size=(480, 270))
    # No blur, noise, shadow or lighting drift: the rendered disc alone.
    scene = replace(scene, occluders=(), look=replace(scene.look, exposure_s=1e-6, noise_dn=0.0,
                                                      shadows=False, gain_amplitude=0.0,
                                                      vignette=0.0))
    cam = scene.cameras[0]
    renderer = CameraRenderer(scene, cam, supersample=1)
    t_rest = scene.path.contacts[0][0] + 0.1
    index = int(math.ceil(t_rest * cam.fps))
    with_ball = renderer.frame(index).astype(float)
    background = np.clip(renderer.static.display, 0, 255)
    diff = np.abs(with_ball - background).sum(axis=2)
    ys, xs = np.nonzero(diff > 20)
    p = scene.path.position_at(cam.frame_time_s(index))
    u, v = project(cam, p[None])[0]
    assert abs(xs.mean() - u) < 0.3 and abs(ys.mean() - v) < 0.3
    radius = cam.focal_px * R / float(p @ cam.R[2] + cam.tvec[2])
    assert math.sqrt(len(xs) / math.pi) == pytest.approx(radius, rel=0.1)


def _frame(bgr, index=0, t=0.0):
    y, u, v = _yuv(bgr)
    return Frame(0, index, t, y, u, v, 0.0)


def test_detector_measures_discs_and_streaks():
    scene = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(640, 360))
    cam = scene.cameras[0]
    det = BallDetector(cam, GOAL)
    bg = np.zeros((360, 640, 3), np.uint8)
    bg[:] = (50, 120, 60)
    det.initialise([_frame(bg)] * 3)
    for cx, cy in [(200.0, 150.0), (200.37, 150.81)]:
        img = bg.copy()
        cv2.circle(img, (round(cx * 16), round(cy * 16)), 10 * 16, (220, 220, 220), -1,
                   cv2.LINE_AA, shift=4)
        b = det.measure(_frame(img), cx + 2.0, cy - 1.5, 30.0, 10.0)
        assert abs(b.u - cx) < 0.15 and abs(b.v - cy) < 0.15
        # Chroma at half resolution widens the edge by about a pixel.
        assert b.radius_px == pytest.approx(10.0, abs=1.2) and b.length_px < 1.5
    # A streak: the disc swept 24 px along 30 degrees; its middle and length are measured.
    img = bg.copy()
    a = math.radians(30.0)
    for s in np.linspace(-12.0, 12.0, 49):
        cv2.circle(img, (round((300 + s * math.cos(a)) * 16), round((180 + s * math.sin(a)) * 16)),
                   8 * 16, (220, 220, 220), -1, cv2.LINE_AA, shift=4)
    b = det.measure(_frame(img), 302.0, 181.0, 40.0, 8.0)
    assert abs(b.u - 300.0) < 0.3 and abs(b.v - 180.0) < 0.3
    assert b.length_px == pytest.approx(24.0, abs=2.5)
    assert abs(math.remainder(b.angle_rad - a, math.pi)) < 0.05
    # A shadow (the grass darkened by one factor) is not a ball.
    img = bg.copy()
    cv2.circle(img, (400, 100), 12, tuple(int(0.55 * c) for c in (50, 120, 60)), -1)
    assert det.measure(_frame(img), 400.0, 100.0, 30.0, 10.0) is None


def test_detector_finds_a_shaded_ball_and_refuses_a_ghost():
    scene = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(640, 360))
    det = BallDetector(scene.cameras[0], GOAL)
    grass = (50, 120, 60)
    bg = np.zeros((360, 640, 3), np.uint8)
    bg[:] = grass
    det.initialise([_frame(bg)] * 3)
    # A ball lit from the upper right, its lower left side fading into the grass (a shading
    # ramp across the disc, anti-aliased at 1/16 px): its middle is where the disc is, not
    # where the bright part is.
    cx, cy, r = 400.1, 100.9, 15.0
    yy, xx = np.mgrid[0:360, 0:640].astype(float)
    inside = np.clip(r + 0.5 - np.hypot(xx - cx, yy - cy), 0.0, 1.0)
    light = np.clip(0.5 + 0.5 * ((xx - cx) - (yy - cy)) / (r * math.sqrt(2.0)), 0.0, 1.0)
    ball = np.array([225.0, 225.0, 225.0])
    dark = np.array(grass, float) * 0.9 + 12.0
    colour = dark[None, None] + light[..., None] * (ball - dark)[None, None]
    img = (bg * (1.0 - inside[..., None]) + colour * inside[..., None]).round().astype(np.uint8)
    b = det.measure(_frame(img), cx + 2.0, cy - 1.0, 40.0, r)
    # (The blob's own outline, thresholded, puts it 0.44 px towards the light; the edge
    # located half way from the grass to the ball, 0.13 px.)
    assert math.hypot(b.u - cx, b.v - cy) < 0.25
    # A background taken with a ball lying there, and a frame without it: the ball's ghost
    # (the frame is just grass there) is no ball.
    det.initialise([_frame(img)] * 3)
    assert det.measure(_frame(bg), cx, cy, 40.0, r) is None
    assert det.search(_frame(bg)) == []


def _lambert_ball(bg, cx, cy, r, sun, dark, ss=4):
    # A sphere of radius r px seen along +z (image x right, y down), lit by a sun in the unit
    # direction ``sun`` (towards it): the colour from ``dark`` (unlit) to white by the
    # cosine of the sun's angle (gamma 2.2), anti-aliased over ss x ss samples a pixel.
    img = bg.astype(np.float64).copy()
    x0, y0 = int(cx - r) - 2, int(cy - r) - 2
    n = int(2 * r) + 5
    yy, xx = (np.mgrid[0:n * ss, 0:n * ss] + 0.5) / ss - 0.5
    nx, ny = (xx + x0 - cx) / r, (yy + y0 - cy) / r
    rho2 = nx * nx + ny * ny
    s = np.asarray(sun, float) / np.linalg.norm(sun)
    nz = -np.sqrt(np.clip(1.0 - rho2, 0.0, 1.0))
    shade = np.clip(nx * s[0] + ny * s[1] + nz * s[2], 0.0, 1.0) ** (1.0 / 2.2)
    colour = dark + shade[..., None] * (np.array([225.0, 225.0, 225.0]) - dark)
    patch = np.where((rho2 < 1.0)[..., None], colour, img[y0:y0 + n, x0:x0 + n].repeat(
        ss, 0).repeat(ss, 1))
    img[y0:y0 + n, x0:x0 + n] = patch.reshape(n, ss, n, ss, 3).mean(axis=(1, 3))
    return img.round().astype(np.uint8)


@pytest.mark.parametrize("sun, r, dark_of_grass, old_px, new_px", [
    # Lit from the upper right and a little from the camera's side; the shaded lower left
    # fades part way into the grass: the blob's edge there lies inside the silhouette.
    ((1.0, -1.0, -0.5), 10.0, (0.6, 45.0), 0.55, 0.35),
    # Lit from the right across the line of sight (half the ball lit), the shaded half
    # almost the grass's colour: only the lit half is a blob.
    ((1.0, 0.0, 0.0), 14.0, (0.9, 12.0), 1.5, 1.2)])
def test_edge_fit_of_a_shaded_ball_counts_its_lit_side(sun, r, dark_of_grass, old_px, new_px):
    # The disc of the ball's radius fitted to the located edge is pulled towards the light
    # by the shaded side's edge points (found inside the silhouette, where the shading
    # fades into the grass); told the lit side from the blob's brightness, the refit is not.
    import vision._detect as detect

    scene = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(640, 360))
    det = BallDetector(scene.cameras[0], GOAL)
    grass = np.array((50.0, 120.0, 60.0))
    bg = np.zeros((360, 640, 3), np.uint8)
    bg[:] = grass
    det.initialise([_frame(bg)] * 3)
    cx, cy = 320.3, 180.6
    img = _lambert_ball(bg, cx, cy, r, sun, grass * dark_of_grass[0] + dark_of_grass[1])
    light = np.array(sun[:2]) / math.hypot(*sun[:2])

    def error(b):
        assert b is not None and b.edge_fit
        return np.array([b.u - cx, b.v - cy])

    # The radius known (a ball followed by two cameras), and not known (no refit).
    new = error(det.measure(_frame(img), cx + 1.0, cy - 1.0, 40.0, r, radius_sigma_px=0.05))
    old = error(det.measure(_frame(img), cx + 1.0, cy - 1.0, 40.0, r))
    assert old @ light > old_px  # (the first fit alone: towards the light)
    assert math.hypot(*new) < new_px
    # A radius known no better than the refit's bound: the first fit stands.
    loose = error(det.measure(_frame(img), cx + 1.0, cy - 1.0, 40.0, r,
                              radius_sigma_px=2.0 * detect.LIT_REFIT_RADIUS_SIGMA_PX))
    np.testing.assert_allclose(loose, old, atol=1e-9)


def test_edge_fit_keeps_the_streak_within_the_motion():
    # Edge points on the upper arc of a circle only (the lower side hidden): a streak of the
    # ball's radius along the vertical fits them as well as the disc does, its middle moved
    # down by half its length, so the start's length (a blob stretched by what is attached)
    # stays. The ball's motion bounds it: held at zero (a ball at rest) the disc is exact,
    # at 2 px the middle is at most 1 px off.
    cx, cy, r = 50.3, 40.7, 10.0
    a = np.radians(np.linspace(-190.0, 10.0, 40))
    pts = np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)
    start = (cx + 0.5, cy + 3.0)
    free = enclosing_fit(pts, start, math.pi / 2, 6.0, r, 0.4, robust="tukey", iterations=4,
                         inward_px=0.0)
    assert free[1] - cy > 2.5
    for bound, off in ((0.0, 1e-3), (2.0, 1.0 + 1e-3)):
        fit = enclosing_fit(pts, start, math.pi / 2, 6.0, r, 0.4, robust="tukey", iterations=4,
                            inward_px=0.0, max_length_px=bound)
        assert fit[2] <= bound + 1e-9 and abs(fit[0] - cx) < 1e-3 and abs(fit[1] - cy) <= off
        assert fit[3] == pytest.approx(r, abs=0.03)


def _detector_on_grass(size):
    """A detector of the shot scene's camera (seed 1) at ``size`` whose background is plain
    grass; returns it, the grass colour and the background image."""
    cam = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=size).cameras[0]
    det = BallDetector(cam, GOAL)
    grass = np.array((50.0, 120.0, 60.0))
    bg = np.zeros((size[1], size[0], 3), np.uint8)
    bg[:] = grass.astype(np.uint8)
    det.initialise([_frame(bg)] * 3)
    return det, grass, bg


def test_detector_places_a_ball_at_rest_with_a_boot_against_it():
    # A still ball (anti-aliased disc, lit from the upper right) with a dark boot against its
    # lower left: the blob's moments make a streak of it, 13 px long; the fit free to keep
    # that streak puts the centre 4-5 px towards the boot. The tracker's bound for a ball at
    # rest (no streak) leaves the disc through the ball's own edge.
    det, grass, _ = _detector_on_grass((640, 360))
    r, cx, cy = 12.0, 400.26, 100.9
    yy, xx = np.mgrid[0:360, 0:640].astype(float)
    boot = np.clip((1.0 - np.hypot((xx - cx + 0.9 * r) / (0.9 * r),
                                   (yy - cy - 0.9 * r) / (0.45 * r))) * 8.0, 0.0, 1.0)[..., None]
    ground = grass * (1.0 - boot) + np.array((35.0, 30.0, 30.0)) * boot
    inside = np.clip(r + 0.5 - np.hypot(xx - cx, yy - cy), 0.0, 1.0)[..., None]
    light = np.clip(((xx - cx) - (yy - cy)) / math.sqrt(2.0) / (0.6 * r) + 1.0 / 0.6, 0.0,
                    1.0)[..., None]
    colour = grass + light * (225.0 - grass)
    img = (ground * (1.0 - inside) + colour * inside).round().astype(np.uint8)
    b = det.measure(_frame(img), cx + 2.0, cy - 1.0, 40.0, r)
    assert math.hypot(b.u - cx, b.v - cy) > 3.0 and b.length_px > 8.0
    b = det.measure(_frame(img), cx + 2.0, cy - 1.0, 40.0, r, max_length_px=0.0)
    assert b.edge_fit and b.length_px == 0.0 and math.hypot(b.u - cx, b.v - cy) < 0.8


def test_detector_places_a_ball_on_the_ground_without_the_shade_beside_it(monkeypatch):
    # A ball on the ground, its lower half hugged by a fringe 3 px wide darker than the grass
    # and of another colour (the contact's shade, its shadow's edge, the chroma compression
    # smears out of the ball): the edge located there is outside the silhouette and the centre
    # comes out 1 px low. Where the ball is on the ground the edge seen against the ground
    # beside it is left out; in the air (the same fringe, 1 m up) nothing is.
    import vision._detect as detect

    det, grass, bg = _detector_on_grass((1280, 720))
    cam = det.camera
    reaches = (detect.GROUND_REACH_RADII, 0.0)
    for centre, on_ground in (([0.5, -0.3, R], True), ([-1.5, -2.0, R], True),
                              ([0.5, -0.3, 1.0], False)):
        p = np.array(centre)[None]
        (cx, cy), r = project(cam, p)[0], float(apparent_radius_px(cam, p, R)[0])
        x0, y0 = int(cx) - 60, int(cy) - 60
        yy, xx = np.mgrid[y0:y0 + 120, x0:x0 + 120].astype(float)
        d = np.hypot(xx - cx, yy - cy)
        inside = np.clip(r + 0.5 - d, 0.0, 1.0)[..., None]
        fringe = (np.clip(r + 3.5 - d, 0.0, 1.0) * (yy > cy + 0.3 * r))[..., None]
        ground = grass * (1.0 - fringe) + np.array((45.0, 70.0, 50.0)) * fringe
        img = bg.copy()
        img[y0:y0 + 120, x0:x0 + 120] = (ground * (1.0 - inside) + 215.0 * inside).round()
        errors = []
        for reach in reaches:
            monkeypatch.setattr(detect, "GROUND_REACH_RADII", reach)
            b = det.measure(_frame(img), cx + 1.0, cy - 1.0, 40.0, r, max_length_px=0.0)
            assert b.edge_fit
            errors.append(math.hypot(b.u - cx, b.v - cy))
        if on_ground:
            assert errors[0] < 0.25 and errors[1] > 0.7
        else:
            assert errors[0] == errors[1]


def test_detector_follows_the_light_of_the_whole_frame(monkeypatch):
    # The light drops by a quarter between the background and the frame (a cloud, the
    # camera's gain): a dim ball 45 grey levels over mown grass in the background's light is
    # then only 10 over the background, under the threshold, unless the background is taken
    # in the frame's light.
    import vision._detect as detect

    scene = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(640, 360))
    det = BallDetector(scene.cameras[0], GOAL)
    bg = np.zeros((360, 640, 3), np.float64)
    bg[:] = (50, 120, 60)
    bg[(np.arange(360) // 40) % 2 == 1] *= 1.15  # mowing stripes
    det.initialise([_frame(bg.round().astype(np.uint8))] * 3)
    cx, cy, r = 300.3, 170.6, 10.0
    yy, xx = np.mgrid[0:360, 0:640].astype(float)
    inside = np.clip(r + 0.5 - np.hypot(xx - cx, yy - cy), 0.0, 1.0)[..., None]
    lit = bg * (1.0 - inside) + np.array([110.0, 160.0, 110.0]) * inside
    dim = _frame((0.75 * lit).round().astype(np.uint8))
    assert det.gain(dim) == pytest.approx(0.75, abs=0.01)
    b = det.measure(dim, cx + 2.0, cy - 1.0, 30.0, r)
    assert b is not None and math.hypot(b.u - cx, b.v - cy) < 0.3
    assert b.radius_px == pytest.approx(r, abs=1.5)
    found = det.search(dim)
    assert len(found) == 1 and math.hypot(found[0].u - cx, found[0].v - cy) < 1.0
    # Taken against the background as it is, the frame is all foreground and the ball lost.
    monkeypatch.setattr(detect, "GAIN_TOLERANCE", 1e6)
    det._gain_key = None
    b = det.measure(dim, cx + 2.0, cy - 1.0, 30.0, r)
    assert b is None or math.hypot(b.u - cx, b.v - cy) > 0.3 or abs(b.radius_px - r) > 1.5
    assert not any(math.hypot(f.u - cx, f.v - cy) < 1.0 for f in det.search(dim))


def test_a_disc_showing_the_background_alone_is_told_from_any_ball_in_it():
    # What a second camera says of a lone camera's point: nothing there (background, in the
    # frame's light), or something (a ball, a faint blurred one, one of the grass's
    # brightness but another colour); and nothing at all where it cannot tell (the image's
    # edge, behind a post).
    scene = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(640, 360))
    det = BallDetector(scene.cameras[0], GOAL)
    rng = np.random.default_rng(4)
    bg = np.zeros((360, 640, 3), np.float64)
    bg[:] = (50, 120, 60)
    bg[(np.arange(360) // 40) % 2 == 1] *= 1.15  # mowing stripes
    det.initialise([_frame(np.clip(bg + rng.normal(0, 2, bg.shape), 0, 255).astype(np.uint8))
                    for _ in range(3)])

    def frame(img, gain=1.0):
        noisy = gain * img + rng.normal(0, 2, img.shape)
        return _frame(np.clip(noisy, 0, 255).round().astype(np.uint8))

    cx, cy, r = 300.3, 170.6, 10.0
    assert det.shows_background(frame(bg), cx, cy, r)
    assert det.shows_background(frame(bg, 0.75), cx, cy, r, 2 * r)  # a cloud: still nothing
    yy, xx = np.mgrid[0:360, 0:640].astype(float)

    def with_ball(rgb, share=1.0, along_px=0.0):
        # The ball's disc (swept ``along_px`` across the image) covering ``share`` of each
        # pixel it passes over in the exposure.
        d = np.hypot(np.maximum(np.abs(xx - cx) - along_px / 2, 0.0), yy - cy)
        inside = share * np.clip(r + 0.5 - d, 0.0, 1.0)[..., None]
        return bg * (1.0 - inside) + np.asarray(rgb, float) * inside

    assert not det.shows_background(frame(with_ball((220, 220, 220))), cx, cy, r)
    # A streak: the ball 80 px across the exposure, a fifth of it over each pixel.
    assert not det.shows_background(frame(with_ball((220, 220, 220), 0.2, 80.0)), cx, cy, r)
    # Faded by compression into the grass, 10 grey levels over it (under the detector's
    # threshold of 12): still something.
    assert not det.shows_background(frame(with_ball((220, 220, 220), 0.08)), cx, cy, r)
    # Of the grass's luma but red: its colour tells it.
    b, g, _ = bg[170, 300]
    y_grass = float(np.dot(bg[170, 300], (0.114, 0.587, 0.299)))  # BT.601, as OpenCV's BGR2YUV
    red = (b, 0.5 * g, (y_grass - 0.114 * b - 0.587 * 0.5 * g) / 0.299)
    assert not det.shows_background(frame(with_ball(red)), cx, cy, r)
    # Only a part of the disc on the ball (the point's error widens it): still something.
    assert not det.shows_background(frame(with_ball((220, 220, 220))), cx + 25, cy, r, 2 * r)
    assert not det.shows_background(frame(bg), 5.0, cy, r)  # not wholly in the image
    rows, cols = np.nonzero(det.frame_mask)
    i = len(rows) // 2
    u, v = cols[i] + 0.5, rows[i] + 0.5
    assert det.frame_mask[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2].all()
    assert not det.shows_background(frame(bg), u, v, 2.0)  # behind a post or the bar


def test_background_median_removes_a_moving_ball():
    scene = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(320, 180))
    det = BallDetector(scene.cameras[0], GOAL)
    bg = np.zeros((180, 320, 3), np.uint8)
    bg[:] = (50, 120, 60)
    frames = []
    for k in range(5):
        img = bg.copy()
        cv2.circle(img, (40 + 50 * k, 90), 6, (230, 230, 230), -1)
        frames.append(_frame(img, k))
    det.initialise(frames)
    assert np.abs(det.bg_y - cv2.cvtColor(bg, cv2.COLOR_BGR2YUV)[:, :, 0]).max() <= 2
    found = det.search(frames[2])
    assert len(found) == 1 and abs(found[0].u - 140) < 1.0


def test_detector_does_not_take_a_post_for_the_ball_edge():
    # A ball behind a post (white, like the ball), its centre hidden: what is seen of it is a
    # sliver on either side of the post, which the blob's outline runs along, and that end
    # passes the edge test (ball inside, background outside) without being the ball's edge.
    # Its centre (off by most of the radius) must not be claimed to a pixel: whatever is
    # reported, the error is within three of its standard errors. The same ball wholly in
    # view beside the post is measured to a fraction of a pixel.
    cam = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(640, 360)).cameras[0]
    det = BallDetector(cam, GOAL)
    grass, white = (50, 120, 60), (225, 225, 225)
    tubes = _frame_tubes(cam, GOAL)
    row = 220
    left = int(np.nonzero(tubes[row])[0].min())
    bg = np.zeros((360, 640, 3), np.uint8)
    bg[:] = grass
    bg[tubes > 0] = white
    det.initialise([_frame(bg)] * 3)
    r = 12.0
    yy, xx = np.mgrid[0:360, 0:640].astype(float)
    for cx in (left + 4.3, left + 6.8, left - 14.6):
        cy = row + 0.4
        inside = np.clip(r + 0.5 - np.hypot(xx - cx, yy - cy), 0.0, 1.0)[..., None]
        img = (bg * (1.0 - inside) + np.array(white, float) * inside).round().astype(np.uint8)
        img[tubes > 0] = white  # the post in front
        b = det.measure(_frame(img), cx + 1.0, cy - 1.0, 30.0, r)
        error = math.hypot(b.u - cx, b.v - cy)
        if cx > left:
            assert error < 3.0 * b.sigma_px
        else:
            assert error < 0.3 and b.sigma_px < 1.5


def _ray_cast(cam, ball_m, sun, box, ss=4):
    # The goal frame (white cylinders: the posts from the ground to the bar, the bar between
    # the posts' outer sides), the grass, and a Lambertian ball (None: none) lit by a sun in
    # the unit direction ``sun`` (pitch frame), each ray of ss x ss a pixel meeting the
    # nearest; over ``box`` (x0, y0, x1, y1) px, grass elsewhere. Returns the BGR image and
    # the share of the ball's rays that a part of the frame meets first.
    grass, white = np.array((50.0, 120.0, 60.0)), np.array((225.0, 225.0, 225.0))
    x0, y0, x1, y1 = box
    img = np.tile(grass, (cam.height, cam.width, 1))
    acc = np.zeros((y1 - y0, x1 - x0, 3))
    c = cam.centre_m
    sun = np.asarray(sun, float) / np.linalg.norm(sun)
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(float)
    on_ball = hidden = 0

    def cylinder(o, d, r):  # the nearest t > 0 where o + t d (2-D) meets a circle about 0
        a, b, k = (d * d).sum(1), 2.0 * (d @ o), o @ o - r * r
        disc = b * b - 4.0 * a * k
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * np.maximum(a, 1e-12))
        return np.where((disc > 0.0) & (t > 0.0), t, np.inf)

    for oy in (np.arange(ss) + 0.5) / ss - 0.5:
        for ox in (np.arange(ss) + 0.5) / ss - 0.5:
            d = pixel_rays(cam, np.stack([xs.ravel() + ox, ys.ravel() + oy], axis=1))
            frame_t = np.full(len(d), np.inf)
            for ax, ay in GOAL.post_axes_xy_m:
                t = cylinder(c[:2] - (ax, ay), d[:, :2], GOAL.post_radius_m)
                z = c[2] + t * d[:, 2]
                frame_t = np.minimum(frame_t, np.where((z >= 0.0) & (z <= GOAL.top_m), t, np.inf))
            by, bz = GOAL.bar_axis_yz_m
            t = cylinder(c[1:] - (by, bz), d[:, 1:], GOAL.post_radius_m)
            x = c[0] + t * d[:, 0]
            frame_t = np.minimum(frame_t, np.where(np.abs(x) <= GOAL.outer_half_width_m, t,
                                                   np.inf))
            col = np.where(np.isfinite(frame_t)[:, None], white, grass)
            if ball_m is not None:
                o = c - ball_m
                b, k = d @ o, o @ o - R * R
                disc = b * b - k
                t = np.where(disc > 0.0, -b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
                seen = np.isfinite(t) & (t < frame_t)
                on_ball += int(np.isfinite(t).sum())
                hidden += int((np.isfinite(t) & ~seen).sum())
                n = (c + t[seen, None] * d[seen] - ball_m) / R
                col[seen] = (0.3 + 0.7 * np.clip(n @ sun, 0.0, 1.0))[:, None] * white
            acc += col.reshape(acc.shape)
    img[y0:y1, x0:x1] = acc / (ss * ss)
    return img.round().astype(np.uint8), hidden / max(on_ball, 1)


def _measured_ray_cast(cam, ball_m):
    # The ball ray-cast at ``ball_m`` (a box of 120 px about it, lit from above) measured by
    # a detector whose background is the same view without it, the prediction 1.8 px off and
    # its radius known to 0.05 px (two cameras): its blob, its centre's error (px) and the
    # share of the ball the frame hides.
    u, v = project(cam, ball_m[None])[0]
    r = pinhole_radius_px(cam, ball_m, R)
    box = (int(u) - 60, int(v) - 60, int(u) + 60, int(v) + 60)
    sun = (0.4, -0.3, 0.8)
    det = BallDetector(cam, GOAL)
    det.initialise([_frame(_ray_cast(cam, None, sun, box)[0])] * 3)
    img, share = _ray_cast(cam, ball_m, sun, box)
    b = det.measure(_frame(img), u + 1.5, v - 1.0, 30.0, r, radius_sigma_px=0.05)
    return b, math.hypot(b.u - u, b.v - v), share


@pytest.mark.parametrize("offset_radii, height_m, hidden_share", [
    (0.9, 1.0, (0.25, 0.4)), (0.6, 1.0, (0.45, 0.6)), (0.3, 1.0, (0.6, 0.75)),
    (0.45, 2.0, (0.5, 0.7))])
def test_detector_places_a_ball_behind_the_near_post_by_the_arc_it_sees(
        offset_radii, height_m, hidden_share):
    # Seen along the goal line (the line rig's camera 0, nominal pose), a ball 1.5 m beyond
    # the near post, moved across the line of sight by a fraction of its radius: the post
    # hides a third to three quarters of its disc (ray-cast, lit from above, its underside
    # shaded). What is seen is an arc of its outline and a chord along the post's edge; the
    # disc of the radius its depth gives, fitted to the arc alone, places it. (Main put the
    # least hidden 2.8 px off, its streak slid along the chord, and the others at the
    # blob's centroid, 6.6 px off or more at a stated 50 px or more: its fit from the
    # centroid, beyond the fit's reach from the centre, was refused.)
    cam = camera_rig(GOAL, 2, 240.0, (1280, 720), jitter=0.0)[0]
    c = cam.centre_m
    ax, ay = min(GOAL.post_axes_xy_m, key=lambda a: math.hypot(a[0] - c[0], a[1] - c[1]))
    post = np.array([ax, ay, height_m])
    ray = (post - c) / np.linalg.norm(post - c)
    across = np.cross(ray, (0.0, 0.0, 1.0))
    ball = post + 1.5 * ray + offset_radii * R * across / np.linalg.norm(across)
    b, error, share = _measured_ray_cast(cam, ball)
    assert hidden_share[0] < share < hidden_share[1]
    assert b.edge_fit and error < 0.5 and error < b.sigma_px


def test_detector_places_a_ball_behind_the_bar_before_the_far_post():
    # Seen along the goal line from above (the line rig's camera 0), a ball just off the bar
    # in the middle of the goal: the bar before it hides half its disc, and the far post's
    # image (the bar's and the post's images overlap there) lies behind it. The bar's edge
    # across the ball lies inside the frame's image drawn as one, where no outline of it was:
    # each part's own outline, told by its depth, leaves the bar's out and keeps the far
    # post's, which the ball's edge runs along. (Main: 5.4 px off, at a stated 45 px.)
    cam = camera_rig(GOAL, 2, 240.0, (1280, 720), jitter=0.0)[0]
    ball = np.array([-math.copysign(0.38, cam.centre_m[0]), -0.15, 2.30])
    b, error, share = _measured_ray_cast(cam, ball)
    assert 0.4 < share < 0.6
    assert b.edge_fit and error < 0.5 and error < b.sigma_px


def test_detector_does_not_place_a_lit_cap_as_the_whole_ball():
    # A ball under a low sun: the upper part lit, the rest as dark as the grass (no edge to
    # see). The cap's blob is thin and wide; a disc fitted to its outline with the ball's
    # radius held softly shrinks to the cap and explains it, centred on the cap, not on the
    # ball. Whatever is reported, the centre's error is within three standard errors.
    cam = make_scene("shot", seed=1, cams=1, fps=240.0, image_size=(640, 360)).cameras[0]
    det = BallDetector(cam, GOAL)
    bg = np.zeros((360, 640, 3), np.uint8)
    bg[:] = (50, 120, 60)
    det.initialise([_frame(bg)] * 3)
    r, cx, cy = 12.0, 480.3, 120.6
    yy, xx = np.mgrid[0:360, 0:640].astype(float)
    for terminator in (0.0, 2.0, 13.0):  # below the centre, px (13: the whole ball lit)
        inside = np.clip(r + 0.5 - np.hypot(xx - cx, yy - cy), 0.0, 1.0)
        lit = (inside * np.clip(cy + terminator - yy + 0.5, 0.0, 1.0))[..., None]
        img = (bg * (1.0 - lit) + 225.0 * lit).round().astype(np.uint8)
        b = det.measure(_frame(img), cx + 1.0, cy - 1.0, 30.0, r)
        assert math.hypot(b.u - cx, b.v - cy) < 3.0 * b.sigma_px
        if terminator > r:
            assert math.hypot(b.u - cx, b.v - cy) < 0.3 and b.edge_fit



def test_a_faint_ghost_with_a_soft_edge_is_told_at_any_size():
    # The background's ghost of a ball that was rolling when it was taken (the median of
    # its frames): faint, its edge fading over a third of its radius. The blob (where the
    # frame, plain grass, differs from the background by the detector's threshold) is the
    # ghost when the background, not the frame, holds a ball-like contrast against a ring
    # round it. That ring must lie outside the fading edge: one or two pixels out, right for
    # a small blob, is still on the edge of a large one (a 1920x1080 camera's ghost of the
    # ball's start, followed as the ball: benchmarks/README.md). The same faint ball in the
    # frame, the background plain, is no ghost.
    from vision._detect import _is_ghost
    from vision._video import Frame

    h, w = 200, 240
    grass = np.array([90.0, 120.0, 130.0])  # Y, U, V
    ball = np.array([117.0, 120.0, 130.0])  # a faint ghost: 27 grey levels over the grass
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    for r in (12.0, 27.0):
        fade = np.clip((r - np.hypot(xx - 120.3, yy - 100.6)) / (0.33 * r) + 0.5, 0.0, 1.0)
        planes = [(grass[k] + fade * (ball[k] - grass[k])).round().astype(np.uint8)
                  for k in range(3)]
        ghost = [planes[0], planes[1][::2, ::2].copy(), planes[2][::2, ::2].copy()]
        plain = [np.full((h, w), grass[0], np.uint8), np.full((h // 2, w // 2), grass[1],
                 np.uint8), np.full((h // 2, w // 2), grass[2], np.uint8)]
        filled = (np.abs(planes[0].astype(float) - grass[0]) >= 14.0).astype(np.uint8)
        ys, xs = np.nonzero(filled)
        y0, x0 = ys.min() - 3, xs.min() - 3
        box = filled[y0:ys.max() + 4, x0:xs.max() + 4].copy()

        def frame(p):
            return Frame(0, 0, 0.0, p[0], p[1], p[2], 0.0)

        assert _is_ghost(frame(plain), ghost, box, x0, y0), r
        assert not _is_ghost(frame(ghost), plain, box, x0, y0), r
