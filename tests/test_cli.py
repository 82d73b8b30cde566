"""``kickopt simulate``: the --json contract, the table, the plot, and one-line input errors."""

import json
import os
import subprocess
import sys

import pytest
from helpers import run_cli as run

from kickopt._cli import main


@pytest.fixture(autouse=True)
def _no_user_cache(monkeypatch):
    monkeypatch.setenv("KICKOPT_NO_CACHE", "1")


def test_json_contract_and_round_trip_with_the_api(capsys):
    code, out, err = run(capsys, "simulate", "--scenario", "penalty", "--speed", "25",
                         "--elevation", "8", "--azimuth", "5", "--sidespin", "3", "--json")
    assert code == 0, err
    report = json.loads(out)
    for key in ("outcome", "crossing", "apex", "landing", "speed_at_crossing_mps", "margin_m",
                "model", "integrator", "kick"):
        assert key in report
    assert report["outcome"] == "goal"
    assert set(report["crossing"]) == {"t", "x", "y", "z"}
    assert set(report["apex"]) == {"t", "x", "y", "z"}
    # Into the net without touching the ground: no landing; the flight ends in the net.
    assert report["landing"] is None
    assert set(report["end"]) == {"t", "x", "y", "z", "reason"}
    assert report["end"]["reason"] == "in-net" and report["outcome_detail"] == "clean"
    assert [c["surface"] for c in report["contacts"]] == ["net"]
    assert set(report["contacts"][0]) == {"t", "surface", "part", "position", "velocity_in",
                                          "velocity_out", "spin_out"}
    assert report["depth_past_line_m"] > 0
    assert report["kick"]["speed_mps"] == 25.0 and report["kick"]["sidespin_rps"] == 3.0
    assert (report["model"], report["integrator"]) == ("aero", "rk4")
    import kickopt as ko

    flight = ko.simulate(ko.Kick.from_cli_units(25.0, 8.0, 5.0, 3.0, 0.0), ko.penalty())
    assert report["crossing"]["x"] == pytest.approx(float(flight.crossing_position_m[0]))
    assert report["crossing"]["z"] == pytest.approx(float(flight.crossing_position_m[2]))
    assert report["end"]["y"] == pytest.approx(float(flight.end_position_m[1]))
    assert report["depth_past_line_m"] == pytest.approx(float(flight.depth_past_line_m))


@pytest.mark.parametrize("y_m, detail", [
    (0.05, "stopped on the goal line, not wholly over it"),   # centre past the line's edge
    (-0.20, "stopped on the goal line, not wholly over it"),  # 2 cm of it over the line
    (-0.24, "stopped before the goal line"),                  # 1 cm short of the line
])
def test_a_ball_at_rest_on_the_line_is_said_to_be_there(capsys, y_m, detail):
    # Law 1: a 12 cm line whose goal-side edge is y = 0; a 0.11 m ball placed at rest.
    code, out, err = run(capsys, "simulate", "--scenario", "penalty", "--speed", "0",
                         "--elevation", "0", "--from", f"0,{y_m}", "--json")
    report = json.loads(out)
    assert code == 0, err
    assert report["outcome"] == "short" and report["outcome_detail"] == detail
    assert report["depth_past_line_m"] == pytest.approx(y_m - 0.11, abs=1e-6)


def test_skidding_penalty_and_a_contact_in_words(capsys):
    # The reported kick: low, it skids in off the grass (a goal), and the table says how.
    code, out, err = run(capsys, "simulate", "--scenario", "penalty", "--speed", "25",
                         "--elevation", "1", "--azimuth", "5")
    assert code == 0, err
    assert "GOAL, along the ground" in out and "contact, ground" in out
    code, out, err = run(capsys, "simulate", "--scenario", "penalty", "--speed", "0",
                         "--elevation", "-90", "--from", "0.5,0.6", "--json")
    report = json.loads(out)
    assert code == 0, err
    assert report["outcome"] == "goal" and report["end"]["reason"] == "stopped"


def test_short_kick_has_null_crossing(capsys):
    # On grass (rolling deceleration 0.82 m/s^2) a 3 m/s kick stops within 5 s and 6 m.
    code, out, _ = run(capsys, "simulate", "--scenario", "penalty", "--speed", "3",
                       "--elevation", "5", "--json")
    report = json.loads(out)
    assert code == 0 and report["crossing"] is None and report["outcome"] == "short"
    assert report["speed_at_crossing_mps"] is None
    assert report["end"]["reason"] == "stopped" and report["depth_past_line_m"] < 0
    assert -11.0 < report["end"]["y"] < -11.0 + 3.0**2 / (2 * 0.82)
    # On the futsal court (0.15 m/s^2) the same kick still rolls when t_max (5 s) comes.
    code, out, _ = run(capsys, "simulate", "--scenario", "futsal-second-penalty", "--speed",
                       "3", "--elevation", "5", "--json")
    report = json.loads(out)
    assert report["outcome"] == "short" and report["end"]["reason"] == "t-max"


def test_table_and_plot(capsys, tmp_path):
    png = tmp_path / "free.png"
    code, out, err = run(capsys, "simulate", "--scenario", "free-kick", "--from", "4,-22",
                         "--speed", "26", "--elevation", "17", "--sidespin", "5",
                         "--plot", str(png))
    assert code == 0, err
    for word in ("outcome", "crossing", "apex", "speed at goal line", "km/h", "lateral curl",
                 "wall clearance"):
        assert word in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["free.png"]  # no temporary left behind


def test_seed_corner_output_flags_the_implied_radius(capsys):
    code, out, _ = run(capsys, "simulate", "--model", "seed-corner", "--speed", "29.5",
                       "--elevation", "45", "--json")
    assert code == 0
    assert "0.220 m" in json.loads(out)["notes"][0]


