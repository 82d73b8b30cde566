"""Built-in sweep studies: questions the seed papers asked, answered with a sweep.

``penalty-window`` is seed 001's question: from the futsal penalty mark, aiming 1.40 m to the
side of the centre, which elevations put the ball centre 1.70-1.85 m high at the goal line,
at each launch speed, with and without drag.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import numpy as np

from ._kick import Kick
from ._models import Aero, Vacuum
from ._presets import FUTSAL
from ._scenario import futsal_penalty
from ._sweep import GridSampler, sweep
from ._targets import BAND_HIGH_M, BAND_LOW_M, BAND_OFFSET_M

# Seed 001's claims: theta = 38.14 or 51.86 deg hits the band for any v0 >= 78.19 km/h.
SEED_ELEVATIONS_DEG = (38.14, 51.86)
SEED_MIN_SPEED_MPS = 78.19 / 3.6


def band_windows(elevations_deg: np.ndarray, z_m: np.ndarray, low_m: float,
                 high_m: float) -> list[list[float]]:
    """The elevation intervals where the crossing height lies in ``[low, high]``.

    Edges are interpolated linearly between grid points (the height is smooth in the
    elevation: at 0.05 deg spacing the edge is within about 1e-4 deg).

    Arguments:
        elevations_deg: the grid, increasing.
        z_m: the ball centre's height at the line per elevation (NaN: never reaches it).
        low_m, high_m: the band.

    Returns:
        ``[[lo, hi], ...]`` in degrees, increasing.
    """
    e, z = np.asarray(elevations_deg, float), np.asarray(z_m, float)
    inside = np.isfinite(z) & (z >= low_m) & (z <= high_m)

    def edge(i, j):  # between grid points i (one side) and j (the other)
        if not (np.isfinite(z[i]) and np.isfinite(z[j])):
            return float(e[j] if inside[j] else e[i])
        bound = low_m if (min(z[i], z[j]) < low_m <= max(z[i], z[j])) else high_m
        if z[j] == z[i]:
            return float(e[i])
        return float(e[i] + (bound - z[i]) / (z[j] - z[i]) * (e[j] - e[i]))

    windows = []
    i = 0
    while i < e.size:
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < e.size and inside[j + 1]:
            j += 1
        lo = float(e[0]) if i == 0 else edge(i - 1, i)
        hi = float(e[-1]) if j == e.size - 1 else edge(j, j + 1)
        windows.append([lo, hi])
        i = j + 1
    return windows


def penalty_window(
    speeds_mps: np.ndarray | None = None,
    *,
    elevation_step_deg: float = 0.05,
    max_elevation_deg: float = 70.0,
    tolerance_m: float = 1e-3,
    side: str = "left",
    models: tuple[str, ...] = ("vacuum", "aero"),
    integrator=None,
    devices=None,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Seed 001's penalty window: for each speed, the elevations that hit the band.

    Arguments:
        speeds_mps: launch speeds (default 8 to 30 m/s every 0.25 m/s).
        elevation_step_deg: elevation grid spacing.
        max_elevation_deg: the grid runs from 0 to this.
        tolerance_m: goal-plane accuracy of the sweeps, m.
        side: aim ``left`` (x = -1.40 m) or ``right``.
        models: ``vacuum`` (no drag) and/or ``aero``.
        integrator: an RK4 to use instead of choosing one per model.
        devices: devices to shard over (default all).
        progress: ``progress(done, total)`` over both sweeps.

    Returns:
        ``{"scenario", "band", "aim_azimuth_deg", "windows": {"vacuum": [...], "aero":
        [...]}, "seed", "integrators"}``; each window row is ``{"speed_mps",
        "elevation_deg": [[lo, hi], ...], "width_deg"}``.
    """
    speeds = np.arange(8.0, 30.0 + 1e-9, 0.25) if speeds_mps is None else np.asarray(
        speeds_mps, float)
    elevations = np.arange(0.0, max_elevation_deg + 1e-9, elevation_step_deg)
    scenario = futsal_penalty()
    x_m = (-1.0 if side == "left" else 1.0) * BAND_OFFSET_M
    # Azimuth is measured clockwise from the line to the goal centre, positive towards +x.
    distance = -float(np.asarray(scenario.ball_position_m)[1])
    aim_deg = math.degrees(math.atan2(x_m, distance))
    sampler = GridSampler(("speed", "elevation"),
                          (jax.device_put(speeds), jax.device_put(elevations)))
    kick = Kick.from_cli_units(speeds[0], 0.0, aim_deg, 0.0, 0.0)
    known = {"vacuum": Vacuum, "aero": lambda: Aero.for_ball(FUTSAL.ball)}
    models = {name: known[name]() for name in models}
    windows, integrators = {}, {}
    for k, (name, model) in enumerate(models.items()):
        def report(done, total, k=k):
            if progress is not None:
                progress(k * total + done, len(models) * total)

        # The band is a question about the flight's height at the line, before any contact.
        result = sweep(sampler, sampler.size, kick, scenario, model, tolerance_m=tolerance_m,
                       integrator=integrator, devices=devices, progress=report,
                       whole_flight=False)
        z = result.outputs["crossing_z_m"].reshape(sampler.shape)
        rows = []
        for i, speed in enumerate(speeds):
            w = band_windows(elevations, z[i], BAND_LOW_M, BAND_HIGH_M)
            rows.append({"speed_mps": float(speed), "elevation_deg": w,
                         "width_deg": float(sum(hi - lo for lo, hi in w))})
        windows[name] = rows
        integrators[name] = {"name": "rk4", "step_s": result.integrator.step_s,
                             "pilot_error_m": result.pilot_error_m}
    return {"study": "penalty-window", "scenario": scenario.name,
            "band": {"low_m": BAND_LOW_M, "high_m": BAND_HIGH_M, "x_m": x_m},
            "aim_azimuth_deg": aim_deg, "elevation_step_deg": elevation_step_deg,
            "windows": windows,
            "seed": {"elevations_deg": list(SEED_ELEVATIONS_DEG),
                     "min_speed_mps": SEED_MIN_SPEED_MPS},
            "integrators": integrators}
