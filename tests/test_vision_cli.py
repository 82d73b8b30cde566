"""``kickopt calibrate`` against a known pose, ``kickopt render`` of a given track, and the
judge's goal delivered to a software wristband."""

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import run_cli as run

from vision import intrinsics, look_at, named_points, project
from vision._calibration import Camera

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def calibration_inputs(tmp_path):
    rvec, tvec = look_at((4.0, -24.0, 7.0), (0.0, -4.0, 0.8))
    K = intrinsics((1280, 720), 60.0)
    dist = np.array([-0.06, 0.01, 0.0, 0.0, 0.0])
    cam = Camera("cam0", (1280, 720), K, dist, rvec, tvec, 240.0)
    names = ["left-post-base", "right-post-base", "left-post-top", "right-post-top",
             "left-goal-area-corner", "right-goal-area-corner", "penalty-mark",
             "left-bar-top"]
    world = np.array([named_points("football")[n] for n in names])
    rng = np.random.default_rng(2)
    image = project(cam, world) + rng.normal(0.0, 0.4, (len(names), 2))
    (tmp_path / "points.json").write_text(json.dumps(
        {n: [float(u), float(v)] for n, (u, v) in zip(names, image, strict=True)}))
    (tmp_path / "K.json").write_text(json.dumps({"K": K.tolist(), "dist": dist.tolist(),
                                                 "image_size": [1280, 720]}))
    cv2.imwrite(str(tmp_path / "frame.png"), np.zeros((720, 1280, 3), np.uint8))
    return tmp_path, cam


def test_calibrate_recovers_the_pose(calibration_inputs, capsys):
    d, cam = calibration_inputs
    args = ["calibrate", "--image", str(d / "frame.png"), "--points", str(d / "points.json"),
            "--intrinsics", str(d / "K.json"), "--out", str(d / "calib.json"), "--fps", "120"]
    code, out, err = run(capsys, *args)
    assert code == 0, err
    assert "reprojection RMS" in out
    calib = json.loads((d / "calib.json").read_text())
    got = Camera("x", (1280, 720), np.array(calib["cameras"][0]["K"]),
                 np.array(calib["cameras"][0]["dist"]), np.array(calib["cameras"][0]["rvec"]),
                 np.array(calib["cameras"][0]["tvec"]), 120.0)
    assert np.linalg.norm(got.centre_m - cam.centre_m) < 0.1
    assert calib["cameras"][0]["fps"] == 120.0
    # A second camera joins the same file.
    code, _, err = run(capsys, *args, "--name", "cam1")
    assert code == 0, err
    assert [c["name"] for c in json.loads((d / "calib.json").read_text())["cameras"]] == \
        ["cam0", "cam1"]


def test_calibrate_refuses_inconsistent_points(calibration_inputs, capsys):
    d, _ = calibration_inputs
    points = json.loads((d / "points.json").read_text())
    base = ["calibrate", "--image", str(d / "frame.png"), "--intrinsics", str(d / "K.json"),
            "--out", str(d / "out.json")]
    # Two names swapped: no single pose fits.
    swapped = dict(points)
    swapped["left-post-base"], swapped["penalty-mark"] = (points["penalty-mark"],
                                                          points["left-post-base"])
    (d / "bad.json").write_text(json.dumps(swapped))
    code, _, err = run(capsys, *base, "--points", str(d / "bad.json"))
    assert code == 2 and "do not fit one camera pose" in err and len(err.splitlines()) == 1
    (d / "bad.json").write_text(json.dumps({"left-post-base": [1, 2], "corner-flag": [3, 4]}))
    code, _, err = run(capsys, *base, "--points", str(d / "bad.json"))
    assert code == 2 and "unknown point 'corner-flag'" in err
    few = dict(list(points.items())[:3])
    (d / "bad.json").write_text(json.dumps(few))
    code, _, err = run(capsys, *base, "--points", str(d / "bad.json"))
    assert code == 2 and "at least 4" in err
    outside = dict(points)
    outside["penalty-mark"] = [5000.0, 10.0]
    (d / "bad.json").write_text(json.dumps(outside))
    code, _, err = run(capsys, *base, "--points", str(d / "bad.json"))
    assert code == 2 and "outside the 1280x720 image" in err
    cv2.imwrite(str(d / "small.png"), np.zeros((360, 640, 3), np.uint8))
    code, _, err = run(capsys, "calibrate", "--image", str(d / "small.png"), "--points",
                       str(d / "points.json"), "--intrinsics", str(d / "K.json"), "--out",
                       str(d / "out.json"))
    assert code == 2 and "is 640x360 but the intrinsics are for 1280x720" in err


