"""The calibration file (DESIGN.md, "Calibration file"): cameras, the goal and the ball.

```json
{"cameras": [{"name": "cam0", "image_size": [1280, 720],
              "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "dist": [k1, k2, p1, p2, k3],
              "rvec": [rx, ry, rz], "tvec": [tx, ty, tz], "fps": 240.0, "t0": 0.0}],
 "goal": {"preset": "football", "width": 7.32, "height": 2.44, "line_width": 0.12},
 "ball": {"radius": 0.11}}
```

``rvec``/``tvec`` map pitch-frame points to camera coordinates (``X_c = R X_w + t``); frame
``i`` of a camera is taken at ``t0 + i / fps``. Keys this module does not know are ignored
(other tools add their own); the ones it knows are checked once, here, with a message that
names the key and its valid range.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from kickopt._presets import PRESETS, get_preset

# OpenCV's distortion models: (k1, k2, p1, p2[, k3[, k4, k5, k6]]).
DISTORTION_LENGTHS = (4, 5, 8)


class CalibrationError(ValueError):
    """A calibration file that cannot be used; the message is one line naming the key."""


@dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera (OpenCV pinhole model with distortion).

    Attributes:
        name: the camera's name (``--video NAME=PATH`` refers to it).
        image_size: ``(width, height)`` in pixels.
        K: 3x3 intrinsic matrix, px.
        dist: OpenCV distortion coefficients ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``.
        rvec: Rodrigues rotation pitch -> camera, rad.
        tvec: translation pitch -> camera, m.
        fps: frame rate, frames/s.
        t0_s: time of frame 0, s.
    """

    name: str
    image_size: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray
    rvec: np.ndarray
    tvec: np.ndarray
    fps: float
    t0_s: float = 0.0
    R: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("K", "dist", "rvec", "tvec"):
            value = np.array(getattr(self, name), dtype=np.float64)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        rotation = cv2.Rodrigues(self.rvec.reshape(3, 1))[0]
        rotation.setflags(write=False)
        object.__setattr__(self, "R", rotation)
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))

    @property
    def width(self) -> int:
        """Image width, px."""
        return self.image_size[0]

    @property
    def height(self) -> int:
        """Image height, px."""
        return self.image_size[1]

    @functools.cached_property
    def centre_m(self) -> np.ndarray:
        """The camera's optical centre in the pitch frame, m (computed once: the tracker
        asks for it several times a frame; read-only)."""
        centre = -self.R.T @ self.tvec
        centre.setflags(write=False)
        return centre

    @property
    def focal_px(self) -> float:
        """Mean focal length ``(fx + fy) / 2``, px."""
        return 0.5 * (self.K[0, 0] + self.K[1, 1])

    def frame_time_s(self, index):
        """Time of frame ``index``: ``t0 + index / fps``, s."""
        return self.t0_s + np.asarray(index) / self.fps

    def to_dict(self) -> dict[str, Any]:
        """The camera as its calibration-file object."""
        return {
            "name": self.name,
            "image_size": [self.width, self.height],
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "rvec": self.rvec.tolist(),
            "tvec": self.tvec.tolist(),
            "fps": float(self.fps),
            "t0": float(self.t0_s),
        }


@dataclass(frozen=True)
class GoalSpec:
    """The goal in the calibration file.

    Attributes:
        preset: ``"football"`` or ``"futsal"`` (the ball's mass and the defaults).
        width_m: distance between the posts' inner faces, m.
        height_m: height of the crossbar's underside, m.
        line_width_m: width of the goal line, posts and bar, m.
    """

    preset: str
    width_m: float
    height_m: float
    line_width_m: float

    def to_dict(self) -> dict[str, Any]:
        """The goal as its calibration-file object."""
        return {"preset": self.preset, "width": self.width_m, "height": self.height_m,
                "line_width": self.line_width_m}


