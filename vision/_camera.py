"""The camera model: OpenCV's pinhole projection with distortion, rays, poses.

Host-side functions use OpenCV (``cv2.projectPoints``, ``cv2.undistortPoints``,
``cv2.solvePnP``); :func:`project_jax` is the same model written in JAX for the track fit,
checked against ``cv2.projectPoints`` in the tests.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._calibration import Camera


def intrinsics(image_size: tuple[int, int], horizontal_fov_deg: float) -> np.ndarray:
    """A square-pixel intrinsic matrix with the principal point at the image centre.

    Arguments:
        image_size: ``(width, height)``, px.
        horizontal_fov_deg: horizontal field of view, degrees.

    Returns:
        The 3x3 matrix K.
    """
    width, height = image_size
    f = 0.5 * width / math.tan(math.radians(horizontal_fov_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])


def look_at(position_m, target_m, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """The pose of a camera at ``position_m`` looking at ``target_m`` (image up ~ ``up``).

    Arguments:
        position_m: camera centre in the pitch frame, m.
        target_m: the point on the optical axis, m.
        up: the pitch-frame direction that appears up in the image.

    Returns:
        ``(rvec, tvec)`` mapping pitch-frame points to camera coordinates.
    """
    position = np.asarray(position_m, float)
    forward = np.asarray(target_m, float) - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, float))
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("look_at: the viewing direction is parallel to 'up'")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])  # rows: camera x (right), y (down), z
    rvec = cv2.Rodrigues(rotation)[0].ravel()
    return rvec, -rotation @ position


def project(camera: Camera, points_m) -> np.ndarray:
    """Project pitch-frame points into the image (``cv2.projectPoints``).

    Arguments:
        camera: the camera.
        points_m: ``(N, 3)`` points, m.

    Returns:
        ``(N, 2)`` pixel coordinates.
    """
    pts = np.asarray(points_m, np.float64).reshape(-1, 1, 3)
    if pts.shape[0] == 0:
        return np.zeros((0, 2))
    px, _ = cv2.projectPoints(pts, camera.rvec, camera.tvec, camera.K, camera.dist)
    return px.reshape(-1, 2)


def depth_m(camera: Camera, points_m) -> np.ndarray:
    """Depth (camera z) of pitch-frame points, m; negative behind the camera."""
    pts = np.asarray(points_m, np.float64).reshape(-1, 3)
    return pts @ camera.R[2] + camera.tvec[2]


def pinhole_radius_px(camera: Camera, position_m, ball_radius_m: float) -> float:
    """A ball's image radius at a point, px: the focal length over its depth (at least
    0.1 m), without distortion or the cone's widening (`apparent_radius_px` has both)."""
    return camera.focal_px * ball_radius_m / max(float(depth_m(camera, position_m)[0]), 0.1)


def pixel_rays(camera: Camera, pixels) -> np.ndarray:
    """Unit directions in the pitch frame of the rays through pixels (distortion removed).

    Arguments:
        camera: the camera.
        pixels: ``(N, 2)`` pixel coordinates.

    Returns:
        ``(N, 3)`` unit vectors from the camera centre.
    """
    px = np.asarray(pixels, np.float64).reshape(-1, 1, 2)
    normalized = cv2.undistortPoints(px, camera.K, camera.dist,
                                     criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
                                               40, 1e-12)).reshape(-1, 2)
    rays_c = np.empty((len(normalized), 3))
    rays_c[:, :2] = normalized
    rays_c[:, 2] = 1.0
    rays = rays_c @ camera.R  # R^T applied to each row
    # (Each row's length as np.linalg.norm takes it, without its checks: the tracker and the
    # detector ask for a few rays many times an instant.)
    return rays / np.sqrt(np.add.reduce(rays * rays, axis=1, keepdims=True))


