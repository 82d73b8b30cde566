"""Plain-Python views of a Flight: the ``--json`` contract and the human table."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._flight import Flight
from ._models import SEED_CORNER_IMPLIED_RADIUS_M
from ._outcome import Outcome


def _num(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def flight_to_dict(flight: Flight, *, model: str, integrator: str) -> dict[str, Any]:
    """The ``kickopt simulate --json`` object (without the ``kick`` key, which the CLI adds).

    Arguments:
        flight: an unbatched flight.
        model, integrator: their CLI names.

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
        lx, ly, _ = (float(v) for v in np.asarray(f.end_position_m))
        landing = {"t": float(f.end_t_s), "x": lx, "y": ly}
    notes = []
    if model == "seed-corner":
        notes.append(
            "seed-corner: the paper's K = 0.20281904*C implies a ball radius of "
            f"{SEED_CORNER_IMPLIED_RADIUS_M:.3f} m (its diameter used as radius); the kick's "
            "spin flags are ignored (the paper fixes the spin axis by gamma = 83 deg)"
        )
    return {
        "outcome": Outcome(int(f.outcome)).label,
        "crossing": crossing,
        "apex": {"t": float(f.apex_t_s), "x": ax, "y": ay, "z": az},
        "landing": landing,
        "flight_time_s": float(f.end_t_s),
        "speed_at_crossing_mps": _num(f.speed_at_crossing_mps),
        "margin_m": float(f.margin_m),
        "wall_clearance_m": _num(f.wall_clearance_m),
        "curl_m": float(f.curl_m),
        "model": model,
        "integrator": integrator,
        "notes": notes,
    }


def flight_table(report: dict[str, Any]) -> str:
    """A short human-readable table of a :func:`flight_to_dict` report."""
    rows = [("outcome", report["outcome"].upper())]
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
    rows.append(("margin", f"{report['margin_m']:+.3f} m (inside the clean-entry opening > 0)"))
    if report["wall_clearance_m"] is not None:
        rows.append(("wall clearance", f"{report['wall_clearance_m']:+.3f} m"))
    a = report["apex"]
    rows.append(("apex", f"{a['z']:.2f} m at ({a['x']:+.2f}, {a['y']:+.2f}) m, t = {a['t']:.2f} s"))
    landing = report["landing"]
    if landing is not None:
        rows.append(
            ("landing", f"({landing['x']:+.2f}, {landing['y']:+.2f}) m at t = {landing['t']:.2f} s")
        )
    else:
        rows.append(("landing", f"still in the air at t = {report['flight_time_s']:.2f} s"))
    side = "left" if report["curl_m"] >= 0 else "right"
    rows.append(("lateral curl", f"{abs(report['curl_m']):.2f} m to the kicker's {side}"))
    rows.append(("model, integrator", f"{report['model']}, {report['integrator']}"))
    width = max(len(k) for k, _ in rows)
    lines = [f"{k:<{width}}  {v}" for k, v in rows]
    lines += [f"note: {n}" for n in report["notes"]]
    return "\n".join(lines)
