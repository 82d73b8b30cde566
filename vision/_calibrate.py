"""``kickopt calibrate``: a camera's pose from clicked image points of the goal frame.

The named points are features a person can click on a frame: where the posts' inner faces
meet the ground and the bar, the goal line's ends at the posts, the goal-area and penalty-area
corners, the penalty mark. Any other surveyed point can be given by its pitch-frame
coordinates. The pose comes from ``cv2.solvePnP`` (SQPnP, then Levenberg-Marquardt); input
that cannot give a trustworthy pose — too few points, unknown names, points outside the
image, all on one line, a reprojection error above the limit — is refused with one line that
says which.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ._calibration import (
    Calibration,
    CalibrationError,
    Camera,
    GoalSpec,
    calibration_from_dict,
    save_calibration,
)
from ._camera import solve_pose
from ._goal import GoalFrame


class CalibrateError(ValueError):
    """Calibration input that cannot give a pose (one line)."""


def named_points(preset: str = "football") -> dict[str, tuple[float, float, float]]:
    """The named goal-frame points of a preset, pitch frame, m.

    Posts and bar are taken at the plane of their axes (``y = -w/2``: the middle of the
    goal line), where a clicked silhouette corner lies.
    """
    g = GoalFrame.from_preset(preset)
    half, w, h = g.width_m / 2.0, g.line_width_m, g.height_m
    mid = -w / 2.0
    pts = {
        "left-post-base": (-half, mid, 0.0),
        "right-post-base": (half, mid, 0.0),
        "left-post-top": (-half, mid, h),
        "right-post-top": (half, mid, h),
        "left-bar-top": (-half - w, mid, h + w),
        "right-bar-top": (half + w, mid, h + w),
        "left-post-outer-base": (-half - w, mid, 0.0),
        "right-post-outer-base": (half + w, mid, 0.0),
    }
    if preset == "football":
        area, box, mark = 5.5, 16.5, 11.0
        pts.update({
            "left-goal-area-line": (-half - area, -w / 2, 0.0),
            "right-goal-area-line": (half + area, -w / 2, 0.0),
            "left-goal-area-corner": (-half - area, -area, 0.0),
            "right-goal-area-corner": (half + area, -area, 0.0),
            "left-penalty-area-corner": (-half - box, -box, 0.0),
            "right-penalty-area-corner": (half + box, -box, 0.0),
            "penalty-mark": (0.0, -mark, 0.0),
        })
    else:
        pts.update({"penalty-mark": (0.0, -6.0, 0.0), "second-penalty-mark": (0.0, -10.0, 0.0)})
    return pts


def _read_json(path, what: str):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CalibrateError(f"{what} {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrateError(f"{what} {path}: cannot read it ({exc})") from None
    except json.JSONDecodeError as exc:
        raise CalibrateError(f"{what} {path}: not JSON ({exc.msg} at line {exc.lineno})") \
            from None


def _xy(value, where: str) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise CalibrateError(f"{where} must be [u, v], two finite numbers (pixels)")
    return float(value[0]), float(value[1])


def read_points(path, preset: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Named or surveyed points and their image positions from a points file.

    Returns:
        ``(names, world (N, 3), image (N, 2))``.
    """
    obj = _read_json(path, "points")
    known = named_points(preset)
    entries = []
    if isinstance(obj, dict) and "points" in obj:
        items = obj["points"]
        if not isinstance(items, list):
            raise CalibrateError(f"points {path}: 'points' must be a list")
        for i, item in enumerate(items):
            if not isinstance(item, dict) or "image" not in item:
                raise CalibrateError(f"points {path}: points[{i}] needs 'image' and a 'name' "
                                     f"or 'world'")
            if "world" in item:
                world = item["world"]
                if (not isinstance(world, list) or len(world) != 3 or not all(
                        isinstance(v, int | float) and math.isfinite(v) for v in world)):
                    raise CalibrateError(f"points {path}: points[{i}].world must be [x, y, z] "
                                         f"in metres")
                name = str(item.get("name", f"point {i}"))
                entries.append((name, tuple(float(v) for v in world),
                                _xy(item["image"], f"points[{i}].image")))
            else:
                entries.append((str(item.get("name")), None,
                                _xy(item["image"], f"points[{i}].image")))
    elif isinstance(obj, dict):
        entries = [(name, None, _xy(value, f"points {path}: {name!r}"))
                   for name, value in obj.items()]
    else:
        raise CalibrateError(f"points {path}: expected an object of name -> [u, v]")
    names, world, image = [], [], []
    for name, xyz, uv in entries:
        if xyz is None:
            if name not in known:
                raise CalibrateError(
                    f"points {path}: unknown point {name!r}; named points are "
                    f"{', '.join(known)} (or give 'world': [x, y, z])")
            xyz = known[name]
        if name in names:
            raise CalibrateError(f"points {path}: {name!r} is given twice")
        names.append(name)
        world.append(xyz)
        image.append(uv)
    return names, np.array(world, float), np.array(image, float)