def apparent_radius_px(camera: Camera, centres_m, radius_m: float) -> np.ndarray:
    """Radius in pixels of a sphere's image (the mean over its silhouette), px.

    A sphere at distance d subtends a cone of half-angle asin(r/d); its silhouette is
    projected point by point (distortion included), so the figure holds off-axis too.

    Arguments:
        camera: the camera.
        centres_m: ``(N, 3)`` sphere centres, m.
        radius_m: the sphere's radius, m.

    Returns:
        ``(N,)`` radii, px (NaN for spheres behind or around the camera).
    """
    centres = np.asarray(centres_m, float).reshape(-1, 3)
    out = np.full(len(centres), np.nan)
    c = camera.centre_m
    angles = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    for i, p in enumerate(centres):
        axis = p - c
        d = np.linalg.norm(axis)
        if d <= radius_m * 1.01 or depth_m(camera, p)[0] <= 0:
            continue
        axis /= d
        helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0, 0])
        e1 = np.cross(axis, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        # Tangent points of the cone: distance sqrt(d^2 - r^2) along rays at asin(r/d).
        sin_a = radius_m / d
        cos_a = math.sqrt(1.0 - sin_a * sin_a)
        length = d * cos_a
        dirs = (cos_a * axis[None, :] + sin_a * (np.cos(angles)[:, None] * e1
                                                  + np.sin(angles)[:, None] * e2))
        rim = project(camera, c + length * dirs)
        centre_px = rim.mean(axis=0)
        out[i] = float(np.mean(np.linalg.norm(rim - centre_px, axis=1)))
    return out


class Pose(NamedTuple):
    """A camera pose found from image points.

    Attributes:
        rvec, tvec: pitch -> camera.
        rms_px: RMS reprojection error, px.
        max_px: largest reprojection error, px.
        residuals_px: per point reprojection error, px.
    """

    rvec: np.ndarray
    tvec: np.ndarray
    rms_px: float
    max_px: float
    residuals_px: np.ndarray


def solve_pose(object_points_m, image_points_px, K, dist) -> Pose:
    """Camera pose from known pitch-frame points and their image points (``cv2.solvePnP``).

    SQPnP (a global solver) gives the start; Levenberg-Marquardt refines it.

    Arguments:
        object_points_m: ``(N, 3)`` pitch-frame points, m (N >= 4, not all on one line).
        image_points_px: ``(N, 2)`` their pixel coordinates.
        K: 3x3 intrinsics; dist: distortion coefficients.

    Returns:
        The :class:`Pose`.

    Raises:
        ValueError: too few or degenerate points, or no solution in front of the camera.
    """
    obj = np.asarray(object_points_m, np.float64).reshape(-1, 3)
    img = np.asarray(image_points_px, np.float64).reshape(-1, 2)
    if len(obj) != len(img):
        raise ValueError(f"{len(obj)} goal-frame points but {len(img)} image points")
    if len(obj) < 4:
        raise ValueError(f"{len(obj)} points: the pose needs at least 4 (6 or more are better)")
    centred = obj - obj.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[1] < 1e-3:
        raise ValueError("the goal-frame points lie on one line: the pose is undetermined")
    K = np.asarray(K, np.float64)
    dist = np.asarray(dist, np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise ValueError("cv2.solvePnP found no pose for these points")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    rvec, tvec = rvec.ravel(), tvec.ravel()
    rotation = cv2.Rodrigues(rvec)[0]
    if np.any(obj @ rotation[2] + tvec[2] <= 0):
        raise ValueError("the pose puts some points behind the camera: check the point order")
    reproj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    residuals = np.linalg.norm(reproj.reshape(-1, 2) - img, axis=1)
    return Pose(rvec, tvec, float(np.sqrt(np.mean(residuals**2))), float(residuals.max()),
                residuals)


def project_jax(
    points_m: Float[Array, "N 3"],
    rotation: Float[Array, "3 3"],
    tvec: Float[Array, 3],
    K: Float[Array, "3 3"],
    dist: Float[Array, 8],
) -> Float[Array, "N 2"]:
    """OpenCV's projection (``cv2.projectPoints``) in JAX, for fits through it.

    Arguments:
        points_m: pitch-frame points, m.
        rotation, tvec: pitch -> camera.
        K: intrinsics.
        dist: ``(k1, k2, p1, p2, k3, k4, k5, k6)``, zero-padded from OpenCV's shorter forms.

    Returns:
        Pixel coordinates.
    """
    cam = points_m @ rotation.T + tvec
    z = cam[:, 2]
    x, y = cam[:, 0] / z, cam[:, 1] / z
    k1, k2, p1, p2, k3, k4, k5, k6 = (dist[i] for i in range(8))
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
    v = K[1, 1] * yd + K[1, 2]
    return jnp.stack([u, v], axis=-1)


def padded_distortion(camera: Camera) -> np.ndarray:
    """The camera's distortion coefficients padded with zeros to OpenCV's 8-term form."""
    out = np.zeros(8)
    out[: len(camera.dist)] = camera.dist
    return out


def triangulate(cameras, pixels, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """The point nearest (in the least-squares sense) to the rays through pixels.

    The midpoint method on undistorted rays, weighted: it needs no time alignment beyond
    the caller's and works for any number of cameras from two up.

    Arguments:
        cameras: the cameras, one per observation.
        pixels: ``(M, 2)`` pixel coordinates of one point, one row per camera.
        weights: optional per-ray weights (e.g. 1/σ² of the ray's distance error).

    Returns:
        ``(point_m, rms_ray_distance_m)``.
    """
    a = np.zeros((3, 3))
    b = np.zeros(3)
    origins, dirs = [], []
    for k, (cam, px) in enumerate(zip(cameras, pixels, strict=True)):
        d = pixel_rays(cam, np.asarray(px)[None])[0]
        o = cam.centre_m
        w = 1.0 if weights is None else float(weights[k])
        proj = np.eye(3) - np.outer(d, d)
        a += w * proj
        b += w * proj @ o
        origins.append(o)
        dirs.append(d)
    point = np.linalg.solve(a, b)
    dist = [np.linalg.norm((np.eye(3) - np.outer(d, d)) @ (point - o))
            for o, d in zip(origins, dirs, strict=True)]
    return point, np.asarray(dist)