@dataclass(frozen=True)
class Calibration:
    """A calibration file: one or more cameras, the goal and the ball.

    Attributes:
        cameras: the cameras, in the file's order.
        goal: the goal frame.
        ball_radius_m: the ball's radius, m.
    """

    cameras: tuple[Camera, ...]
    goal: GoalSpec
    ball_radius_m: float

    def camera(self, name: str) -> Camera:
        """The camera called ``name``."""
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise CalibrationError(
            f"no camera named {name!r}: the calibration has {', '.join(self.names)}")

    @property
    def names(self) -> tuple[str, ...]:
        """Camera names in order."""
        return tuple(c.name for c in self.cameras)

    def to_dict(self) -> dict[str, Any]:
        """The calibration-file object."""
        return {"cameras": [c.to_dict() for c in self.cameras], "goal": self.goal.to_dict(),
                "ball": {"radius": self.ball_radius_m}}


def _number(value, where: str, lo: float = -math.inf, hi: float = math.inf,
            open_lo: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CalibrationError(f"{where} must be a number, got {json.dumps(value)[:40]}")
    value = float(value)
    if not math.isfinite(value):
        raise CalibrationError(f"{where} must be a finite number, got {value:g}")
    below = value <= lo if open_lo else value < lo
    if not math.isfinite(value) or below or value > hi:
        bracket = "(" if open_lo else "["
        raise CalibrationError(f"{where} = {value:g} is outside the valid range "
                               f"{bracket}{lo:g}, {hi:g}]")
    return value


def _vector(value, where: str, lengths: tuple[int, ...], also: str = "") -> np.ndarray:
    if not isinstance(value, list) or len(value) not in lengths:
        wanted = " or ".join(str(n) for n in lengths)
        suffix = f" {also}" if also else ""
        raise CalibrationError(f"{where} must be a list of {wanted} numbers{suffix}")
    return np.array([_number(v, f"{where}[{i}]") for i, v in enumerate(value)])


def camera_from_dict(obj: Any, where: str = "cameras[0]") -> Camera:
    """Build a :class:`Camera` from its calibration-file object (unknown keys ignored).

    Arguments:
        obj: the decoded JSON object.
        where: its path in the file, for messages.

    Returns:
        The camera.

    Raises:
        CalibrationError: a key is missing or out of range.
    """
    if not isinstance(obj, dict):
        raise CalibrationError(f"{where} must be an object")
    for key in ("image_size", "K", "dist", "rvec", "tvec", "fps"):
        if key not in obj:
            raise CalibrationError(f"{where} has no {key!r}")
    name = obj.get("name", where)
    if not isinstance(name, str) or not name or len(name) > 64:
        raise CalibrationError(f"{where}.name must be a non-empty string of at most 64 characters")
    size = obj["image_size"]
    if not (isinstance(size, list) and len(size) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in size)
            and 16 <= size[0] <= 16384 and 16 <= size[1] <= 16384):
        raise CalibrationError(f"{where}.image_size must be [width, height], integers 16-16384 px")
    k = obj["K"]
    if not (isinstance(k, list) and len(k) == 3 and all(isinstance(r, list) and len(r) == 3
                                                         for r in k)):
        raise CalibrationError(f"{where}.K must be a 3x3 matrix")
    kmat = np.array([[_number(v, f"{where}.K[{i}][{j}]") for j, v in enumerate(r)]
                     for i, r in enumerate(k)])
    fx, fy, cx, cy = kmat[0, 0], kmat[1, 1], kmat[0, 2], kmat[1, 2]
    if not (fx > 0 and fy > 0 and np.allclose(kmat[2], [0, 0, 1]) and kmat[1, 0] == 0):
        raise CalibrationError(f"{where}.K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with "
                               f"fx, fy > 0")
    if not (-size[0] <= cx <= 2 * size[0] and -size[1] <= cy <= 2 * size[1]):
        raise CalibrationError(f"{where}.K principal point ({cx:g}, {cy:g}) is far outside the "
                               f"{size[0]}x{size[1]} image")
    if obj["dist"] == []:
        # OpenCV reads empty coefficients as a lens without distortion.
        obj = {**obj, "dist": [0.0] * 5}
    dist = _vector(obj["dist"], f"{where}.dist", DISTORTION_LENGTHS,
                   "(or [] for no distortion)")
    if np.any(np.abs(dist) > 100.0):
        raise CalibrationError(f"{where}.dist coefficients must lie within [-100, 100]")
    rvec = _vector(obj["rvec"], f"{where}.rvec", (3,))
    tvec = _vector(obj["tvec"], f"{where}.tvec", (3,))
    if np.linalg.norm(tvec) > 1e4:
        raise CalibrationError(f"{where}.tvec is more than 10 km from the pitch origin")
    fps = _number(obj["fps"], f"{where}.fps", 1.0, 10000.0)
    t0 = _number(obj.get("t0", 0.0), f"{where}.t0", -1e6, 1e6)
    return Camera(name=name, image_size=(size[0], size[1]), K=kmat, dist=dist, rvec=rvec,
                  tvec=tvec, fps=fps, t0_s=t0)


