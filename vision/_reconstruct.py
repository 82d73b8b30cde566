"""3D ball positions from image blobs: triangulation, or one camera and the ball's size.

With two or more cameras the position is the weighted least-squares point nearest to the
rays through the blobs' centres; each ray is weighted by the inverse square of its lateral
error at the ball's distance (``sigma_px * depth / f``). With one camera the depth along its
ray comes from the ball's known radius (``depth = f r / radius_px``), which is far less
precise than a second ray: the covariance says so, and the physics fit then adds gravity's
known curvature to it. A prior position (the track's prediction) can stand in for the missing
depth of a camera that sees the ball alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._calibration import Camera
from ._camera import pixel_rays
from ._detect import Blob
from ._linalg import inv, solve

# The blob radius's relative error: compression and blur make it a few per cent.
RADIUS_RELATIVE_SIGMA = 0.04


@dataclass
class Point3:
    """A 3D ball position at one instant.

    Attributes:
        t_s: time, s.
        position_m: ball centre, m.
        covariance: its 3x3 covariance, m^2.
        cameras: indices of the cameras whose blobs it uses.
        ray_gap_m: the largest distance of a used ray from the point (triangulation only).
    """

    t_s: float
    position_m: np.ndarray
    covariance: np.ndarray
    cameras: tuple[int, ...]
    ray_gap_m: float = 0.0
    ray_sigma_m: float = 0.0  # the rays' expected miss from the blobs' errors, m

    @property
    def information(self) -> np.ndarray:
        """The inverse covariance (computed once)."""
        info = self.__dict__.get("_information")
        if info is None:
            info = inv(self.covariance + 1e-10 * np.eye(3))
            self.__dict__["_information"] = info
        return info

    @property
    def sigma_m(self) -> float:
        """RMS of the position's standard errors, m."""
        return float(np.sqrt(np.trace(self.covariance) / 3.0))


def _ray(camera: Camera, blob: Blob):
    d = pixel_rays(camera, np.array([[blob.u, blob.v]]))[0]
    return camera.centre_m, d


def _well_apart(dirs: np.ndarray) -> bool:
    """Whether the first two unit rays are so far from parallel that the eigenvalue test of
    `triangulate_blobs` passes whatever the others: the sum of the rays' projections is at
    least the first two's, whose least eigenvalue is 1 - |cos| of their angle, and with that
    above 1e-5 the computed eigenvalues (within ~1e-15 of the true ones, the largest at most
    the number of rays) cannot fall below the test's 1e-10 ratio. (Nearly every pair of
    rays: the eigenvalues then need not be computed.)"""
    a, b = dirs[0].tolist(), dirs[1].tolist()
    cos = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return len(dirs) <= 1000 and 1.0 - abs(cos) > 1e-5


def triangulate_blobs(cameras, blobs: dict[int, Blob], t_s: float,
                      shifts_m: dict[int, np.ndarray] | None = None,
                      shift_sigma_m: dict[int, float] | None = None) -> Point3 | None:
    """Triangulate one blob per camera (two cameras or more).

    Cameras at different frame rates, or started at different times, see the ball at
    different times: a camera's ray through the ball at its own frame time, moved by how far
    the ball goes from then to ``t_s`` (``shifts_m``), passes through the ball at ``t_s``.

    Arguments:
        cameras: all calibrated cameras.
        blobs: camera index -> its blob.
        t_s: the instant, s.
        shifts_m: camera index -> the ball's motion from that camera's frame time to
            ``t_s`` (m; none: the frames are taken at ``t_s``).
        shift_sigma_m: camera index -> that motion's standard error, m (added to the ray's
            lateral error).

    Returns:
        The :class:`Point3`, or None when the rays are (nearly) parallel.
    """
    if len(blobs) < 2:
        return None
    keys = list(blobs)
    origins = np.array([cameras[k].centre_m for k in keys])
    if shifts_m:
        origins = origins + np.array([shifts_m.get(k, np.zeros(3)) for k in keys])
    dirs = np.array([_ray(cameras[k], blobs[k])[1] for k in keys])
    projs = np.eye(3)[None] - dirs[:, :, None] * dirs[:, None, :]
    # First unweighted for the depths, then weighted by each ray's lateral error.
    a = projs.sum(axis=0)
    b = np.einsum("nij,nj->i", projs, origins)
    # Nearly parallel rays: a (symmetric, positive semi-definite) is ill-conditioned. Its
    # condition number is the ratio of its extreme eigenvalues (cheaper than an SVD).
    if not _well_apart(dirs):
        eig = np.linalg.eigvalsh(a)
        if not eig[0] > 1e-10 * eig[-1]:
            return None
    point = solve(a, b)
    depth = np.maximum(np.einsum("ni,ni->n", point - origins, dirs), 0.1)
    sigma = np.array([blobs[k].sigma_px / cameras[k].focal_px for k in keys]) * depth
    if shift_sigma_m:
        sigma = np.hypot(sigma, [shift_sigma_m.get(k, 0.0) for k in keys])
    w = 1.0 / np.maximum(sigma, 1e-5) ** 2
    a = np.einsum("n,nij->ij", w, projs)
    b = np.einsum("n,nij,nj->i", w, projs, origins)
    point = solve(a, b)
    # (Each row's length as np.linalg.norm takes it, without its checks.)
    miss = np.einsum("nij,nj->ni", projs, point - origins)
    gaps = np.sqrt(np.add.reduce(miss * miss, axis=1))
    return Point3(t_s, point, inv(a), tuple(sorted(keys)), float(gaps.max()),
                  float(np.sqrt(np.sum(sigma**2))))


