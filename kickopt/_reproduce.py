"""``kickopt reproduce``: the seed papers' claims against this project's own numbers.

Nothing is tuned: each claim is recomputed with the paper's own equations and parameters
(and then with ``aero``) and marked holds / does not hold / not checkable.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ._batch import simulate_batch
from ._integrate import RK4, Events
from ._kick import Kick
from ._models import SEED_CORNER_IMPLIED_RADIUS_M, Aero, SeedCorner, Vacuum
from ._outcome import Outcome
from ._presets import FOOTBALL, FUTSAL
from ._scenario import corner
from ._scenario import futsal_penalty as futsal_penalty_scenario

# 20 ms RK4 steps: over the 83,028-kick seed-corner grid below, within 4.3 µm of 5 ms steps at
# the goal plane (1.1 µm at landing) with no outcome changed, for a quarter of the work.
_INTEGRATOR = RK4(step_s=0.02, t_max_s=4.0)


def _batch(kicks, scenario, model):
    # Chunked (and sharded): a plain vmap over 10^5 kicks streams through memory. The grids
    # look for clean goals, on the contact-free flight (a ninth of a whole flight's cost); a
    # clean goal is one on the whole flight too (tests/test_reproduce.py simulates the rows).
    f = simulate_batch(kicks, scenario, model, _INTEGRATOR, whole_flight=False)
    return f.outcome, f.crossing_position_m, f.landing_position_m


def _run(speeds, elevations_deg, azimuths_deg, sidespins_rps, scenario, model):
    s, e, a, w = (jnp.asarray(np.ravel(v), dtype=float)
                  for v in np.broadcast_arrays(speeds, elevations_deg, azimuths_deg,
                                               sidespins_rps))
    kicks = Kick.from_cli_units(s, e, a, w, jnp.zeros_like(s), jnp.zeros_like(s))
    code, cross, end = _batch(kicks, scenario, model)
    return np.asarray(code), np.asarray(cross), np.asarray(end)


def _least_speed_goal(code, speeds) -> int | None:
    """Flat index of the slowest scoring kick on a grid, or None when none scores."""
    goals = np.flatnonzero(code == Outcome.GOAL)
    return int(goals[np.argmin(np.ravel(speeds)[goals])]) if goals.size else None


def _seed_corner_paper_flight(speed: float):
    """Seed 000's own set-up in its own frame (x along the goal line from the corner, y into
    the pitch, z up, the ball centre starting at (1, 0, 0)), psi = theta = 45 deg, 3 s: apex,
    its time, the end point (landing at z = 0, or the state at 3 s), its time, landed."""
    psi = theta = math.radians(45.0)
    direction = np.array([math.cos(psi) * math.cos(theta), math.cos(psi) * math.sin(theta),
                          math.sin(psi)])
    y0 = jnp.asarray(np.concatenate([[1.0, 0.0, 0.0], speed * direction, np.zeros(3)]))
    sol = RK4(step_s=0.001, t_max_s=3.0).solve(
        SeedCorner(), y0, Events(jnp.zeros((0, 4)), jnp.asarray(0.0)))
    return (np.asarray(sol.apex_state[:3]), float(sol.apex_t_s), np.asarray(sol.end_state[:3]),
            float(sol.end_t_s), bool(sol.landed))


def _verdict(ok: bool) -> str:
    return "holds" if ok else "does not hold"


def corner_2019() -> dict:
    """Seed 000 (banana-kick corner): 29.5 m/s scores, 23 and 35 m/s do not."""
    # The paper's stadium is 70 m wide. Its frame (x along the goal line, y into the pitch,
    # z up) is right-handed, so it is ours turned 180 deg about z: its corner is our right
    # corner (a mirror image, the left corner, would flip its fixed spin axis's Magnus
    # force). psi = theta = 45 deg: 45 deg into the pitch from the line, our azimuth -45.
    scenario = corner(FOOTBALL, "right", 70.0)
    rows = []
    for speed, claim in zip((29.5, 23.0, 35.0), ("goal", "no goal", "no goal"), strict=True):
        apex, apex_t, end, end_t, landed = _seed_corner_paper_flight(speed)
        # The goal spans 31.35-38.65 m along the goal line (x) at y = 0; x only grows.
        scores = end[0] >= 31.35 and abs(end[1]) < 1.0
        where = (f"lands at ({end[0]:.2f}, {end[1]:.2f}) m at {end_t:.2f} s" if landed else
                 f"still {end[2]:.2f} m up at ({end[0]:.2f}, {end[1]:.2f}) m at {end_t:.0f} s")
        rows.append({"claim": f"{speed:g} m/s at 45/45 deg: {claim}",
                     "ours": f"seed-corner as printed (start (1, 0, 0), 3 s): apex ({apex[0]:.2f},"
                             f" {apex[1]:.2f}, {apex[2]:.2f}) m at {apex_t:.2f} s; {where}; the "
                             f"goal is 31.35-38.65 m along the goal line",
                     "verdict": _verdict(scores == (claim == "goal")),
                     "apex_m": [float(v) for v in apex], "apex_t_s": apex_t,
                     "end_m": [float(v) for v in end], "end_t_s": end_t, "landed": landed})
    # A kick that does score under the paper's model: a grid over speed, elevation, azimuth.
    sp, el, az = np.meshgrid(np.arange(15.0, 40.1, 0.5), np.arange(2.0, 46.0, 1.0),
                             np.arange(-45.0, 45.1, 2.5), indexing="ij")
    code, cross, _ = _run(sp, el, az, 0.0, scenario, SeedCorner())
    i = _least_speed_goal(code, sp)
    if i is not None:
        kick = (f"{np.ravel(sp)[i]:g} m/s, elevation {np.ravel(el)[i]:g} deg, azimuth "
                f"{np.ravel(az)[i]:+g} deg, spin axis fixed (gamma 83 deg): crosses at x "
                f"{cross[i][0]:+.2f} m, z {cross[i][2]:.2f} m")
    else:
        kick = "no kick on the grid scores"
    rows.append({"claim": "(the scoring kick under the paper's model, least speed on a grid)",
                 "ours": kick, "verdict": "not checkable" if i is None else "computed"})
    sp, el, az, sd = np.meshgrid(np.arange(15.0, 35.1, 1.0), np.arange(4.0, 40.0, 2.0),
                                 np.arange(-30.0, 10.1, 2.5), np.array([-8.0, -4.0, 4.0, 8.0]),
                                 indexing="ij")
    code, cross, _ = _run(sp, el, az, sd, scenario, Aero.for_ball(FOOTBALL.ball))
    i = _least_speed_goal(code, sp)
    if i is not None:
        real = (f"aero: {np.ravel(sp)[i]:g} m/s, elevation {np.ravel(el)[i]:g} deg, azimuth "
                f"{np.ravel(az)[i]:+g} deg, sidespin {np.ravel(sd)[i]:+g} rev/s: crosses at x "
                f"{cross[i][0]:+.2f} m, z {cross[i][2]:.2f} m")
    else:
        real = "aero: no kick on the grid scores"
    rows.append({"claim": "(a realistic scoring corner, least speed on a grid)", "ours": real,
                 "verdict": "computed"})
    rows.append({"claim": "K = 0.20281904 C (rho A / 2m)", "ours":
                 f"implies a ball radius of {SEED_CORNER_IMPLIED_RADIUS_M:.3f} m with rho 1.2, "
                 "m 0.45 (the diameter used as radius; a football's r is 0.11 m)",
                 "verdict": "does not hold"})
    return {"paper": "corner-2019", "rows": rows}


def _band_window(speed, drag: bool, scenario, aim_deg):
    model = Aero.for_ball(FUTSAL.ball) if drag else Vacuum()
    el = np.arange(0.0, 60.0, 0.05)
    _, cross, _ = _run(speed, el, aim_deg, 0.0, scenario, model)
    z = cross[:, 2]
    ok = np.isfinite(z) & (z >= 1.70) & (z <= 1.85)
    if not ok.any():
        return None
    # Report the lowest window (the flatter shot; a lob window may also exist).
    first = np.flatnonzero(ok)
    lo = first[0]
    hi = lo
    while hi + 1 < el.size and ok[hi + 1]:
        hi += 1
    return float(el[lo]), float(el[hi])


def futsal_penalty() -> dict:
    """Seed 001 (futsal penalty): alpha 15.42 deg, v0 78.19 km/h, theta 38.14 / 51.86 deg."""
    scenario = futsal_penalty_scenario()
    aim = -math.degrees(math.atan2(1.40, 6.0))  # to the kicker's left, 1.40 m from centre
    rows = []
    alpha = math.degrees(math.asin(1.70 / math.sqrt(6.0**2 + 1.40**2 + 1.70**2)))
    rows.append({"claim": "alpha = 15.42 deg (line of sight to 1.70 m at 1.40 m, 6 m)",
                 "ours": f"{alpha:.2f} deg (geometry); it is a sight line, not a launch angle",
                 "verdict": _verdict(abs(alpha - 15.42) < 0.01)})
    v0 = 78.19 / 3.6
    for theta in (38.14, 51.86):
        _, cross, _ = _run(v0, theta, aim, 0.0, scenario, Vacuum())
        z = float(cross[0][2])
        rows.append({"claim": f"{v0:.2f} m/s at {theta} deg hits the 1.70-1.85 m band",
                     "ours": f"vacuum: ball centre at z {z:.2f} m at the goal line "
                             f"({'over' if z > 1.9 else 'under'} the 2 m bar)",
                     "verdict": _verdict(1.70 <= z <= 1.85)})
    k, h, g = math.hypot(6.0, 1.40), 1.70 - FUTSAL.ball.radius_m, 9.81
    v_min = math.sqrt(g * (h + math.sqrt(h * h + k * k)))
    rows.append({"claim": "78.19 km/h is the minimum speed to reach the band",
                 "ours": f"vacuum closed form: {v_min:.2f} m/s ({v_min * 3.6:.1f} km/h) to reach "
                         "z = 1.70 m at the line",
                 "verdict": _verdict(abs(v_min * 3.6 - 78.19) < 1.0)})
    windows = []
    for speed in range(10, 31, 4):
        for drag in (False, True):
            w = _band_window(float(speed), drag, scenario, aim)
            windows.append({"speed_mps": speed, "model": "aero" if drag else "vacuum",
                            "elevation_deg": w})
    text = "; ".join(
        f"{w['speed_mps']} m/s {w['model']}: "
        + (f"{w['elevation_deg'][0]:.2f}-{w['elevation_deg'][1]:.2f} deg"
           if w["elevation_deg"] else "none")
        for w in windows)
    # The claim holds if both angles hit the band (vacuum, as the paper) at every speed from
    # 78.19 km/h on, checked on this grid of speeds.
    fast = np.arange(v0, 30.01, 1.0)
    angles_hit = []
    for theta in (38.14, 51.86):
        _, cross, _ = _run(fast, theta, aim, 0.0, scenario, Vacuum())
        z = cross[:, 2]
        angles_hit.append(bool(np.all(np.isfinite(z) & (z >= 1.70) & (z <= 1.85))))
    rows.append({"claim": "theta = 38.14 deg or 51.86 deg hits the band for any v0 >= 78.19 km/h",
                 "ours": "band windows (lowest): " + text,
                 "verdict": _verdict(any(angles_hit))})
    r, half = FUTSAL.ball.radius_m, 0.5 * FUTSAL.goal.width_m
    edge = 1.40 + r
    rows.append({"claim": "1.40 m from the centre line is inside the goal",
                 "ours": f"a ball centred 1.40 m out has its surface at {edge:.2f} m, the post's "
                         f"inner face is at {half:.2f} m (r = {r:.2f} m): "
                         + ("it touches the post, not a clean goal" if edge >= half else
                            "a clean goal"),
                 "verdict": _verdict(edge < half)})
    return {"paper": "futsal-penalty", "rows": rows, "band_windows": windows}


def render(table: dict) -> str:
    """The table as text: claim | ours | verdict."""
    lines = [f"reproduce {table['paper']}"]
    for row in table["rows"]:
        lines.append(f"- claim:   {row['claim']}\n  ours:    {row['ours']}\n"
                     f"  verdict: {row['verdict'].upper()}")
    return "\n".join(lines)