def calibration_from_dict(obj: Any) -> Calibration:
    """Build a :class:`Calibration` from the decoded file (unknown keys ignored).

    The goal's missing dimensions and the ball's missing radius default to the preset's.

    Raises:
        CalibrationError: the content is not a usable calibration.
    """
    if not isinstance(obj, dict):
        raise CalibrationError("the calibration must be a JSON object")
    cams = obj.get("cameras")
    if not isinstance(cams, list) or not cams:
        raise CalibrationError("'cameras' must be a non-empty list")
    if len(cams) > 16:
        raise CalibrationError(f"{len(cams)} cameras: at most 16 are supported")
    cameras = tuple(camera_from_dict(c, f"cameras[{i}]") for i, c in enumerate(cams))
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise CalibrationError(f"camera names must be unique, got {names}")
    goal = obj.get("goal", {})
    if not isinstance(goal, dict):
        raise CalibrationError("'goal' must be an object")
    preset_name = goal.get("preset", "football")
    if preset_name not in PRESETS:
        raise CalibrationError(f"goal.preset {preset_name!r}: valid presets are "
                               f"{', '.join(PRESETS)}")
    preset = get_preset(preset_name)
    width = _number(goal.get("width", preset.goal.width_m), "goal.width", 1.0, 10.0)
    height = _number(goal.get("height", preset.goal.height_m), "goal.height", 0.5, 4.0)
    line = _number(goal.get("line_width", preset.goal.line_width_m), "goal.line_width",
                   0.01, 0.3)
    ball = obj.get("ball", {})
    if not isinstance(ball, dict):
        raise CalibrationError("'ball' must be an object")
    radius = _number(ball.get("radius", preset.ball.radius_m), "ball.radius", 0.03, 0.2)
    return Calibration(cameras=cameras,
                       goal=GoalSpec(preset_name, width, height, line), ball_radius_m=radius)


def short_path(path, chars: int = 120) -> str:
    """A path as an error message names it: a huge one cut short (the line stays readable)."""
    text = str(path)
    return text if len(text) <= chars else text[: chars - 3] + "..."


def load_calibration(path: str | os.PathLike[str]) -> Calibration:
    """Read and check a calibration file.

    Arguments:
        path: the JSON file.

    Returns:
        The calibration.

    Raises:
        CalibrationError: unreadable, not JSON, or not a usable calibration (one line).
    """
    name = short_path(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CalibrationError(f"calibration {name}: no such file") from None
    except OSError as exc:
        raise CalibrationError(f"calibration {name}: cannot read it "
                               f"({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise CalibrationError(f"calibration {name}: cannot read it ({exc})") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"calibration {name}: not JSON ({exc.msg} at line "
                               f"{exc.lineno})") from None
    try:
        return calibration_from_dict(obj)
    except CalibrationError as exc:
        raise CalibrationError(f"calibration {name}: {exc}") from None


def save_calibration(calibration: Calibration, path: str | os.PathLike[str]) -> None:
    """Write a calibration file atomically (a crash leaves the old file or the new one)."""
    from device._files import atomic_write_bytes

    text = json.dumps(calibration.to_dict(), indent=1) + "\n"
    atomic_write_bytes(path, text.encode())
