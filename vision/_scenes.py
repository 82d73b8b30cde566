"""Synthetic goal-line scenes: a ball path, the cameras, the look, and what else is in view.

A :class:`Scene` is everything :mod:`vision._render` needs to draw what calibrated cameras see,
and the truth the judge is scored against. :data:`SCENE_FAMILIES` builds the FIFA test
families and the seed's failures (shots into the net at any speed, wide into the side
netting, off the post or bar, lobs, a ball stopped by a keeper just before or behind the
line, a ball cleared off the line, occluders, a stationary second ball, the ball leaving a
camera's view). Everything random — camera poses, lighting, grass, ball texture, blur,
noise, compression — comes from one ``numpy`` generator, so a seed names a scene.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from kickopt._integrate import RK4
from kickopt._kick import Kick, launch_state
from kickopt._models import Aero
from kickopt._presets import get_preset

from ._calibration import Calibration, Camera, GoalSpec
from ._camera import look_at, project
from ._goal import GoalFrame
from ._motion import integrate_samples
from ._path import BallPath, Law10Truth, law10_truth
from ._script import Clearance, Stop, build_path


@dataclass(frozen=True)
class Look:
    """How a scene looks (all randomised by :func:`random_look`).

    Colours are linear RGB in [0, 1].
    """

    sun_direction: tuple[float, float, float] = (0.3, -0.5, 0.8)  # towards the sun
    sun_rgb: tuple[float, float, float] = (0.85, 0.82, 0.75)
    ambient_rgb: tuple[float, float, float] = (0.35, 0.37, 0.42)
    grass_rgb: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.13, 0.33, 0.10), (0.16, 0.40, 0.12))
    stripe_width_m: float = 5.5
    stripes_along_x: bool = True
    line_rgb: tuple[float, float, float] = (0.92, 0.92, 0.90)
    frame_rgb: tuple[float, float, float] = (0.95, 0.95, 0.95)
    net_rgb: tuple[float, float, float] = (0.9, 0.9, 0.9)
    net_opacity: float = 0.35
    sky_rgb: tuple[float, float, float] = (0.55, 0.65, 0.80)
    stand_rgb: tuple[float, float, float] = (0.30, 0.28, 0.30)
    ball_texture: str = "classic"  # classic | panels | plain | bands
    ball_rgb: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.92, 0.92, 0.92), (0.08, 0.08, 0.10))
    exposure_s: float = 1.0 / 1000.0
    noise_dn: float = 2.0
    crf: int = 23
    gain_amplitude: float = 0.05
    gain_period_s: float = 1.7
    gain_phase: float = 0.0
    shadows: bool = True
    vignette: float = 0.15


@dataclass(frozen=True)
class Occluder:
    """A moving shape in front of or near the ball: a player (capsule and head) or a round
    object (a sphere: ``height_m == 0``).

    Attributes:
        base_m: (x, y, z) of the capsule's bottom point (or the sphere's centre) at ``t0_s``.
        velocity_mps: its constant velocity.
        radius_m: capsule (or sphere) radius.
        height_m: capsule height above the base (0 for a sphere).
        rgb: body colour.
        head_radius_m: radius of a head sphere on top (0: none).
        head_rgb: its colour.
        t0_s, t1_s: when it is in the scene.
    """

    base_m: tuple[float, float, float]
    velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.2
    height_m: float = 1.4
    rgb: tuple[float, float, float] = (0.7, 0.1, 0.1)
    head_radius_m: float = 0.11
    head_rgb: tuple[float, float, float] = (0.55, 0.40, 0.30)
    t0_s: float = -1e9
    t1_s: float = 1e9

    def base_at(self, t_s: float) -> np.ndarray:
        """The base point at a time, m."""
        return np.asarray(self.base_m) + np.asarray(self.velocity_mps) * (t_s - self.t0_s)


@dataclass(frozen=True, eq=False)
class Scene:
    """A synthetic clip: what happens and who sees it.

    Attributes:
        name: family and parameters, for output.
        preset: ``"football"`` or ``"futsal"``.
        goal: the goal frame.
        path: the ball's path (times in clip time: frame 0 of a camera is at its ``t0``).
        cameras: the calibrated cameras.
        duration_s: clip length, s.
        look: appearance.
        decoys_m: centres of stationary second balls.
        occluders: moving shapes.
        description: one line on what the clip tests.
    """

    name: str
    preset: str
    goal: GoalFrame
    path: BallPath
    cameras: tuple[Camera, ...]
    duration_s: float
    look: Look = field(default_factory=Look)
    decoys_m: tuple[tuple[float, float, float], ...] = ()
    occluders: tuple[Occluder, ...] = ()
    description: str = ""

    @property
    def calibration(self) -> Calibration:
        """The calibration file of the clip."""
        g = self.goal
        return Calibration(self.cameras, GoalSpec(g.preset, g.width_m, g.height_m,
                                                  g.line_width_m), g.ball_radius_m)

    def truth(self) -> Law10Truth:
        """Law 10 on the path within the clip."""
        return law10_truth(_clip_path(self.path, 0.0, self.duration_s), self.goal)

    def frame_count(self, camera: Camera) -> int:
        """Frames ``camera`` records in the clip."""
        return int(math.floor((self.duration_s - camera.t0_s) * camera.fps + 1e-9))


def _clip_path(path: BallPath, t0: float, t1: float) -> BallPath:
    keep = (path.t_s >= t0 - 0.05) & (path.t_s <= t1 + 0.05)
    if keep.sum() < 2:
        return path
    return BallPath(path.t_s[keep], path.position_m[keep], path.velocity_mps[keep],
                    path.spin_radps[keep], path.segment[keep],
                    tuple(c for c in path.contacts if t0 - 0.05 <= c[0] <= t1 + 0.05))


# ---------------------------------------------------------------------------------- looks


def random_look(rng: np.random.Generator, fps: float) -> Look:
    """A random appearance: sun, grass, ball, blur, noise, compression, lighting drift."""
    elevation = math.radians(rng.uniform(15.0, 75.0))
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    sun = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
           math.sin(elevation))
    warmth = rng.uniform(-0.08, 0.08)
    strength = rng.uniform(0.5, 1.0)
    sun_rgb = tuple(float(strength * c) for c in (0.85 + warmth, 0.82, 0.75 - warmth))
    ambient = rng.uniform(0.25, 0.45)
    ambient_rgb = tuple(float(ambient * c) for c in (0.95, 1.0, 1.1 + rng.uniform(-0.1, 0.1)))
    base = np.array([rng.uniform(0.08, 0.2), rng.uniform(0.25, 0.45), rng.uniform(0.05, 0.15)])
    contrast = rng.uniform(1.05, 1.35)
    grass = (tuple(float(v) for v in base), tuple(float(v) for v in np.clip(base * contrast, 0,
                                                                               1)))
    textures = ("classic", "panels", "plain", "bands")
    texture = textures[int(rng.integers(len(textures)))]
    palettes = [((0.92, 0.92, 0.92), (0.08, 0.08, 0.10)), ((0.95, 0.95, 0.93), (0.75, 0.10, 0.12)),
                ((0.95, 0.85, 0.15), (0.10, 0.15, 0.55)), ((0.90, 0.90, 0.95), (0.15, 0.35, 0.80)),
                ((0.95, 0.55, 0.10), (0.95, 0.95, 0.95))]
    ball = palettes[int(rng.integers(len(palettes)))]
    frame_time = 1.0 / fps
    exposure = float(np.exp(rng.uniform(np.log(1 / 4000), np.log(0.8 * frame_time))))
    return Look(
        sun_direction=sun, sun_rgb=sun_rgb, ambient_rgb=ambient_rgb, grass_rgb=grass,
        stripe_width_m=float(rng.uniform(4.0, 7.0)), stripes_along_x=bool(rng.random() < 0.7),
        net_opacity=float(rng.uniform(0.2, 0.5)),
        sky_rgb=tuple(float(v) for v in rng.uniform([0.4, 0.5, 0.6], [0.7, 0.75, 0.9])),
        stand_rgb=tuple(float(v) for v in rng.uniform(0.15, 0.45, 3)),
        ball_texture=texture, ball_rgb=ball, exposure_s=exposure,
        noise_dn=float(rng.uniform(0.5, 4.0)), crf=int(rng.integers(16, 29)),
        gain_amplitude=float(rng.uniform(0.0, 0.12)), gain_period_s=float(rng.uniform(0.4, 3.0)),
        gain_phase=float(rng.uniform(0, 2 * math.pi)), shadows=bool(rng.random() < 0.8),
        vignette=float(rng.uniform(0.0, 0.3)))


# --------------------------------------------------------------------------------- cameras


def _frame_view(position, target, points, image_size, fill: float):
    # Turn the camera onto the middle of the points' image and zoom until they fill it.
    width, height = image_size
    position = np.asarray(position, float)
    target = np.asarray(target, float)
    for _ in range(3):
        rvec, tvec = look_at(position, target)
        probe = Camera("probe", image_size, np.eye(3), np.zeros(5), rvec, tvec, 1.0)
        xy = project(probe, points)  # normalised coordinates (f = 1, c = 0)
        middle = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
        ray = probe.R.T @ np.array([middle[0], middle[1], 1.0])
        target = position + ray / np.linalg.norm(ray) * np.linalg.norm(target - position)
    rvec, tvec = look_at(position, target)
    probe = Camera("probe", image_size, np.eye(3), np.zeros(5), rvec, tvec, 1.0)
    xy = project(probe, points)
    f = min(fill * width / 2.0 / np.max(np.abs(xy[:, 0])),
            fill * height / 2.0 / np.max(np.abs(xy[:, 1])))
    K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])
    return K, rvec, tvec


RIGS = ("line", "corners")


def per_camera(value, count: int, what: str) -> tuple[float, ...]:
    """One number for every camera, or one per camera, as a tuple of ``count``.

    Raises:
        ValueError: a sequence of another length.
    """
    values = (value,) if np.ndim(value) == 0 else tuple(value)
    if len(values) == 1:
        values = values * count
    if len(values) != count:
        raise ValueError(f"{len(values)} {what} for {count} camera(s): give one for all, or one "
                         "per camera")
    return tuple(float(v) for v in values)


def camera_rig(goal: GoalFrame, count: int, fps, image_size=(1280, 720),
               rng: np.random.Generator | None = None, jitter: float = 1.0,
               approach_m: float = 3.5, t0_s=0.0,
               rig: str = "line") -> tuple[Camera, ...]:
    """Cameras around a goal, framed on the mouth and ``approach_m`` in front of it.

    ``fps`` and ``t0_s`` are one number for every camera or one per camera (a rig of cameras
    at different rates, or started at different times).

    ``rig="line"`` (the default): camera 0 looks along the goal line from beside it (the
    view that sees a ball's depth past the line directly, but whose near post lies in the
    plane it looks along), camera 1 from the front on the other side, camera 2 from behind
    the goal, camera 3 along the line from the other side.

    ``rig="corners"``: cameras 0 and 1 stand in front of the goal line on either side,
    7 and 6 m beyond the posts and 5 and 6.5 m out, raised 2.5-3.5 m above the bar, each
    looking across the mouth at 19-47 degrees to the line (cameras 2 and 3 as in ``"line"``).
    Why (``benchmarks/README.md``, Round 8): every camera behind the line sees the mouth
    through the net (the segment from a point of the goal plane to it leaves the goal box
    through a netted face), and a camera in the plane sees the plane edge-on behind its near
    post; from in front and out of the plane, the near post hides only a strip of the plane
    next to it (about ``(post + ball radius) / sin(angle to the line)`` wide, 0.3-0.4 m),
    which the other camera, whose far post is behind the ball, sees whole
    (:func:`frame_clearance_m`).

    Poses, framing and lens distortion are jittered by ``jitter`` (0: the nominal rig); both
    rigs draw the same random numbers, so a seed gives the same kick and look with either.

    Raises:
        ValueError: an unknown rig.
    """
    if rig not in RIGS:
        raise ValueError(f"unknown rig {rig!r}: valid rigs are {', '.join(RIGS)}")
    rates = per_camera(fps, count, "frame rates")
    starts = per_camera(t0_s, count, "start times")
    rng = np.random.default_rng(0) if rng is None else rng
    s = goal.width_m / 7.32 * 0.6 + 0.4  # futsal rigs stand closer
    half = goal.width_m / 2.0
    side = 1.0 if rng.random() < 0.5 else -1.0
    nominal = [
        ((side * (half + 10.0 * s), 0.3, 5.0 * s + 0.5), (0.0, 0.0, 0.9)),
        ((-side * (half + 6.0 * s), -9.0 * s, 6.0 * s + 0.5), (0.0, -0.3, 0.9)),
        ((side * (half * 0.5 + 2.0), 10.0 * s, 6.5 * s + 0.5), (0.0, -0.8, 0.8)),
        ((-side * (half + 9.0 * s), 1.2, 5.0 * s + 0.5), (0.0, 0.0, 0.9)),
    ]
    if rig == "corners":
        top = goal.top_m
        nominal[0] = ((side * (half + 7.0 * s), -5.0 * s, top + 2.5 * s), (0.0, 0.0, 0.9))
        nominal[1] = ((-side * (half + 6.0 * s), -6.5 * s, top + 3.5 * s), (0.0, 0.0, 0.9))
    interest = []
    for x in (-half - goal.line_width_m, half + goal.line_width_m):
        for y in (-approach_m, 0.0, goal.depth_m):
            for z in (0.0, goal.top_m + 0.3):
                interest.append((x, y, z))
    interest = np.array(interest)
    cams = []
    for k in range(count):
        position, target = (np.array(v, float) for v in nominal[k % len(nominal)])
        position = position + jitter * rng.uniform(-1.0, 1.0, 3) * np.array([1.0, 1.0, 0.6]) * s
        target = target + jitter * rng.uniform(-0.25, 0.25, 3)
        K, rvec, tvec = _frame_view(position, target, interest, image_size,
                                    rng.uniform(0.8, 0.92))
        dist = np.array([rng.uniform(-0.08, 0.02) * jitter, rng.uniform(-0.02, 0.05) * jitter,
                         0.0, 0.0, 0.0])
        cams.append(Camera(f"cam{k}", image_size, K, dist, rvec, tvec, rates[k], starts[k]))
    return tuple(cams)


def frame_clearance_m(goal: GoalFrame, centre_m, points_m) -> np.ndarray:
    """How far the sight lines from a camera to ball centres pass from the goal frame.

    The distance of each segment from ``centre_m`` to a point to the nearest of the posts'
    and the bar's axes, less the post's and the ball's radii: negative where the frame hides
    part of a ball there (the frame's cylinder reaches into the ball's outline; a slight
    overestimate near the ball, where the outline's cone is narrower than the ball).

    Arguments:
        goal: the goal frame.
        centre_m: the camera's centre, (3,).
        points_m: ball centres, (N, 3).

    Returns:
        ``(N,)`` clearances, m.
    """
    c = np.asarray(centre_m, float)
    p = np.asarray(points_m, float).reshape(-1, 3)
    rp = goal.post_radius_m
    axes = [(np.array([x, y, 0.0]), np.array([x, y, goal.top_m]))
            for x, y in goal.post_axes_xy_m]
    bar_y, bar_z = goal.bar_axis_yz_m
    axes.append((np.array([-goal.outer_half_width_m, bar_y, bar_z]),
                 np.array([goal.outer_half_width_m, bar_y, bar_z])))
    best = np.full(len(p), np.inf)
    for a, b in axes:
        best = np.minimum(best, _segment_distance(c, p, a, b))
    return best - rp - goal.ball_radius_m


def _segment_distance(c, p, a, b):
    # Closest distance between the segments c -> p[i] and a -> b: coordinate descent on the
    # squared distance, a convex quadratic over the box of the two parameters (it converges
    # by cos^2 of the angle between the segments a step: 60 steps suffice above 15 degrees).
    d1 = p - c
    d2 = b - a
    s = np.zeros(len(p))
    t = np.full(len(p), 0.5)
    for _ in range(60):
        q = a + t[:, None] * d2
        s = np.clip(np.einsum("ij,ij->i", q - c, d1) / np.maximum(
            np.einsum("ij,ij->i", d1, d1), 1e-12), 0.0, 1.0)
        x = c + s[:, None] * d1
        t = np.clip((x - a) @ d2 / (d2 @ d2), 0.0, 1.0)
    x = c + s[:, None] * d1
    q = a + t[:, None] * d2
    return np.linalg.norm(x - q, axis=1)


# ----------------------------------------------------------------------------------- kicks


def _aero(preset: str, goal: GoalFrame) -> Aero:
    return Aero(radius_m=goal.ball_radius_m, mass_kg=get_preset(preset).ball.mass_kg)


def aim_kick(preset: str, goal: GoalFrame, origin_m, target_xz, speed_mps: float,
             sidespin_rps: float = 0.0, topspin_rps: float = 0.0) -> np.ndarray:
    """The launch state whose ``aero`` flight crosses ``y = 0`` at ``target_xz``.

    Broyden's method on (elevation, azimuth) through ``kickopt``'s RK4 (1 ms steps).

    Returns:
        The 9-vector launch state.

    Raises:
        ValueError: no kick at this speed reaches the target.
    """
    aero = _aero(preset, goal)
    integrator = RK4(step_s=1e-3, t_max_s=4.0)
    origin = np.asarray(origin_m, float)
    if len(origin) == 2:
        origin = np.append(origin, goal.ball_radius_m)
    target = np.asarray(target_xz, float)

    def miss(angles):
        kick = Kick(speed_mps, angles[0], angles[1], 2 * math.pi * sidespin_rps,
                    2 * math.pi * topspin_rps)
        y0 = np.asarray(launch_state(kick, origin))
        _, ys, _ = integrate_samples(aero, y0, -1e9, integrator)
        ys = np.concatenate([y0[None], np.asarray(ys)])
        k = np.nonzero(ys[:, 1] >= 0.0)[0]
        if len(k) == 0 or k[0] == 0:
            return np.array([np.nan, np.nan]), y0
        k = k[0]
        f = -ys[k - 1, 1] / (ys[k, 1] - ys[k - 1, 1])
        hit = ys[k - 1] + f * (ys[k] - ys[k - 1])
        return np.array([hit[0], hit[2]]) - target, y0

    dist = np.hypot(*(origin[:2] - [target[0], 0.0]))
    az0 = math.atan2(target[0] - origin[0], -origin[1]) - math.atan2(-origin[0], -origin[1])
    angles = np.array([math.atan2(target[1] - origin[2] + 0.6 * 9.81 * (dist / speed_mps) ** 2,
                                  dist), az0])
    jac = None
    f0, y0 = miss(angles)
    for _ in range(30):
        if np.all(np.isfinite(f0)) and np.max(np.abs(f0)) < 1e-4:
            return y0
        if jac is None or not np.all(np.isfinite(f0)):
            jac = np.zeros((2, 2))
            for j in range(2):
                d = np.zeros(2)
                d[j] = 1e-4
                fj, _ = miss(angles + d)
                jac[:, j] = (fj - f0) / 1e-4
        step = -np.linalg.solve(jac, f0) if np.all(np.isfinite(jac)) else np.array([0.05, 0])
        step = np.clip(step, -0.2, 0.2)
        new_angles = angles + step
        f1, y1 = miss(new_angles)
        if np.all(np.isfinite(f1)):
            jac = jac + np.outer(f1 - f0 - jac @ step, step) / (step @ step)
        angles, f0, y0 = new_angles, f1, y1
    raise ValueError(f"no kick at {speed_mps:g} m/s from {origin[:2]} reaches the target "
                     f"{tuple(target)} (miss {f0} m)")


def rolling_start(goal: GoalFrame, origin_xy, target_x: float, arrive_speed_mps: float,
                  deceleration_mps2: float = 1.1) -> np.ndarray:
    """A ball rolling from ``origin_xy`` to the line at ``target_x``, arriving at about the
    given speed (rolling resistance and drag taken as a constant deceleration)."""
    origin = np.array([origin_xy[0], origin_xy[1], goal.ball_radius_m])
    direction = np.array([target_x - origin[0], -origin[1], 0.0])
    distance = np.linalg.norm(direction)
    speed = math.sqrt(arrive_speed_mps**2 + 2.0 * deceleration_mps2 * distance)
    v = speed * direction / distance
    spin = np.array([-v[1], v[0], 0.0]) / goal.ball_radius_m
    return np.concatenate([origin, v, spin])


def _shift(path: BallPath, dt: float) -> BallPath:
    return BallPath(path.t_s + dt, path.position_m, path.velocity_mps, path.spin_radps,
                    path.segment, tuple((t + dt, s) for t, s in path.contacts))


def _entering_view(path: BallPath, y_enter_m: float) -> float:
    # The time the ball centre first reaches y = y_enter (or the path's start).
    k = np.nonzero(path.position_m[:, 1] >= y_enter_m)[0]
    return float(path.t_s[k[0]]) if len(k) else path.start_s


def _scene_from_state(name, preset, y0, *, rng, cams, fps, image_size, scripted=(),
                      lead_in_s=0.12, after_s=0.35, y_enter_m=-3.0, duration_s=None,
                      decoys=(), occluders=(), description="", look=None, max_path_s=4.0,
                      rig="line", t0_s=0.0):
    goal = GoalFrame.from_preset(preset)
    full = build_path(preset, goal, y0, duration_s=max_path_s, scripted=scripted)
    t_in = _entering_view(full, y_enter_m) - lead_in_s
    # The clip runs from just before the ball is in the framed region to a little after
    # the truth's deciding moment (or for the given duration).
    shifted = _shift(full, -max(t_in, full.start_s))
    truth = law10_truth(shifted, goal)
    if duration_s is None:
        near = np.nonzero(shifted.position_m[:, 1] >= -goal.ball_radius_m)[0]
        decisive = shifted.t_s[near[0]] if len(near) else truth.deepest_t_s
        if truth.crossing_t_s is not None:
            decisive = min(decisive, truth.crossing_t_s)
        duration_s = float(min(max(decisive + after_s, 0.5), shifted.end_s))
    # (The exposure is drawn within the fastest camera's frame time: one look for all.)
    look = random_look(rng, float(np.max(fps))) if look is None else look
    cameras = (camera_rig(goal, cams, fps, image_size, rng, t0_s=t0_s, rig=rig)
               if isinstance(cams, int) else cams)
    return Scene(name, preset, goal, shifted, tuple(cameras), float(duration_s), look,
                 tuple(decoys), tuple(occluders), description)


# ------------------------------------------------------------------------------- families


def shot(rng, *, preset="football", speed_mps=25.0, target_xz=None, origin_m=None, cams=2,
         fps=240.0, image_size=(1280, 720), **kw) -> Scene:
    """A shot into the goal (or wherever ``target_xz`` says) at ``speed_mps``."""
    goal = GoalFrame.from_preset(preset)
    half = goal.width_m / 2.0
    r = goal.ball_radius_m
    # A slow shot is a short one: the kick must reach the line in the air.
    reach = min(0.5 * speed_mps**2 / 9.81, 22.0 if preset == "football" else 10.0)
    target_x = (rng.uniform(-half + r + 0.15, half - r - 0.15) if target_xz is None
                else target_xz[0])
    if origin_m is None:
        distance = rng.uniform(0.35, 0.9) * reach
        if preset == "football":
            distance = max(distance, min(8.0, 0.9 * reach))
        angle = math.radians(rng.uniform(-35.0, 35.0))
        origin_m = (target_x + distance * math.sin(angle), -distance * math.cos(angle))
    if target_xz is None:
        distance = math.hypot(origin_m[0] - target_x, origin_m[1])
        # The highest point a kick at this speed reaches over this distance (vacuum bound).
        v2 = speed_mps**2
        top = v2 / (2 * 9.81) - 9.81 * distance**2 / (2 * v2)
        z_max = max(min(goal.height_m - r - 0.1, 0.6 * top), r + 0.06)
        target_xz = (target_x, rng.uniform(r + 0.05, z_max))
    spin = (rng.uniform(-6, 6), rng.uniform(-3, 3)) if speed_mps > 12 else (0.0, 0.0)
    y0 = aim_kick(preset, goal, origin_m, target_xz, speed_mps, *spin)
    name = f"shot-{speed_mps:g}mps"
    aim = f"x = {target_xz[0]:+.2f} m, z = {target_xz[1]:.2f} m"
    return _scene_from_state(name, preset, y0, rng=rng, cams=cams, fps=fps,
                             image_size=image_size,
                             description=f"shot at {speed_mps:g} m/s aimed at {aim}", **kw)


def wide(rng, *, preset="football", speed_mps=22.0, cams=2, fps=240.0, image_size=(1280, 720),
         **kw) -> Scene:
    """A shot just outside a post into the side netting (or past the goal): never a goal."""
    goal = GoalFrame.from_preset(preset)
    side = 1.0 if rng.random() < 0.5 else -1.0
    x = side * (goal.outer_half_width_m + goal.ball_radius_m + rng.uniform(0.02, 0.4))
    z = rng.uniform(goal.ball_radius_m + 0.05, goal.height_m - 0.2)
    distance = rng.uniform(8.0, 18.0) if preset == "football" else rng.uniform(4.0, 8.0)
    # From the same side, so the ball runs into the side netting from outside.
    origin = (side * rng.uniform(2.0, 8.0) * distance / 18.0, -distance)
    y0 = aim_kick(preset, goal, origin, (x, z), speed_mps, rng.uniform(-3, 3), 0.0)
    return _scene_from_state(f"wide-{speed_mps:g}mps", preset, y0, rng=rng, cams=cams, fps=fps,
                             image_size=image_size, after_s=0.3,
                             description="side netting: just outside the post", **kw)


def woodwork(rng, *, preset="football", speed_mps=22.0, part="post", offset_m=None, cams=2,
             fps=240.0, image_size=(1280, 720), **kw) -> Scene:
    """A shot at a post or the bar, hitting it ``offset_m`` from its axis (in or out by the
    contact)."""
    goal = GoalFrame.from_preset(preset)
    r, rp = goal.ball_radius_m, goal.post_radius_m
    reach = r + rp
    offset = rng.uniform(-0.8 * reach, 0.8 * reach) if offset_m is None else offset_m
    distance = rng.uniform(9.0, 18.0) if preset == "football" else rng.uniform(4.0, 8.0)
    if part == "post":
        side = 1.0 if rng.random() < 0.5 else -1.0
        x = side * (goal.width_m / 2.0 + rp) - side * offset
        target = (x, rng.uniform(r + 0.1, goal.height_m - 0.4))
    else:
        target = (rng.uniform(-goal.width_m / 3, goal.width_m / 3),
                  goal.height_m + rp - offset)
    origin = (rng.uniform(-6, 6) * distance / 18.0, -distance)
    y0 = aim_kick(preset, goal, origin, target, speed_mps, rng.uniform(-3, 3),
                  rng.uniform(-2, 2))
    return _scene_from_state(f"{part}-{speed_mps:g}mps", preset, y0, rng=rng, cams=cams,
                             fps=fps, image_size=image_size, after_s=0.45,
                             description=f"off the {part}, {offset:+.3f} m from its axis", **kw)


def lob(rng, *, preset="football", speed_mps=16.0, over_m=None, cams=2, fps=240.0,
        image_size=(1280, 720), **kw) -> Scene:
    """A lob just over the bar onto the roof netting or behind the goal (the seed's
    false goal: a ball seen 'over' a tilted line)."""
    goal = GoalFrame.from_preset(preset)
    over = rng.uniform(0.05, 0.5) if over_m is None else over_m
    target = (rng.uniform(-goal.width_m / 3, goal.width_m / 3),
              goal.top_m + goal.ball_radius_m + over)
    distance = rng.uniform(10.0, 20.0) if preset == "football" else rng.uniform(4.0, 8.0)
    y0 = aim_kick(preset, goal, (rng.uniform(-4, 4), -distance), target, speed_mps, 0.0,
                  rng.uniform(-3, 0))
    return _scene_from_state(f"lob-{speed_mps:g}mps", preset, y0, rng=rng, cams=cams, fps=fps,
                             image_size=image_size, after_s=0.5,
                             description=f"lob {over:.2f} m over the bar", **kw)


def stopped(rng, *, preset="football", margin_m=None, speed_mps=None, cams=2, fps=240.0,
            image_size=(1280, 720), keeper=True, **kw) -> Scene:
    """A rolling ball stopped (by the keeper's hands) with the whole ball ``margin_m``
    beyond the line (negative: before it)."""
    goal = GoalFrame.from_preset(preset)
    r = goal.ball_radius_m
    margin = (rng.choice([-1, 1]) * rng.uniform(0.01, 0.10)) if margin_m is None else margin_m
    arrive = rng.uniform(2.0, 6.0) if speed_mps is None else speed_mps
    x = rng.uniform(-goal.width_m / 2 + r + 0.3, goal.width_m / 2 - r - 0.3)
    origin = (x + rng.uniform(-2, 2), -rng.uniform(4.0, 8.0))
    y0 = rolling_start(goal, origin, x, arrive)
    y_stop = r + margin
    occluders = ()
    if keeper:
        # Two gloves arriving at the ball from behind the line as it stops.
        occluders = tuple(
            Occluder(base_m=(x + dx, y_stop + r + 0.08, r + dz), radius_m=0.075, height_m=0.12,
                     rgb=(0.9, 0.8, 0.2), head_radius_m=0.0)
            for dx, dz in ((-0.12, 0.02), (0.12, 0.04)))
    return _scene_from_state(f"stopped-{margin * 100:+.1f}cm", preset, y0, rng=rng, cams=cams,
                             fps=fps, image_size=image_size, scripted=(Stop(y_stop),),
                             after_s=0.4, occluders=occluders, y_enter_m=-2.0,
                             description=f"stopped {_how_far(margin)}", **kw)


def _how_far(margin_m: float) -> str:
    # A scripted margin in words (negative: the ball never wholly crossed).
    if margin_m >= 0:
        return f"with the whole ball {margin_m * 100:.1f} cm past the line"
    return f"{-margin_m * 100:.1f} cm short of the whole ball crossing the line"


def cleared(rng, *, preset="football", margin_m=None, speed_mps=None, cams=2, fps=240.0,
            image_size=(1280, 720), **kw) -> Scene:
    """A ball cleared off the line after its centre reached ``y = r + margin_m`` (a goal
    when the margin is positive: the whole ball had crossed)."""
    goal = GoalFrame.from_preset(preset)
    r = goal.ball_radius_m
    margin = (rng.choice([-1, 1]) * rng.uniform(0.02, 0.10)) if margin_m is None else margin_m
    arrive = rng.uniform(3.0, 8.0) if speed_mps is None else speed_mps
    x = rng.uniform(-goal.width_m / 2 + r + 0.3, goal.width_m / 2 - r - 0.3)
    origin = (x + rng.uniform(-2, 2), -rng.uniform(5.0, 9.0))
    y0 = rolling_start(goal, origin, x, arrive)
    away = (rng.uniform(-6, 6), -rng.uniform(8.0, 14.0), rng.uniform(1.0, 5.0))
    defender = Occluder(base_m=(x + 0.5, r + margin + 0.5, 0.0), radius_m=0.18, height_m=1.45,
                        rgb=tuple(float(v) for v in rng.uniform(0.1, 0.9, 3)))
    return _scene_from_state(f"cleared-{margin * 100:+.1f}cm", preset, y0, rng=rng, cams=cams,
                             fps=fps, image_size=image_size,
                             scripted=(Clearance(r + margin, away),), after_s=0.35,
                             occluders=(defender,), y_enter_m=-2.0,
                             description=f"cleared {_how_far(margin)}", **kw)


def with_decoys(scene: Scene, rng) -> Scene:
    """The scene plus a stationary second ball in the goal and a round occluder (a ball-sized
    sphere carried across the goal behind the line): neither may make a goal."""
    g = scene.goal
    r = g.ball_radius_m
    decoy = (float(rng.uniform(-g.width_m / 3, g.width_m / 3)), float(rng.uniform(0.5, 0.9)) *
             g.depth_m, r)
    sphere = Occluder(base_m=(-g.width_m / 2 + 0.3, r + rng.uniform(0.2, 0.6),
                              rng.uniform(0.6, 1.8)),
                      velocity_mps=(rng.uniform(2.0, 4.0), 0.0, 0.0), radius_m=r * 1.05,
                      height_m=0.0, rgb=tuple(float(v) for v in rng.uniform(0.5, 0.95, 3)),
                      head_radius_m=0.0, t0_s=0.0)
    return replace(scene, name=scene.name + "+decoys", decoys_m=scene.decoys_m + (decoy,),
                   occluders=scene.occluders + (sphere,),
                   description=scene.description + "; a second ball in the net and a round "
                                                   "object moving behind the line")


SCENE_FAMILIES: dict[str, Callable[..., Scene]] = {
    "shot": shot,
    "wide": wide,
    "post": lambda rng, **kw: woodwork(rng, part="post", **kw),
    "bar": lambda rng, **kw: woodwork(rng, part="bar", **kw),
    "lob": lob,
    "stopped": stopped,
    "cleared": cleared,
}


def make_scene(family: str, seed: int = 0, decoys: bool = False, **kwargs) -> Scene:
    """A scene of a family with a seed (see :data:`SCENE_FAMILIES`).

    Arguments:
        family: the family's name.
        seed: the random seed (poses, look, unspecified parameters).
        decoys: add a stationary second ball and a round occluder.
        **kwargs: the family's parameters (``speed_mps``, ``margin_m``, ``cams``, ``fps``,
            ``image_size``, ``preset``, ``rig`` (see :func:`camera_rig`)...).

    Returns:
        The scene.
    """
    if family not in SCENE_FAMILIES:
        raise ValueError(f"unknown scene {family!r}: valid scenes are "
                         f"{', '.join(SCENE_FAMILIES)}")
    rng = np.random.default_rng(seed)
    scene = SCENE_FAMILIES[family](rng, **kwargs)
    return with_decoys(scene, rng) if decoys else scene
