"""``kickopt render`` / ``kickopt judge`` end to end on short low-resolution clips, the JSON
line protocol, the durable log, the track output, and broken input."""

import csv
import json
import random
from dataclasses import replace

import cv2
import numpy as np
import pytest

from kickopt._cli import main
from vision import BallPath, load_calibration, make_scene, render_scene

FPS = 120.0
SIZE = (480, 270)
MIXED_T0_S = 1.5 / FPS


@pytest.fixture(scope="module")
def clips(tmp_path_factory, vision_goal_clip):
    root = tmp_path_factory.mktemp("clips")
    goal_scene, goal = vision_goal_clip
    out = {"goal": goal}
    short = make_scene("stopped", seed=12, margin_m=-0.08, speed_mps=3.0, cams=2, fps=FPS,
                       image_size=SIZE, keeper=False)
    render_scene(short, root / "short", supersample=1)
    out["short"] = root / "short"
    # An empty scene: the same cameras and look, the ball far out of every view; a quarter
    # of a second (the background takes the first 33 frames' fifth ones, then nothing moves).
    scene = goal_scene
    far = BallPath(scene.path.t_s, scene.path.position_m + np.array([0.0, -80.0, 0.0]),
                   scene.path.velocity_mps, scene.path.spin_radps, scene.path.segment)
    render_scene(replace(scene, path=far, duration_s=0.25), root / "empty", supersample=1)
    out["empty"] = root / "empty"
    # The goal clip's kick, look and cameras (the same random draws), camera 1 at half the
    # rate and started 12.5 ms late: its frames fall midway between camera 0's.
    mixed = make_scene("shot", seed=11, speed_mps=22.0, target_xz=(1.2, 0.9), cams=2,
                       fps=(FPS, FPS / 2), t0_s=(0.0, MIXED_T0_S), image_size=SIZE)
    render_scene(mixed, root / "mixed", supersample=1)
    out["mixed"] = root / "mixed"
    return out


def judge(capsys, clip, *extra, videos=None):
    calib = load_calibration(clip / "calib.json")
    args = ["judge", "--calibration", str(clip / "calib.json")]
    for cam in calib.cameras if videos is None else []:
        args += ["--video", str(clip / f"{cam.name}.mp4")]
    for v in videos or []:
        args += ["--video", str(v)]
    code = main(args + list(extra))
    out, err = capsys.readouterr()
    return code, out, err


def lines(out):
    return [json.loads(x) for x in out.strip().splitlines()]


def test_goal_clip(clips, capsys, tmp_path):
    clip = clips["goal"]
    truth = json.loads((clip / "truth.json").read_text())
    log = tmp_path / "decisions.jsonl"
    track = tmp_path / "track.csv"
    code, out, err = judge(capsys, clip, "--json", "--log", str(log), "--track", str(track))
    assert code == 0, err
    events = lines(out)
    decisions = [e for e in events if e["event"] in ("goal", "no_goal", "uncertain")]
    assert [d["event"] for d in decisions] == ["goal"]
    goal = decisions[0]
    assert set(goal) >= {"event", "t", "frame", "x", "z", "margin_m", "uncertainty_m"}
    # At 480x270 a pixel is 2-4 cm at the goal and the ball 3-5 px in radius, blurred and
    # compressed: the crossing within 8 cm (the full-size figures are in benchmarks/README.md),
    # its time within a frame, and the goal decided within 3 frames of the whole ball over.
    assert abs(goal["t"] - truth["crossing"]["t"]) < 1.0 / FPS
    assert np.hypot(goal["x"] - truth["crossing"]["x"], goal["z"] - truth["crossing"]["z"]) < 0.08
    assert 0 <= goal["t"] and goal["latency_s"] <= 3.0 / FPS
    summary = events[-1]
    assert summary["event"] == "summary" and summary["goal"] is True
    assert summary["frames"] == 2 * int(truth["duration_s"] * FPS)
    assert summary["processing_fps"] > 0
    logged = [json.loads(x) for x in log.read_text().splitlines()]
    assert [r["event"] for r in logged] == ["goal", "summary"]
    assert logged[0]["margin_m"] == goal["margin_m"]
    # The log is appended to, never rewritten.
    judge(capsys, clip, "--json", "--log", str(log))
    assert len(log.read_text().splitlines()) == 4
    rows = list(csv.DictReader(track.open()))
    assert set(rows[0]) >= {"t", "x", "y", "z", "segment", "uncertainty_m"}
    path = BallPath.from_csv((clip / "track.csv").read_text())
    errors = [np.linalg.norm(path.position_at(float(r["t"])) -
                             [float(r["x"]), float(r["y"]), float(r["z"])]) for r in rows]
    assert np.median(errors) < 0.05
    # It is the input of `kickopt fit`: one free flight per segment.
    from kickopt._fit import read_tracks

    flights = read_tracks(str(track))
    assert len(flights) == len({r["segment"] for r in rows})