@pytest.mark.parametrize(
    "argv,flag",
    [
        (["--speed", "-3"], "--speed"),
        (["--elevation", "-91"], "--elevation"),
        (["--elevation", "90"], "--elevation"),
        (["--elevation", "-95"], "--elevation"),
        (["--elevation", "nan"], "--elevation"),
        (["--speed", "inf"], "--speed"),
        (["--sidespin", "99"], "--sidespin"),
        (["--preset", "rugby"], "--preset"),
        (["--scenario", "throw-in"], "--scenario"),
        (["--from", "1,2,3,4"], "--from"),
        (["--from", "a,b"], "--from"),
        (["--from", "0,5"], "out of play"),
        (["--surface", "ice"], "--surface"),
        (["--scenario", "futsal-penalty", "--preset", "football"], "--preset futsal"),
        (["--scenario", "free-kick", "--wall-height", "7"], "--wall-height"),
        (["--plot", "out.jpg"], "--plot"),
        (["--plot", "/nonexistent/dir/x.png"], "--plot"),
        (["--model", "magic"], "--model"),
        (["--scenario", "penalty", "--preset", "futsal"], "futsal-penalty"),
        (["--pitch-width", "70", "--scenario", "penalty"], "--pitch-width"),
        (["--plot", "/proc/kickopt.png"], "cannot write"),
        (["--scenario", "x" * 500], "--scenario"),
        (["--from", "-5," + "9" * 500], "--from"),
        (["--from=1e9,-20"], "|x| <= 45 m"),
        (["--from=0,-130"], "y >= -120 m"),
        (["--scenario", "futsal-penalty", "--from=13,-6"], "|x| <= 12.5 m"),
        (["--from=0,-20,50"], "above 10 m"),
        (["--scenario", "corner", "--pitch-width", "95"], "to 90 m"),
    ],
)
def test_bad_input_is_one_line_with_exit_2(capsys, argv, flag):
    code, out, err = run(capsys, "simulate", *argv)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0] and "Traceback" not in err


def test_bad_input_through_argparse_exits_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--speed", "fast"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--speed" in err


@pytest.mark.parametrize("command", ["solve", "sweep"])
def test_a_negative_seed_is_bad_input(capsys, command):
    with pytest.raises(SystemExit) as info:
        main([command, "--seed", "-3"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "[0, 4294967295]" in err


def test_console_script_end_to_end(tmp_path):
    env = dict(os.environ, KICKOPT_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("KICKOPT_NO_CACHE")
    exe = os.path.join(os.path.dirname(sys.executable), "kickopt")
    proc = subprocess.run([exe, "simulate", "--scenario", "corner", "--json"], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["scenario"] == "corner-left"
    assert any((tmp_path / "cache").iterdir())  # the persistent compilation cache is used
    bad = subprocess.run([exe, "simulate", "--speed", "-1"], env=env, capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_error_messages_quote_at_most_80_characters_of_a_value(capsys):
    for argv in (["--scenario", "x" * 500], ["--from", "1," + "9" * 500],
                 ["--plot", "a" * 300 + ".jpg"]):
        code, _, err = run(capsys, "simulate", *argv)
        assert code == 2 and len(err) < 400 and "x" * 81 not in err and "9" * 81 not in err


def test_a_directory_named_like_a_png_is_refused_before_any_work(capsys, tmp_path):
    target = tmp_path / "dir.png"
    target.mkdir()
    code, out, err = run(capsys, "simulate", "--json", "--plot", str(target))
    assert code == 2 and out == "" and "directory" in err


def test_negative_values_follow_value_flags_without_an_equals_sign(capsys):
    # A left-side free kick and a head wind, written as a user types them.
    code, out, err = run(capsys, "simulate", "--scenario", "free-kick", "--from", "-5,-22",
                         "--wind", "-2,-1", "--azimuth", "-3", "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["kick"]["from"][:2] == [-5.0, -22.0] and report["kick"]["azimuth_deg"] == -3.0


def test_version_and_help_with_defaults(capsys):
    from importlib.metadata import version

    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"kickopt {version('kickopt')}"
    code, out, _ = run(capsys, "simulate", "--help")
    assert code == 0
    # every flag that has a default says it, with its unit where it has one
    assert "(default: 27.0)" in out and "m/s" in out
    wind = out.split("\n  --wind VX,VY[,VZ]")[1].split("\n  --")[0]
    assert "m/s" in wind


def test_an_internal_error_is_not_reported_as_bad_input(capsys, monkeypatch):
    import kickopt._flight

    def broken(*args, **kwargs):
        raise ValueError("an invariant of the integrator broke")

    monkeypatch.setattr(kickopt._flight, "simulate", broken)
    code, out, err = run(capsys, "simulate", "--json")
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and "internal error" in err and "Traceback" not in err


def test_the_solver_parameter_list_matches_the_library():
    from kickopt._cli._solve import PARAMETERS
    from kickopt._solve import PARAMETERS as LIBRARY

    assert PARAMETERS == LIBRARY


def test_json_output_is_strict_json():
    # json.dumps writes NaN and Infinity, which jq and JavaScript refuse: null instead.
    from kickopt._cli._args import json_text

    text = json_text({"sigma": float("inf"), "rows": [float("nan"), 1.5, -0.0, (2, None)],
                      "nested": {"x": float("-inf"), "ok": "Infinity", "n": 3}})
    assert json.loads(text) == {"sigma": None, "rows": [None, 1.5, 0.0, [2, None]],
                                "nested": {"x": None, "ok": "Infinity", "n": 3}}
    assert "NaN" not in text and "Infinity" not in text.replace('"Infinity"', "")
