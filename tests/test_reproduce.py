"""`kickopt reproduce`: each verdict against a computation written here, not read back from
the code: scipy's DOP853 on seed 000's equations, closed forms for seed 001's drag-free
projectile, and the goal's geometry."""

import json
import math
import re

import pytest
from helpers import seed_corner_reference

from kickopt._cli import main

G = 9.81


def _table(capsys, paper):
    assert main(["reproduce", paper, "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table["paper"] == paper
    return table


def _holds(ok):
    return "holds" if ok else "does not hold"


def test_corner_2019(capsys):
    rows = _table(capsys, "corner-2019")["rows"]
    kicks = rows[:3]
    assert [r["claim"].split()[0] for r in kicks] == ["29.5", "23", "35"]
    # In the paper's frame the goal spans 31.35-38.65 m along the goal line from the corner
    # (x) at the goal line (y = 0): a kick scores only if it gets there.
    for r, speed, claim_goal in zip(kicks, (29.5, 23.0, 35.0), (True, False, False),
                                    strict=True):
        apex, apex_t, end, landed = seed_corner_reference(speed)
        assert r["apex_m"] == pytest.approx(list(apex), abs=1e-5)
        assert r["apex_t_s"] == pytest.approx(apex_t, abs=1e-5)
        assert r["end_m"] == pytest.approx(list(end), abs=1e-5) and r["landed"] is landed
        reaches = end[0] >= 31.35
        assert r["verdict"] == _holds(reaches == claim_goal), r
    radius = math.sqrt(0.20281904 * 2 * 0.45 / (1.2 * math.pi))
    assert f"{radius:.3f} m" in rows[-1]["ours"]
    assert rows[-1]["verdict"] == _holds(abs(radius - 0.11) < 0.005)


def test_the_readme_shows_what_reproduce_computes(capsys):
    # One source of truth: each row of the README's seed-000 table is the command's own.
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    rows = _table(capsys, "corner-2019")["rows"][:3]
    for r in rows:
        speed = r["claim"].split()[0]
        apex = ", ".join(f"{v:.2f}" for v in r["apex_m"])
        end = r["end_m"]
        where = (f"lands at ({end[0]:.2f}, {end[1]:.2f}) m, {r['end_t_s']:.2f} s" if r["landed"]
                 else f"still {end[2]:.2f} m up at ({end[0]:.2f}, {end[1]:.2f}) m at 3 s")
        line = f"| {speed} m/s | ({apex}) m at {r['apex_t_s']:.2f} s | {where} |"
        assert line in readme, line


def _vacuum_height_at_line(v0, theta_deg, distance_m, z0=0.10):
    theta = math.radians(theta_deg)
    t = distance_m / (v0 * math.cos(theta))
    return z0 + v0 * math.sin(theta) * t - 0.5 * G * t * t


def test_futsal_penalty(capsys):
    table = _table(capsys, "futsal-penalty")
    rows = table["rows"]
    d = math.hypot(6.0, 1.40)  # along the ground to the point 1.40 m out on the line
    alpha = math.degrees(math.asin(1.70 / math.sqrt(d * d + 1.70**2)))
    assert rows[0]["verdict"] == _holds(abs(alpha - 15.42) < 0.01)
    v0 = 78.19 / 3.6
    for row, theta in zip(rows[1:3], (38.14, 51.86), strict=True):
        z = _vacuum_height_at_line(v0, theta, d)
        shown = float(re.search(r"z ([\d.]+) m", row["ours"]).group(1))
        assert shown == pytest.approx(z, abs=0.01)
        assert row["verdict"] == _holds(1.70 <= z <= 1.85)
    # The least speed to the band's bottom: v^2 = g (h + sqrt(h^2 + d^2)).
    h = 1.70 - 0.10
    v_min = math.sqrt(G * (h + math.hypot(h, d)))
    assert f"{v_min:.2f} m/s" in rows[3]["ours"]
    assert rows[3]["verdict"] == _holds(abs(v_min * 3.6 - 78.19) < 1.0)
    # "38.14 or 51.86 deg hits the band at any v0 >= 78.19 km/h": the closed form at 25 m/s.
    fast = [_vacuum_height_at_line(25.0, t, d) for t in (38.14, 51.86)]
    assert not any(1.70 <= z <= 1.85 for z in fast)
    assert rows[4]["verdict"] == "does not hold"
    # Geometry: a ball centred 1.40 m out reaches 1.50 m, the post's inner face.
    assert rows[-1]["verdict"] == _holds(1.40 + 0.10 < 1.50)
    windows = {(w["speed_mps"], w["model"]): w["elevation_deg"] for w in table["band_windows"]}
    # Vacuum windows against the closed form: the band's edges are hit at the window's ends.
    for (speed, model), window in windows.items():
        if model != "vacuum" or window is None:
            continue
        lo, hi = window
        assert 1.70 - 0.02 <= _vacuum_height_at_line(speed, lo, d) <= 1.85 + 0.02
        assert 1.70 - 0.02 <= _vacuum_height_at_line(speed, hi, d) <= 1.85 + 0.02
        assert not 1.70 <= _vacuum_height_at_line(speed, lo - 0.2, d) <= 1.85
    assert windows[(10, "aero")][0] > windows[(10, "vacuum")][0]  # drag needs a steeper kick
    # Human table too.
    assert main(["reproduce", "futsal-penalty"]) == 0
    assert "DOES NOT HOLD" in capsys.readouterr().out



def test_the_realistic_scoring_corner_scores_on_the_whole_flight(capsys):
    # The row's kick, parsed from its text, simulated whole (bounces and the frame included)
    # in the paper's 70 m stadium: a goal, crossing inside the goal mouth.
    import kickopt as ko

    row = next(r for r in _table(capsys, "corner-2019")["rows"]
               if r["claim"].startswith("(a realistic scoring corner"))
    numbers = [float(v) for v in re.findall(r"[-+]?\d+(?:\.\d+)?", row["ours"])]
    speed, elevation, azimuth, sidespin = numbers[:4]
    scenario = ko.corner(side="right", pitch_width_m=70.0)
    flight = ko.simulate(ko.Kick.from_cli_units(speed, elevation, azimuth, sidespin),
                         scenario)
    assert ko.Outcome(int(flight.outcome)) is ko.Outcome.GOAL
    x, _, z = (float(v) for v in flight.crossing_position_m)
    assert abs(x) < 3.66 - 0.11 and z < 2.44 - 0.11
    assert float(flight.depth_past_line_m) > 0.0