def test_ball_stopped_short_of_the_line(clips, capsys):
    # Stopped 8 cm short: at this resolution the ball is 4-6 px in radius and its lower half
    # lies against the white line in one camera, so "uncertain" is an honest answer; a goal
    # never is. (The full-size figures for the stopped family are in benchmarks/README.md.)
    code, out, err = judge(capsys, clips["short"], "--json")
    assert code == 0, err
    events = lines(out)
    assert "goal" not in [e["event"] for e in events] and events[-1]["event"] == "summary"
    decisions = [e for e in events if e["event"] in ("no_goal", "uncertain")]
    assert len(decisions) == 1
    d = decisions[0]
    assert d["margin_m"] < 0.0
    assert d["margin_m"] - 3 * d["uncertainty_m"] < -0.08 < d["margin_m"] + 3 * d["uncertainty_m"]


def test_human_output(clips, capsys):
    code, out, _ = judge(capsys, clips["goal"])
    assert code == 0
    assert out.splitlines()[0].startswith("GOAL at t = ")


def one_error(err):
    text = [x for x in err.strip().splitlines() if not x.startswith("kickopt judge: note")]
    assert len(text) == 1 and text[0].startswith("kickopt judge: error:"), err
    return text[0]


def test_empty_scene(clips, capsys):
    code, out, err = judge(capsys, clips["empty"], "--json")
    assert code == 5
    assert "no moving ball was seen" in one_error(err)
    assert lines(out)[-1]["goal"] is False


def test_broken_input(clips, capsys, tmp_path):
    clip = clips["goal"]
    cam0, cam1 = clip / "cam0.mp4", clip / "cam1.mp4"
    # A file that is not there, and one that is not a video.
    code, _, err = judge(capsys, clip, videos=[tmp_path / "nope.mp4", cam1])
    assert code == 2 and "no such file" in one_error(err)
    # Noise: one file FFmpeg cannot open, one in which its probe finds an H.263 stream
    # without a picture size (about one in 7,000 of such files: os.urandom once met it).
    junk = tmp_path / "junk.mp4"
    for seed in (0, 7847):
        junk.write_bytes(random.Random(seed).randbytes(5000))
        code, _, err = judge(capsys, clip, videos=[junk, cam1])
        assert code == 2 and "cannot be opened as a video" in one_error(err), seed
    # A calibration whose image size is not the video's.
    calib = json.loads((clip / "calib.json").read_text())
    calib["cameras"][0]["image_size"] = [640, 360]
    bad = tmp_path / "calib.json"
    bad.write_text(json.dumps(calib))
    code = main(["judge", "--calibration", str(bad), "--video", str(cam0), "--video", str(cam1)])
    err = capsys.readouterr().err
    assert code == 2 and "is 480x270 but calibration camera 'cam0' is 640x360" in one_error(err)
    # Too many videos, and NAME=PATH with an unknown camera.
    code, _, err = judge(capsys, clip, videos=[cam0, cam1, cam1])
    assert code == 2 and "the calibration has 2 cameras" in one_error(err)
    code, _, err = judge(capsys, clip, videos=[f"camX={cam0}", f"cam1={cam1}"])
    assert code == 2 and "the calibration has no camera 'camX' (its cameras: cam0, cam1)" in \
        one_error(err)


