"""What several test files share."""

import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import kickopt as ko

DATA = Path(__file__).resolve().parent / "data"


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``kickopt ARGV`` in process: ``(exit code, stdout, stderr)``."""
    from kickopt._cli import main

    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def protocol_vectors() -> dict:
    """The wire format's byte-exact frames (``tests/data/protocol-vectors.json``)."""
    return json.loads((DATA / "protocol-vectors.json").read_text())


def seed_corner_reference(speed):
    """Seed 000's equations written out here and integrated by scipy's DOP853 at rtol 1e-12
    (independent of kickopt's model and integrator): apex, and landing or the state at 3 s."""
    from scipy.integrate import solve_ivp

    k_d, k_l, g = 0.20281904 * 0.2, 0.20281904 * 0.05, 9.8
    gamma = math.radians(83.0)
    sigma = np.array([math.cos(gamma), 0.0, -math.sin(gamma)])

    def field(t, y):
        v = y[3:]
        speed_now = np.linalg.norm(v)
        a = -k_d * speed_now * v + k_l * speed_now * np.cross(v, sigma) - np.array([0, 0, g])
        return np.concatenate([v, a])

    def apex(t, y):
        return y[5]

    def ground(t, y):
        return y[2]

    apex.direction, ground.terminal, ground.direction = -1, True, -1
    psi = theta = math.radians(45.0)
    v0 = speed * np.array([math.cos(psi) * math.cos(theta), math.cos(psi) * math.sin(theta),
                           math.sin(psi)])
    sol = solve_ivp(field, (0.0, 3.0), np.concatenate([[1.0, 0.0, 0.0], v0]), method="DOP853",
                    rtol=1e-12, atol=1e-12, events=(apex, ground))
    landed = sol.t_events[1].size > 0
    end = sol.y_events[1][0][:3] if landed else sol.y[:3, -1]
    return sol.y_events[0][0][:3], float(sol.t_events[0][0]), end, landed


G = 9.81


def aimed_vacuum_kick(scenario, x, z, t=0.5):
    """A drag-free kick whose contact-free centre path crosses y = 0 at (x, z) after t s."""
    x0, y0, z0 = (float(v) for v in scenario.ball_position_m)
    vx, vy, vz = (x - x0) / t, -y0 / t, (z - z0 + 0.5 * G * t * t) / t
    return kick_with_velocity(scenario, (vx, vy, vz))


def kick_with_velocity(scenario, velocity):
    """The kick (no spin) that launches the ball with this velocity (m/s)."""
    x0, y0, _ = (float(v) for v in scenario.ball_position_m)
    vx, vy, vz = velocity
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    # Azimuth from the line ball -> goal centre, positive (clockwise) towards +x.
    azimuth = math.atan2(-y0, -x0) - math.atan2(vy, vx)
    return ko.Kick(jnp.asarray(speed), jnp.asarray(math.asin(vz / speed)),
                   jnp.asarray(azimuth))


def vacuum_path(start, velocity, t):
    """Drag-free positions at times ``t`` (numpy)."""
    t = np.asarray(t, dtype=float)[..., None]
    start, velocity = np.asarray(start, float), np.asarray(velocity, float)
    return start + velocity * t + 0.5 * np.array([0.0, 0.0, -G]) * t * t


def fit_test_cameras(fps: float = 120.0) -> tuple:
    """The two 1280x720 cameras of the judge's fit tests (one beside the line, one oblique
    in front), at ``fps`` (120: one rate, so the tests share the compiled fits)."""
    from vision import look_at
    from vision._calibration import Camera
    from vision._camera import intrinsics

    out = []
    for k, (pos, target) in enumerate([((13.0, 0.3, 5.0), (0.0, 0.0, 1.0)),
                                       ((-10.0, -9.0, 6.5), (0.0, -0.5, 1.0))]):
        rvec, tvec = look_at(pos, target)
        out.append(Camera(f"cam{k}", (1280, 720), intrinsics((1280, 720), 45.0),
                          np.array([-0.05, 0.01, 0.0, 0.0, 0.0]), rvec, tvec, fps))
    return tuple(out)