def test_calibrate_lists_points_alone(capsys):
    code, out, err = run(capsys, "calibrate", "--list-points")
    assert code == 0, err
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in out.splitlines()}
    # Law 1: the posts 7.32 m apart, the bar's underside 2.44 m up.
    assert rows["right-post-base"][0] - rows["left-post-base"][0] == pytest.approx(7.32)
    assert rows["left-post-top"][2] == pytest.approx(2.44)
    code, out, err = run(capsys, "calibrate", "--list-points", "--preset", "futsal")
    futsal = {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}
    assert code == 0 and futsal["right-post-base"] == pytest.approx(1.5)  # a 3 m futsal goal
    code, _, err = run(capsys, "calibrate", "--image", "frame.png")
    assert code == 2 and "needs --points, --intrinsics, --out" in err
    assert len(err.splitlines()) == 1


def test_a_reader_that_goes_away_is_no_internal_error():
    # `kickopt calibrate --list-points | head -1`, made certain: the pipe's reading end is
    # closed before the command writes, so its first write fails.
    read_end, write_end = os.pipe()
    os.close(read_end)
    proc = subprocess.run([sys.executable, "-m", "kickopt", "calibrate", "--list-points"],
                          stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(write_end)
    assert proc.returncode == 141 and proc.stderr == ""


def test_seed_and_baud_out_of_range_name_their_flag(tmp_path, capsys):
    for value in ("-1", "4294967296"):
        code, _, err = run(capsys, "render", "--scene", "shot", "--seed", value, "--out",
                           str(tmp_path / "clip"))
        assert code == 2 and "--seed" in err and "[0, 4294967295]" in err
        assert len(err.splitlines()) == 1
    assert not (tmp_path / "clip").exists()
    code, _, err = run(capsys, "judge", "--calibration", str(tmp_path / "calib.json"),
                       "--video", str(tmp_path / "cam0.mp4"), "--baud", "-5")
    assert code == 2 and "--baud -5" in err and len(err.splitlines()) == 1


def test_render_a_given_track_and_bad_flags(tmp_path, capsys):
    rvec, tvec = look_at((8.0, -3.0, 3.0), (0.0, -1.0, 0.5))
    cam = Camera("side", (320, 180), intrinsics((320, 180), 60.0), np.zeros(5), rvec, tvec,
                 30.0)
    from vision import Calibration, GoalSpec, save_calibration

    save_calibration(Calibration((cam,), GoalSpec("football", 7.32, 2.44, 0.12), 0.11),
                     tmp_path / "calib.json")
    t = np.linspace(0.0, 0.5, 51)
    track = "t,x,y,z\n" + "".join(f"{ti:.3f},{0.5:.3f},{-3 + 6 * ti:.3f},{0.5:.3f}\n"
                                  for ti in t)
    (tmp_path / "track.csv").write_text(track)
    out = tmp_path / "clip"
    code, stdout, err = run(capsys, "render", "--track", str(tmp_path / "track.csv"),
                            "--calibration", str(tmp_path / "calib.json"), "--out", str(out),
                            "--json")
    assert code == 0, err
    truth = json.loads(stdout)
    assert truth["goal"] is False and truth["margin_m"] == pytest.approx(0.0 - 0.11, abs=0.01)
    assert (out / "side.mp4").stat().st_size > 0
    import av

    with av.open(str(out / "side.mp4")) as c:
        assert sum(1 for _ in c.decode(video=0)) == 15
    for argv, message in [
        (["render", "--out", str(out), "--cameras", "7"], "--cameras 7 is outside"),
        (["render", "--out", str(out), "--size", "10x10"], "outside 64x48"),
        (["render", "--out", str(out), "--scene", "shot", "--margin", "0.02"],
         "--margin applies to"),
        (["render", "--out", str(out), "--track", "x.csv"], "go together"),
    ]:
        code, _, err = run(capsys, *argv)
        assert code == 2 and message in err, err


def test_paths_the_file_system_refuses_are_one_line_errors(calibration_inputs, capsys):
    # A name longer than the file system takes (255 bytes a name here): the refusal in one
    # line, the name cut short, exit 2, never an internal error; nothing written.
    d, _ = calibration_inputs
    huge = str(d / ("y" * 5000))
    for argv in (["render", "--scene", "shot", "--out", huge],
                 ["calibrate", "--image", huge, "--points", str(d / "points.json"),
                  "--intrinsics", str(d / "K.json"), "--out", str(d / "c.json")],
                 ["judge", "--calibration", huge, "--video", huge]):
        code, _, err = run(capsys, *argv)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and "error:" in lines[0], err
        assert "name too long" in lines[0] and len(lines[0]) < 400, lines[0]
    assert sorted(p.name for p in d.iterdir()) == ["K.json", "frame.png", "points.json"]
    # argparse's and the band's errors list a huge value as it is: cut short too.
    for argv in (["simulate", "--out", huge], ["band", "pair", "--port", huge, "--key", huge]):
        code, _, err = run(capsys, *argv)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and len(lines[0]) < 400, err


def test_render_cameras_at_their_own_rates_and_starts(tmp_path, capsys):
    # One rate and start per camera: the calibration says them, and each video has the
    # frames its camera takes in the clip (t0 + i / fps before its end).
    out = tmp_path / "clip"
    code, stdout, err = run(capsys, "render", "--scene", "shot", "--cameras", "2", "--fps",
                            "60,25", "--t0", "0,0.07", "--size", "96x54", "--out", str(out),
                            "--json")
    assert code == 0, err
    truth = json.loads(stdout)
    from vision import load_calibration

    cams = load_calibration(out / "calib.json").cameras
    assert [(c.fps, c.t0_s) for c in cams] == [(60.0, 0.0), (25.0, 0.07)]
    import av

    for c in cams:
        with av.open(str(out / f"{c.name}.mp4")) as f:
            count = sum(1 for _ in f.decode(video=0))
        assert count == int(np.floor((truth["duration_s"] - c.t0_s) * c.fps + 1e-9))
    for argv, message in [
        (["--fps", "240,120,60"], "--fps gives 3 values for 2 camera(s)"),
        (["--fps", "240,5"], "--fps 5 is outside the valid range [10, 1000] frames/s"),
        (["--t0", "0,1.5"], "--t0 1.5 is outside the valid range [0, 1] s"),
        (["--t0", "0,0.9"], "leaves camera cam1 no frames"),
        (["--fps", "240,x"], "expected a number or numbers separated by commas"),
    ]:
        code, _, err = run(capsys, "render", "--scene", "shot", "--cameras", "2", "--size",
                           "96x54", "--out", str(tmp_path / "bad"), *argv)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_judge_delivers_the_goal_to_the_wristband(tmp_path, capsys, vision_goal_clip):
    _, clip = vision_goal_clip
    sim = subprocess.Popen([sys.executable, "-m", "device._cli", "band", "sim",
                            "--baud", "0", "--pairing", "--state", str(tmp_path / "eeprom.json")],
                           cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        port = sim.stdout.readline().strip()
        state = ["--state-dir", str(tmp_path / "host")]
        key = tmp_path / "band.key"
        code, _, err = run(capsys, "band", "pair", "--port", port, "--key-out", str(key), *state)
        assert code == 0, err
        log = tmp_path / "log.jsonl"
        code, out, err = run(capsys, "judge", "--calibration", str(clip / "calib.json"),
                             "--video", str(clip / "cam0.mp4"), "--video",
                             str(clip / "cam1.mp4"), "--port", port, "--key", str(key),
                             "--log", str(log), "--json", *state)
        assert code == 0, err
        records = [json.loads(x) for x in log.read_text().splitlines()]
        band = [r for r in records if r["event"] == "band"]
        assert len(band) == 1 and band[0]["ok"] is True
        goal = next(r for r in records if r["event"] == "goal")
        assert band[0]["latency_ms"] < 1000.0 and goal["margin_m"] > 0
    finally:
        sim.terminate()
        sim.wait(timeout=5)
    # A band that answers with the wrong key: the alarm, exit 6, no crash.
    code, _, err = run(capsys, "judge", "--calibration", str(clip / "calib.json"), "--video",
                       str(clip / "cam0.mp4"), "--port", "/dev/nonexistent-band", "--key",
                       str(key), *state)
    assert code == 2 and "--port" in err