def point_from_size(camera: Camera, camera_index: int, blob: Blob, radius_m: float,
                    t_s: float) -> Point3:
    """The ball centre on one camera's ray at the depth its apparent size gives.

    Arguments:
        camera: the camera.
        camera_index: its index.
        blob: the blob.
        radius_m: the ball's radius, m.
        t_s: the instant, s.

    Returns:
        The :class:`Point3` (its covariance long along the ray).
    """
    o, d = _ray(camera, blob)
    # Depth (camera z) = f r / radius; distance along the ray = depth / cos(angle to axis).
    depth = camera.focal_px * radius_m / max(blob.radius_px, 0.5)
    cos_axis = max(float(np.dot(d, camera.R[2])), 0.05)
    distance = depth / cos_axis
    point = o + distance * d
    rel = RADIUS_RELATIVE_SIGMA + 0.5 / max(blob.radius_px, 0.5)
    sigma_along = distance * rel
    if point[2] < radius_m and d[2] < -1e-6:
        # Below the ground: the blob is smaller than the ball (blur, shading, a low-contrast
        # background), so the ball is nearer: where the ray meets the plane of a ball on the
        # ground is the nearest it can be that is not underground.
        distance = (radius_m - o[2]) / d[2]
        point = o + distance * d
        sigma_along = max(sigma_along, 0.25 * distance)
    sigma_across = blob.sigma_px * distance / camera.focal_px
    covariance = (sigma_across**2 * (np.eye(3) - np.outer(d, d))
                  + sigma_along**2 * np.outer(d, d))
    return Point3(t_s, point, covariance, (camera_index,))


def point_with_prior(camera: Camera, camera_index: int, blob: Blob, prior_m: np.ndarray,
                     prior_covariance: np.ndarray, t_s: float,
                     radius_m: float | None = None) -> Point3:
    """One camera's ray combined with a prior position (the track's prediction): the ray fixes
    the two directions across it, the prior the depth along it. With ``radius_m`` (the
    ball's), a point the two put under the ground is moved along the ray to where it meets
    the plane of a ball on the ground (the ball's centre is never lower).

    Returns:
        The :class:`Point3`.
    """
    o, d = _ray(camera, blob)
    depth = max(float(np.dot(prior_m - o, d)), 0.1)
    sigma = blob.sigma_px * depth / camera.focal_px
    proj = np.eye(3) - np.outer(d, d)
    info_ray = proj / max(sigma, 1e-5) ** 2
    info_prior = inv(prior_covariance + 1e-12 * np.eye(3))
    info = info_ray + info_prior
    covariance = inv(info)
    point = covariance @ (info_ray @ o + info_prior @ prior_m)
    if radius_m is not None and point[2] < radius_m and d[2] < -1e-6:
        point = o + (radius_m - o[2]) / d[2] * d
    return Point3(t_s, point, covariance, (camera_index,))


def reprojection_px(camera: Camera, point_m: np.ndarray, blob: Blob) -> float:
    """Distance in the image between a blob's centre and a 3D point's projection, px."""
    from ._camera import project

    uv = project(camera, point_m[None])[0]
    return float(np.hypot(uv[0] - blob.u, uv[1] - blob.v))