def read_intrinsics(path, name: str) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None,
                                               float | None]:
    """``K``, ``dist``, the image size and the frame rate from an intrinsics file (or a
    calibration file's camera of that name)."""
    obj = _read_json(path, "intrinsics")
    if isinstance(obj, dict) and "cameras" in obj:
        try:
            calib = calibration_from_dict(obj)
        except CalibrationError as exc:
            raise CalibrateError(f"intrinsics {path}: {exc}") from None
        cam = next((c for c in calib.cameras if c.name == name), calib.cameras[0])
        return cam.K, cam.dist, cam.image_size, cam.fps
    if not isinstance(obj, dict) or "K" not in obj:
        raise CalibrateError(f"intrinsics {path}: expected {{\"K\": [[fx,0,cx],[0,fy,cy],"
                             f"[0,0,1]], \"dist\": [...]}}")
    probe = {"name": name, "image_size": obj.get("image_size", [1280, 720]), "K": obj["K"],
             "dist": obj.get("dist", [0.0, 0.0, 0.0, 0.0, 0.0]), "rvec": [0, 0, 0],
             "tvec": [0, 0, 1], "fps": obj.get("fps", 240.0)}
    try:
        cam = calibration_from_dict({"cameras": [probe]}).cameras[0]
    except CalibrationError as exc:
        raise CalibrateError(f"intrinsics {path}: {str(exc).replace('cameras[0].', '')}") \
            from None
    size = cam.image_size if "image_size" in obj else None
    return cam.K, cam.dist, size, (cam.fps if "fps" in obj else None)


def calibrate_camera(*, image, points, intrinsics, out, name="cam0", fps=None, t0_s=0.0,
                     preset="football", max_error_px=3.0) -> dict:
    """Find a camera's pose and write it into a calibration file.

    Returns:
        A report: ``rms_px``, ``max_px``, ``worst``, ``points`` (name, error_px),
        ``centre_m``.

    Raises:
        CalibrateError: the input cannot give a trustworthy pose (one line).
    """
    import cv2

    # Checked before imread, which would print its own warning line for a missing file.
    if not Path(image).is_file():
        raise CalibrateError(f"image {image}: no such file")
    frame = cv2.imread(str(image), cv2.IMREAD_UNCHANGED)
    if frame is None:
        raise CalibrateError(f"image {image}: not an image OpenCV can read")
    height, width = frame.shape[:2]
    K, dist, size, file_fps = read_intrinsics(intrinsics, name)
    if size is not None and tuple(size) != (width, height):
        raise CalibrateError(f"image {image} is {width}x{height} but the intrinsics are for "
                             f"{size[0]}x{size[1]}")
    names, world, pixels = read_points(points, preset)
    outside = [n for n, (u, v) in zip(names, pixels, strict=True)
               if not (-0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5)]
    if outside:
        raise CalibrateError(f"points outside the {width}x{height} image: {', '.join(outside)}")
    if len(names) < 4:
        raise CalibrateError(f"{len(names)} points: the pose needs at least 4 (6 or more, "
                             f"spread over the image, are better)")
    try:
        pose = solve_pose(world, pixels, K, dist)
    except ValueError as exc:
        raise CalibrateError(str(exc)) from None
    worst = int(np.argmax(pose.residuals_px))
    if pose.rms_px > max_error_px:
        raise CalibrateError(
            f"the points do not fit one camera pose: RMS reprojection error "
            f"{pose.rms_px:.1f} px > {max_error_px:g} px (worst: {names[worst]}, "
            f"{pose.residuals_px[worst]:.1f} px; check its name and position)")
    rate = fps if fps is not None else (file_fps if file_fps is not None else 240.0)
    camera = Camera(name, (width, height), K, dist, pose.rvec, pose.tvec, float(rate),
                    float(t0_s))
    existing = None
    if Path(out).exists():
        try:
            from ._calibration import load_calibration

            existing = load_calibration(out)
        except CalibrationError as exc:
            raise CalibrateError(f"--out {out} exists but is not a calibration file ({exc}); "
                                 f"remove it or choose another name") from None
    g = GoalFrame.from_preset(preset)
    if existing is not None:
        cams = tuple(c for c in existing.cameras if c.name != name) + (camera,)
        calib = Calibration(cams, existing.goal, existing.ball_radius_m)
    else:
        calib = Calibration((camera,), GoalSpec(preset, g.width_m, g.height_m, g.line_width_m),
                            g.ball_radius_m)
    save_calibration(calib, out)
    return {"rms_px": pose.rms_px, "max_px": pose.max_px, "worst": names[worst],
            "points": [{"name": n, "error_px": float(e)}
                       for n, e in zip(names, pose.residuals_px, strict=True)],
            "centre_m": camera.centre_m.tolist()}
