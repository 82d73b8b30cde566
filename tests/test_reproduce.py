"""`kickopt reproduce`: the seed papers' claims, marked, with the key numbers."""

import json
import re

from kickopt._cli import main

VERDICTS = {"holds", "does not hold", "not checkable", "computed"}


def _table(capsys, paper):
    assert main(["reproduce", paper, "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table["paper"] == paper
    assert all(row["verdict"] in VERDICTS for row in table["rows"])
    return table


def test_corner_2019(capsys):
    rows = _table(capsys, "corner-2019")["rows"]
    kicks = rows[:3]
    assert [r["claim"].split()[0] for r in kicks] == ["29.5", "23", "35"]
    # The paper's goal kick does not score; its two misses do miss.
    assert [r["verdict"] for r in kicks] == ["does not hold", "holds", "holds"]
    for r in kicks:
        assert "short" in r["ours"]
        along = float(re.search(r"([\d.]+) m along the goal line", r["ours"]).group(1))
        assert along < 20.0  # well short of the goal at 31.35 m (tests/test_physics.py)
    assert "0.220 m" in rows[-1]["ours"] and rows[-1]["verdict"] == "does not hold"


def test_futsal_penalty(capsys):
    table = _table(capsys, "futsal-penalty")
    rows = table["rows"]
    assert rows[0]["verdict"] == "holds"  # the 15.42 deg sight line
    z = float(re.search(r"z ([\d.]+) m", rows[1]["ours"]).group(1))
    assert 4.2 <= z <= 4.4 and rows[1]["verdict"] == "does not hold"  # 21.72 m/s at 38.14 deg
    assert "over the 2 m bar" in rows[1]["ours"]
    assert rows[2]["verdict"] == "does not hold"
    assert "8.84 m/s" in rows[3]["ours"]
    assert rows[-1]["verdict"] == "does not hold"  # 1.40 m touches the post
    windows = {(w["speed_mps"], w["model"]): w["elevation_deg"] for w in table["band_windows"]}
    assert all(w is not None for w in windows.values())
    assert windows[(10, "aero")][0] > windows[(10, "vacuum")][0]  # drag needs a steeper kick
    # Human table too.
    assert main(["reproduce", "futsal-penalty"]) == 0
    assert "DOES NOT HOLD" in capsys.readouterr().out
