"""Plain-Python views of a Flight: the ``--json`` contract and the human table."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._flight import Flight
from ._models import SEED_CORNER_IMPLIED_RADIUS_M
from ._outcome import Outcome
from ._world import END_REASONS, PART_NAMES, SURFACE_NAMES

TWO_PI = 2.0 * math.pi


def _num(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _xyz(v, scale: float = 1.0) -> dict[str, float]:
    x, y, z = (float(c) * scale for c in np.asarray(v))
    return {"x": x, "y": y, "z": z}


def contacts_to_list(flight: Flight) -> list[dict[str, Any]]:
    """The flight's contacts in order: time (s), surface, which part, ball centre (m),
    velocity before and after (m/s), spin after (rev/s)."""
    out = []
    for i in range(int(flight.contact_count)):
        code = int(flight.contact_surface[i])
        if code < 0:  # past the recorded ones
            break
        out.append({"t": float(flight.contact_t_s[i]), "surface": SURFACE_NAMES[code],
                    "part": PART_NAMES[code],
                    "position": _xyz(flight.contact_position_m[i]),
                    "velocity_in": _xyz(flight.contact_velocity_in_mps[i]),
                    "velocity_out": _xyz(flight.contact_velocity_out_mps[i]),
                    "spin_out": _xyz(flight.contact_spin_out_radps[i], 1.0 / TWO_PI)})
    return out


def describe(outcome: str, contacts: list[dict[str, Any]], end_reason: str,
             goal_t_s: float | None, on_line: bool = False) -> str:
    """How the outcome came about, in words: ``"in off the right post"``, ``"off the bar
    and out"``, ``"into the side netting"``, ... (``on_line``: the ball ended over part of
    the goal line.)"""
    frame = [c for c in contacts if c["surface"] in ("post", "bar")]
    if outcome == "goal":
        before = [c for c in frame if goal_t_s is None or c["t"] <= goal_t_s]
        bounces = [c for c in contacts if c["surface"] == "ground"
                   and (goal_t_s is None or c["t"] <= goal_t_s)]
        if before:
            return f"in off the {before[-1]['part']}"
        if bounces and bounces[-1]["velocity_out"]["z"] == 0.0:
            return "along the ground"
        if bounces:
            return "after a bounce" if len(bounces) == 1 else f"after {len(bounces)} bounces"
        return "clean"
    if outcome == "woodwork":
        first = frame[0]["part"] if frame else "frame"
        tail = {"out-of-play": " and out", "stopped": " and stopped",
                "in-net": "", "t-max": " and back into play"}.get(end_reason, "")
        return f"off the {first}{tail}"
    if outcome == "wide":
        return ("into the side netting" if any(c["surface"] == "side-netting" for c in contacts)
                else "beside the goal")
    if outcome == "over":
        return "over the bar"
    if outcome == "blocked":
        return "blocked by the wall"
    if end_reason == "out-of-play":
        return "out over the touch line"
    if end_reason == "stopped" and on_line:
        return "stopped on the goal line, not wholly over it"
    return {"stopped": "stopped before the goal line", "t-max": "still short at t_max"}.get(
        end_reason, "never wholly over the line")


def flight_to_dict(flight: Flight, *, model: str, integrator: str, ball_radius_m: float,
                   line_width_m: float) -> dict[str, Any]:
    """The ``kickopt simulate --json`` object (without the ``kick`` key, which the CLI adds).

    Arguments:
        flight: an unbatched flight.
        model, integrator: their CLI names.
        ball_radius_m, line_width_m: the ball's radius and the goal line's width (its
            goal-side edge at y = 0), m: a ball that stops over part of the line is said to.

    Returns:
        JSON-ready dict: outcome, crossing, apex, landing, speeds, margin, ...
    """
    f = flight
    crossing = None
    if bool(f.crossed):
        x, y, z = (float(v) for v in np.asarray(f.crossing_position_m))
        crossing = {"t": float(f.crossing_t_s), "x": x, "y": y, "z": z}
    ax, ay, az = (float(v) for v in np.asarray(f.apex_position_m))
    landing = None
    if bool(f.landed):
        lx, ly, _ = (float(v) for v in np.asarray(f.landing_position_m))
        landing = {"t": float(f.landing_t_s), "x": lx, "y": ly}
    notes = []
    if model == "seed-corner":
        notes.append(
            "seed-corner: the paper's K = 0.20281904*C implies a ball radius of "
            f"{SEED_CORNER_IMPLIED_RADIUS_M:.3f} m (its diameter used as radius); the kick's "
            "spin flags are ignored (the paper fixes the spin axis by gamma = 83 deg)"
        )
    outcome = Outcome(int(f.outcome)).label
    contacts = contacts_to_list(f)
    reason = END_REASONS[int(f.end_reason)]
    ex, ey, ez = (float(v) for v in np.asarray(f.end_position_m))
    # Over part of the line: the ball's goal-side point past its outer edge (y = -width).
    on_line = ey + ball_radius_m > -line_width_m
    return {
        "outcome": outcome,
        "outcome_detail": describe(outcome, contacts, reason, _num(f.goal_t_s), on_line),
        "crossing": crossing,
        "apex": {"t": float(f.apex_t_s), "x": ax, "y": ay, "z": az},
        "landing": landing,
        "flight_time_s": float(f.end_t_s),
        "speed_at_crossing_mps": _num(f.speed_at_crossing_mps),
        "margin_m": float(f.margin_m),
        "depth_past_line_m": float(f.depth_past_line_m),
        "goal_t_s": _num(f.goal_t_s),
        "contacts": contacts,
        "end": {"t": float(f.end_t_s), "x": ex, "y": ey, "z": ez, "reason": reason},
        "wall_clearance_m": _num(f.wall_clearance_m),
        "curl_m": float(f.curl_m),
        "model": model,
        "integrator": integrator,
        "notes": notes,
    }


def flight_table(report: dict[str, Any]) -> str:
    """A short human-readable table of a :func:`flight_to_dict` report."""
    rows = [("outcome", f"{report['outcome'].upper()}, {report['outcome_detail']}")]
    c = report["crossing"]
    if c is not None:
        rows += [
            ("crossing x, z", f"{c['x']:+.3f} m, {c['z']:.3f} m  (at t = {c['t']:.3f} s)"),
            (
                "speed at goal line",
                f"{report['speed_at_crossing_mps']:.2f} m/s "
                f"({report['speed_at_crossing_mps'] * 3.6:.1f} km/h)",
            ),
        ]
    else:
        rows.append(("crossing", "never reaches the goal line"))
    depth = report["depth_past_line_m"]
    where = ("where its centre crossed the goal plane; " if c is not None and depth < 0
             else "")
    rows.append(("margin", f"{report['margin_m']:+.3f} m ({where}> 0: inside the clean-entry "
                           "opening)"))
    rows.append(("whole ball past line", f"{depth:+.3f} m" + ("" if depth >= 0 else
                                                             " (never wholly over it)")))
    if report["wall_clearance_m"] is not None:
        rows.append(("wall clearance", f"{report['wall_clearance_m']:+.3f} m"))
    a = report["apex"]
    rows.append(("apex", f"{a['z']:.2f} m at ({a['x']:+.2f}, {a['y']:+.2f}) m, t = {a['t']:.2f} s"))
    landing = report["landing"]
    if landing is not None:
        rows.append(("first bounce",
                     f"({landing['x']:+.2f}, {landing['y']:+.2f}) m at t = {landing['t']:.2f} s"))
    else:
        rows.append(("first bounce", "never touches the ground"))
    for c in report["contacts"]:
        p, v = c["position"], c["velocity_out"]
        speed = math.sqrt(v["x"] ** 2 + v["y"] ** 2 + v["z"] ** 2)
        rows.append((f"contact, {c['part']}",
                     f"t = {c['t']:.3f} s at ({p['x']:+.2f}, {p['y']:+.2f}, {p['z']:.2f}) m, "
                     f"leaves at {speed:.1f} m/s"))
    end = report["end"]
    rows.append(("end", f"{end['reason']} at ({end['x']:+.2f}, {end['y']:+.2f}, "
                        f"{end['z']:.2f}) m, t = {end['t']:.2f} s"))
    side = "left" if report["curl_m"] >= 0 else "right"
    rows.append(("lateral curl", f"{abs(report['curl_m']):.2f} m to the kicker's {side}"))
    rows.append(("model, integrator", f"{report['model']}, {report['integrator']}"))
    width = max(len(k) for k, _ in rows)
    lines = [f"{k:<{width}}  {v}" for k, v in rows]
    lines += [f"note: {n}" for n in report["notes"]]
    return "\n".join(lines)
