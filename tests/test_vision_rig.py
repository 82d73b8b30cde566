"""Camera rigs: what the goal frame hides of the goal plane, the same kick on either rig."""

import numpy as np
import pytest

from vision import GoalFrame, camera_rig, frame_clearance_m, project

GOAL = GoalFrame.from_preset("football")
R = GOAL.ball_radius_m
RP = GOAL.post_radius_m


def _crossing_plane(z_max):
    # Ball centres where the whole ball has just crossed (y = r), across the mouth.
    xs = np.linspace(-GOAL.width_m / 2 + R, GOAL.width_m / 2 - R, 61)
    zs = np.linspace(R, z_max, 21)
    return np.array([(x, R, z) for x in xs for z in zs])


def test_frame_clearance_closed_forms():
    (px, py), _ = GOAL.post_axes_xy_m
    # A sight line through the post's axis at 1 m: the post covers the ball's centre.
    c = np.array([px, py - 6.0, 1.0])
    p = np.array([[px, py + 0.5, 1.0]])
    np.testing.assert_allclose(frame_clearance_m(GOAL, c, p), [-(RP + R)], atol=1e-9)
    # Parallel to the post, 0.4 m beside its axis (and far from the bar): 0.4 - rp - r.
    c = np.array([px + 0.4, py - 6.0, 0.5])
    p = np.array([[px + 0.4, py + 6.0, 0.5]])
    np.testing.assert_allclose(frame_clearance_m(GOAL, c, p), [0.4 - RP - R], atol=1e-9)
    # A ball centre 1 m straight below the bar's axis seen from in front at its own height:
    # the bar passes 1 m above the sight line.
    by, bz = GOAL.bar_axis_yz_m
    c = np.array([0.0, -8.0, bz - 1.0])
    p = np.array([[0.0, by + 0.3, bz - 1.0]])
    np.testing.assert_allclose(frame_clearance_m(GOAL, c, p), [1.0 - RP - R], atol=1e-9)


def _post_strip_m(points, centre):
    # Where the near post hides a ball centre at y = r from a camera in front, beyond that
    # post: the horizontal sight line leaves the ball at angle theta to the line, and passes
    # the post's axis at |(rp + r) cos(theta) - d sin(theta)| (d: the centre's distance from
    # the axis along x), so the post reaches into the ball while d < (rp + r) cot(theta / 2).
    (ax, ay) = GOAL.post_axes_xy_m[int(centre[0] > 0)]
    d = np.abs(points[:, 0] - ax)
    theta = np.arctan2(points[:, 1] - centre[1], np.abs(centre[0] - points[:, 0]))
    assert ay == -RP and np.allclose(points[:, 1], R)
    return d, (RP + R) / np.tan(theta / 2)


@pytest.mark.parametrize("seed", range(6))
def test_corners_rig_sees_the_goal_plane_past_the_posts(seed):
    # Below the band just under the bar (which any camera above the bar and in front sees
    # behind the bar), every ball centre on the crossing plane is clear of the frame in at
    # least one camera, and in each camera wherever the closed form puts it beyond the
    # strip its near post hides.
    z_max = GOAL.height_m - R - 0.15
    points = _crossing_plane(z_max)
    cams = camera_rig(GOAL, 2, 240.0, rng=np.random.default_rng(seed), rig="corners")
    clear = np.array([frame_clearance_m(GOAL, c.centre_m, points) > 0 for c in cams])
    assert clear.any(axis=0).all()
    for c, ok in zip(cams, clear, strict=True):
        assert c.centre_m[1] < 0 and c.centre_m[2] > GOAL.top_m
        d, strip = _post_strip_m(points, c.centre_m)
        assert ok[d > strip + 1e-6].all()
        low = points[:, 2] < 1.0  # there the sight line passes the post below its top
        assert not ok[low & (d < strip - 1e-3)].any()
        # 0.4-0.7 m from the post's axis: the cameras stand 25-45 degrees off the line there.
        assert (~ok & low).any() and strip[~ok & low].max() < 0.75
    # The whole mouth (the posts' bases and the bar's ends) is in both images.
    corners = np.array([(sx * GOAL.outer_half_width_m, 0.0, z) for sx in (-1, 1)
                        for z in (0.0, GOAL.top_m)])
    for c in cams:
        uv = project(c, corners)
        assert ((uv >= 0) & (uv <= np.array(c.image_size) - 1)).all()


def test_line_rig_camera_zero_sees_the_plane_behind_its_near_post():
    # The default rig's camera 0 stands near the plane: in most poses its near post covers
    # much of the plane's image (Round 6's slivers); the corners rig's cameras never do.
    z_max = GOAL.height_m - R - 0.15
    points = _crossing_plane(z_max)
    hidden = {}
    for rig in ("line", "corners"):
        hidden[rig] = [np.mean(frame_clearance_m(
            GOAL, camera_rig(GOAL, 2, 240.0, rng=np.random.default_rng(s), rig=rig)[0]
            .centre_m, points) <= 0) for s in range(10)]
    assert max(hidden["line"]) > 0.5
    assert max(hidden["corners"]) < 0.12


def test_either_rig_draws_the_same_random_numbers():
    # The scene draws the kick and the look before the cameras and the decoys after them: a
    # rig that draws the same numbers keeps a seed's kick, look and decoys.
    a, b = np.random.default_rng(501), np.random.default_rng(501)
    line = camera_rig(GOAL, 2, 240.0, rng=a)
    corners = camera_rig(GOAL, 2, 240.0, rng=b, rig="corners")
    assert a.bit_generator.state == b.bit_generator.state
    assert not np.allclose(line[0].centre_m, corners[0].centre_m)
    with pytest.raises(ValueError, match="valid rigs are line, corners"):
        camera_rig(GOAL, 2, 240.0, rig="nope")


@pytest.mark.parametrize("rig", ["line", "corners"])
def test_a_rig_at_another_image_size_sees_the_same_view(rig):
    # benchmarks/bench_judge.py's group 2cam-240-1080p compares the same kicks at 1920x1080
    # and 1280x720: the same seed must give the same poses and lenses, the image scaled
    # (a point's pixel 1.5 times as far from the image's centre, pixel centres at (w-1)/2).
    small = camera_rig(GOAL, 2, 240.0, (1280, 720), np.random.default_rng(7), rig=rig)
    large = camera_rig(GOAL, 2, 240.0, (1920, 1080), np.random.default_rng(7), rig=rig)
    points = np.array([(x, y, z) for x in (-3.0, 0.0, 3.5) for y in (-2.0, 0.1)
                       for z in (0.11, 1.2, 2.3)])
    for a, b in zip(small, large, strict=True):
        assert b.image_size == (1920, 1080)
        np.testing.assert_allclose(b.centre_m, a.centre_m, atol=1e-12)
        np.testing.assert_allclose(b.R, a.R, atol=1e-12)
        np.testing.assert_allclose(b.dist, a.dist, atol=1e-12)
        centre_a = np.array([639.5, 359.5])
        centre_b = np.array([959.5, 539.5])
        np.testing.assert_allclose(project(b, points) - centre_b,
                                   1.5 * (project(a, points) - centre_a), atol=1e-6)