def _remux(src, dst, keep):
    # The same H.264 packets in Matroska (which, cut short, still decodes up to the cut).
    import av

    with av.open(str(src)) as inp, av.open(str(dst), "w", format="matroska") as out:
        stream = inp.streams.video[0]
        ostream = out.add_stream_from_template(stream)
        for k, packet in enumerate(inp.demux(stream)):
            if packet.dts is None or k >= keep:
                continue
            packet.stream = ostream
            out.mux(packet)
    return dst


def test_truncated_video_is_no_false_goal(clips, capsys, tmp_path):
    clip = clips["goal"]
    truth = json.loads((clip / "truth.json").read_text())
    # An mp4 cut short has lost its index: it cannot be opened at all.
    data = (clip / "cam0.mp4").read_bytes()
    cut = tmp_path / "cam0.mp4"
    cut.write_bytes(data[: len(data) // 3])
    code, _, err = judge(capsys, clip, videos=[cut, clip / "cam1.mp4"])
    assert code == 2 and "cannot be opened as a video" in one_error(err)
    # A Matroska stream cut before the crossing decodes up to the cut: the judge says the
    # stream broke off, and never calls a goal it did not see.
    cuts = []
    for k in (0, 1):
        full = _remux(clip / f"cam{k}.mp4", tmp_path / f"full{k}.mkv", 10**6).read_bytes()
        cuts.append(tmp_path / f"cut{k}.mkv")
        cuts[-1].write_bytes(full[: len(full) // 4])
    code, out, err = judge(capsys, clip, "--json", videos=cuts)
    events = lines(out)
    assert not any(e["event"] == "goal" for e in events)
    assert code in (4, 5) and one_error(err)
    assert "truncated" in one_error(err) or "no moving ball" in one_error(err)
    # A stream that simply ends before the ball reaches the line: the play did not end, so
    # the answer is uncertain, not no goal.
    short = [_remux(clip / f"cam{k}.mp4", tmp_path / f"short{k}.mkv",
                    int(truth["crossing"]["t"] * FPS) - 8) for k in (0, 1)]
    code, out, err = judge(capsys, clip, "--json", videos=short)
    decisions = [e for e in lines(out) if e["event"] in ("goal", "no_goal", "uncertain")]
    assert code == 0, err
    assert [d["event"] for d in decisions] == ["uncertain"]


def test_cameras_out_of_sync(clips, capsys, tmp_path):
    clip = clips["goal"]
    calib = json.loads((clip / "calib.json").read_text())
    # cam1 claims its frames 4 frames later than they were taken.
    calib["cameras"][1]["t0"] = 4.0 / FPS
    bad = tmp_path / "calib.json"
    bad.write_text(json.dumps(calib))
    code = main(["judge", "--calibration", str(bad), "--video", str(clip / "cam0.mp4"),
                 "--video", str(clip / "cam1.mp4"), "--json"])
    out, err = capsys.readouterr()
    assert code in (4, 5)
    assert "out of sync" in one_error(err) or "no moving ball" in one_error(err)
    assert not any(json.loads(x)["event"] == "goal" for x in out.splitlines())


def test_videos_in_the_wrong_order_are_reported(clips, capsys):
    # The goal clip's videos given in the other order: each camera's calibration puts the
    # goal frame where its video has none. Warned for each, an error for the rig (exit 4),
    # and neither a goal nor a no-goal.
    clip = clips["goal"]
    code, out, err = judge(capsys, clip, "--json",
                           videos=[clip / "cam1.mp4", clip / "cam0.mp4"])
    events = lines(out)
    warned = [e["message"] for e in events if e["event"] == "warning"
              and "goal frame is not where the calibration puts it" in e["message"]]
    assert sorted(m.split(":")[0] for m in warned) == ["cam0", "cam1"], warned
    assert code == 4
    assert "no camera sees the goal frame where the calibration puts it" in one_error(err)
    assert {e["event"] for e in events} <= {"warning", "uncertain", "summary"}


def test_frame_check_tells_a_moved_camera(clips):
    # The check itself, on the goal clip's background: each camera's own calibration passes,
    # the same camera knocked by 4 degrees (about 32 px here) does not.
    from vision._frame_check import FRAME_EDGE_RATIO_WARN, frame_edge_ratio
    from vision._goal import GoalFrame
    from vision._video import FileSource

    clip = clips["goal"]
    calib = load_calibration(clip / "calib.json")
    goal = GoalFrame.from_calibration(calib)
    for k, camera in enumerate(calib.cameras):
        source = FileSource(clip / f"{camera.name}.mp4", camera, k)
        luma = source.next().y
        source.close()
        assert frame_edge_ratio(camera, goal, luma) > FRAME_EDGE_RATIO_WARN + 0.3
        # Knocked: turned 4 degrees about its centre, half pan, half tilt: X_c' = P (R X + t).
        a = np.radians(4.0) / np.sqrt(2.0)
        pan = cv2.Rodrigues(np.array([a, a, 0.0]))[0]
        turned = replace(camera, rvec=cv2.Rodrigues(pan @ camera.R)[0].ravel(),
                         tvec=pan @ camera.tvec)
        assert frame_edge_ratio(turned, goal, luma) < FRAME_EDGE_RATIO_WARN


def _goal(capsys, clip, calibration=None):
    calib = clip / "calib.json" if calibration is None else calibration
    code = main(["judge", "--calibration", str(calib), "--video", str(clip / "cam0.mp4"),
                 "--video", str(clip / "cam1.mp4"), "--json"])
    out, err = capsys.readouterr()
    events = lines(out)
    return code, err, [e for e in events if e["event"] in ("goal", "no_goal", "uncertain")], \
        events[-1]


def test_cameras_at_different_rates_and_starts(clips, capsys):
    # 120 and 60 frames/s, the slower started 1.5 frames late: the goal clip's kick, held to
    # what `test_goal_clip` holds that clip to (both at 120 from the same start): the same
    # verdict, the crossing within the resolution's bound and its time within a frame of
    # the fastest camera, decided within 3 of its frames.
    truth = json.loads((clips["mixed"] / "truth.json").read_text())
    cal = load_calibration(clips["mixed"] / "calib.json")
    assert [c.fps for c in cal.cameras] == [FPS, FPS / 2]
    assert [c.t0_s for c in cal.cameras] == [0.0, MIXED_T0_S]
    code, err, decisions, summary = _goal(capsys, clips["mixed"])
    assert code == 0, err
    assert [d["event"] for d in decisions] == ["goal"]
    frames = [int(np.floor((truth["duration_s"] - c.t0_s) * c.fps + 1e-9)) for c in cal.cameras]
    assert summary["frames"] == sum(frames) and summary["goal"] is True
    goal, c = decisions[0], truth["crossing"]
    assert abs(goal["t"] - c["t"]) < 1.0 / FPS
    assert np.hypot(goal["x"] - c["x"], goal["z"] - c["z"]) < 0.08
    assert 0 <= goal["latency_s"] <= 3.0 / FPS
    # Every observation of the ball keeps its own camera's frame time: camera 1's are on its
    # own grid (t0 + i / fps), never moved to camera 0's.
    from vision import FileSource, Judge
    from vision._video import synchronised

    sources = [FileSource(clips["mixed"] / f"{k.name}.mp4", k, i)
               for i, k in enumerate(cal.cameras)]
    judge = Judge(cal)
    for group in synchronised(sources):
        judge.feed(group)
    judge.finish()
    for s in sources:
        s.close()
    seen = [(k, t) for tr in judge.tracker.history for o in tr.observations
            for k, t in o.frame_times.items()]
    assert {k for k, _ in seen} == {0, 1}
    for k, t in seen:
        i = (t - cal.cameras[k].t0_s) * cal.cameras[k].fps
        assert abs(i - round(i)) < 1e-6


def test_wrong_start_of_a_slower_camera_is_out_of_sync(clips, capsys, tmp_path):
    # The mixed clip with camera 1's t0 wrong by 4 frames of camera 0: its rays, taken at the
    # times it claims, miss camera 0's.
    calib = json.loads((clips["mixed"] / "calib.json").read_text())
    calib["cameras"][1]["t0"] = MIXED_T0_S + 4.0 / FPS
    bad = tmp_path / "calib.json"
    bad.write_text(json.dumps(calib))
    code, err, decisions, _ = _goal(capsys, clips["mixed"], bad)
    assert code in (4, 5)
    assert "out of sync" in one_error(err) or "no moving ball" in one_error(err)
    assert not any(d["event"] == "goal" for d in decisions)


def test_realtime_rehearsal_reports_wall_latency(clips, capsys):
    # Paced at the cameras' rate: the run lasts at least the clip, and the goal's wall-clock
    # latency from the first frame after the crossing (a live session's figure: measured in
    # benchmarks/README.md, not here, where the machine's load sets it) is no shorter than
    # the video time until the frame it was decided at, which had to arrive first.
    import time

    duration = json.loads((clips["goal"] / "truth.json").read_text())["duration_s"]
    start = time.monotonic()
    code, out, err = judge(capsys, clips["goal"], "--json", "--realtime")
    elapsed = time.monotonic() - start
    assert code == 0, err
    goal = next(e for e in lines(out) if e["event"] == "goal")
    assert elapsed >= duration - 2.0 / FPS
    assert goal["wall_latency_s"] >= goal["latency_s"] - 1.0 / FPS


def test_live_camera_that_is_not_there(clips, capfd):
    # capfd: OpenCV writes its own warnings to file descriptor 2, past sys.stderr.
    code = main(["judge", "--calibration", str(clips["goal"] / "calib.json"), "--camera", "97"])
    err = capfd.readouterr().err
    assert code == 2 and "camera 97" in one_error(err)
    code = main(["judge", "--calibration", str(clips["goal"] / "calib.json")])
    assert code == 2 and "--video" in one_error(capfd.readouterr().err)
    # A negative index (OpenCV's "any camera", which crashed the process where there is
    # none) and one beyond the devices' numbers: the range named, nothing opened.
    for index in ("-1", "100"):
        code = main(["judge", "--calibration", str(clips["goal"] / "calib.json"), "--camera",
                     index])
        err = capfd.readouterr().err
        assert code == 2 and f"camera {index}: a device index is 0-99" in one_error(err)


def test_a_video_path_too_long_for_the_file_system(clips, capsys):
    # The file system's own refusal, in one line with the name cut short: no internal error.
    clip = clips["goal"]
    for name in ("x" * 5000, "x" * 5000 + "%05d.png"):
        code, _, err = judge(capsys, clip, videos=[name, clip / "cam1.mp4"])
        line = one_error(err)
        assert code == 2 and "File name too long" in line and len(line) < 200, line


def test_bounded_memory_restarts_long_tracks(clips, monkeypatch):
    # A track longer than the bound is ended and the ball carried on in a new one, with what
    # was seen and decided: no second decision for the same play.
    import vision._track as track_module
    from vision import FileSource, Judge
    from vision._video import synchronised

    monkeypatch.setattr(track_module, "MAX_TRACK_OBSERVATIONS", 40)
    clip = clips["goal"]
    calib = load_calibration(clip / "calib.json")
    sources = [FileSource(clip / f"{c.name}.mp4", c, k) for k, c in enumerate(calib.cameras)]
    judge = Judge(calib)
    decisions = []
    for group in synchronised(sources):
        decisions.extend(judge.feed(group))
    decisions.extend(judge.finish())
    for s in sources:
        s.close()
    assert len(judge.tracker.history) >= 2
    # (The bound is checked before each instant, at which a track gains one observation, or
    # two at a contact: the point that broke its segment and the one that confirmed it.)
    assert all(len(t.observations) <= 42 for t in judge.tracker.history)
    assert [d.verdict.value for d in decisions] == ["goal"]


def test_container_rate_and_image_sequences(clips, capsys, tmp_path):
    import cv2

    from vision import FileSource
    from vision._video import VideoError, image_sequence

    clip = clips["goal"]
    truth = json.loads((clip / "truth.json").read_text())
    # The calibration times the frames (frame i at t0 + i / fps); a container that says
    # otherwise (a muxer's default) is reported in a note, and the clip is judged.
    camera = replace(load_calibration(clip / "calib.json").cameras[0], fps=100.0)
    source = FileSource(clip / "cam0.mp4", camera, 0)
    first, second = source.next(), source.next()
    source.close()
    assert "says 120 frames/s; its frames are timed at the calibration's 100" in source.rate_note
    assert (first.index, second.index) == (0, 1) and second.t_s - first.t_s == pytest.approx(0.01)
    # Each camera's frames as numbered PNGs (a folder, and a printf pattern): judged as the
    # video they came from.
    import av

    folders = []
    for k in (0, 1):
        folder = tmp_path / f"png{k}"
        folder.mkdir()
        with av.open(str(clip / f"cam{k}.mp4")) as c:
            for i, f in enumerate(c.decode(video=0)):
                cv2.imwrite(str(folder / f"frame{i + 3:04d}.png"), f.to_ndarray(format="bgr24"))
        folders.append(folder)
    count = len(list(folders[0].iterdir()))
    assert image_sequence(folders[0]) == (str(folders[0] / "frame%04d.png"), 3, count)
    assert image_sequence(folders[0] / "frame%04d.png")[1:] == (3, count)
    assert image_sequence(clip / "cam0.mp4") is None
    code, out, err = judge(capsys, clip, "--json", videos=[folders[0],
                                                          folders[1] / "frame%04d.png"])
    assert code == 0, err
    goal = [e for e in lines(out) if e["event"] == "goal"]
    assert len(goal) == 1 and abs(goal[0]["t"] - truth["crossing"]["t"]) < 1.0 / FPS
    assert lines(out)[-1]["frames"] == 2 * count
    # A gap would shift every later frame's time: refused, as are patterns that match nothing.
    (folders[0] / "frame0010.png").unlink()
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for name in ("a001.png", "a002.png", "b001.jpg"):
        (mixed / name).write_bytes(b"")
    for bad, words in ((folders[0], "image 10 of the sequence is missing"),
                       (folders[1] / "frame%d.png", "no image matches the pattern"),
                       (folders[1] / "f%d%d.png", "a pattern holds one %d"),
                       (mixed, "more than one sequence of images")):
        with pytest.raises(VideoError, match=words):
            image_sequence(bad)
    code, _, err = judge(capsys, clip, videos=[folders[0], folders[1]])
    assert code == 2 and "image 10 of the sequence is missing" in one_error(err)


def test_one_decoding_thread_gives_the_frame_threads_pixels(clips):
    # A file source decodes each video on one thread: every plane of every frame the same as
    # FFmpeg's frame-threaded decoding gives it (the judge's CPU, not its pixels, changes).
    import av

    from vision import FileSource

    clip = clips["goal"]
    calib = load_calibration(clip / "calib.json")
    for k, cam in enumerate(calib.cameras):
        source = FileSource(clip / f"{cam.name}.mp4", cam, k)
        assert source.stream.thread_count == 1
        ours = []
        while (frame := source.next(timeout=30.0)) is not None:
            ours.append((frame.y.copy(), frame.u.copy(), frame.v.copy()))
        assert source.error is None
        source.close()
        with av.open(str(clip / f"{cam.name}.mp4")) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            theirs = [f.to_ndarray() for f in container.decode(stream)]
        assert len(ours) == len(theirs) > 20
        h, w = ours[0][0].shape
        for (y, u, v), planar in zip(ours, theirs, strict=True):
            # (yuv420p as one array: the luma rows, then the chroma planes' rows.)
            flat = planar.reshape(-1)
            assert np.array_equal(flat[: h * w].reshape(h, w), y)
            assert np.array_equal(flat[h * w: h * w + u.size].reshape(u.shape), u)
            assert np.array_equal(flat[h * w + u.size:].reshape(v.shape), v)
