"""``kickopt render``, ``kickopt calibrate`` and ``kickopt judge``: the goal-line commands.

``register`` adds the three commands to the ``kickopt`` parser (heavy imports wait for the
run functions). Exit codes of ``judge``: 0 judged, 2 bad input (flags, calibration, a video
that cannot be opened or does not match its camera), 4 a video broke off or the cameras
disagree while judging (decisions already made stand), 5 no moving ball was seen at all,
6 the wristband did not acknowledge a goal in time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time
from pathlib import Path

from kickopt._cli._args import (
    CliError,
    check_output_path,
    check_range,
    finite,
    integer,
    quote,
    seed,
)

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_BROKEN = 4
EXIT_EMPTY = 5
EXIT_BAND = 6


def register(sub) -> None:
    """Add ``render``, ``calibrate`` and ``judge`` to the ``kickopt`` sub-command parsers."""
    _register_render(sub)
    _register_calibrate(sub)
    _register_judge(sub)


# ------------------------------------------------------------------------------- render


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {quote(text)}") from None
    return w, h


def _numbers(text: str) -> tuple[float, ...]:
    # One number, or one per camera: "240" or "240,120".
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or numbers separated by commas, "
                                         f"got {quote(text)}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {quote(text)}")
    return values


def _per_camera(flag: str, values: tuple[float, ...], cameras: int) -> tuple[float, ...]:
    if len(values) not in (1, cameras):
        raise CliError(f"{flag} gives {len(values)} values for {cameras} camera(s): give one "
                       f"for every camera or one per camera")
    return values * cameras if len(values) == 1 else values


# The families of vision._scenes.SCENE_FAMILIES (listed here so that `kickopt --help` imports
# no physics; a test checks the two agree).
SCENES = ("bar", "cleared", "lob", "post", "shot", "stopped", "wide")


def _register_render(sub) -> None:
    p = sub.add_parser(
        "render", help="render synthetic goal-line clips with their calibration and truth",
        description="Render what calibrated cameras see of a kick simulated by kickopt (or a "
                    "given 3D track): videos, calib.json, truth.json and track.csv.")
    p.add_argument("--scene", choices=SCENES, default="shot",
                   help="scene family")
    p.add_argument("--out", metavar="DIR", help="output directory")
    p.add_argument("--preset", choices=("football", "futsal"), default="football")
    p.add_argument("--speed", type=finite, default=None, metavar="M/S",
                   help="kick speed, 1-40 m/s (shot, wide, post, bar, lob; rolling speed at "
                        "the line for stopped and cleared)")
    p.add_argument("--margin", type=finite, default=None, metavar="M",
                   help="stopped/cleared: how far the whole ball gets past the line, "
                        "-0.5 to 0.5 m (negative: short of it)")
    p.add_argument("--cameras", type=integer, default=2, metavar="N", help="cameras, 1-4")
    p.add_argument("--rig", choices=("line", "corners"), default="line",
                   help="camera poses: 'line' (camera 0 along the goal line beside the goal, "
                        "camera 1 oblique from the front) or 'corners' (cameras 0 and 1 in "
                        "front on either side, above the bar, looking across the mouth)")
    p.add_argument("--fps", type=_numbers, default=(240.0,), metavar="FPS[,FPS...]",
                   help="frame rate, 10-1000 frames/s: one for every camera, or one per camera "
                        "(e.g. 240,120)")
    p.add_argument("--t0", type=_numbers, default=(0.0,), metavar="S[,S...]",
                   help="time of each camera's first frame in the clip, 0-1 s: one for every "
                        "camera, or one per camera (cameras started at different times)")
    p.add_argument("--size", type=_size, default=(1280, 720), metavar="WxH",
                   help="image size, 64x48 to 3840x2160")
    p.add_argument("--seed", type=seed, default=0,
                   help="random seed, 0 to 4294967295: camera poses, lighting, textures, "
                        "blur, noise")
    p.add_argument("--decoys", action="store_true",
                   help="add a stationary second ball in the net and a round object moving "
                        "behind the line")
    p.add_argument("--codec", choices=("libx264", "mpeg4"), default="libx264")
    p.add_argument("--track", metavar="TRACK.csv", default=None,
                   help="render this 3D track (t,x,y,z in the pitch frame) instead of a scene; "
                        "needs --calibration")
    p.add_argument("--calibration", metavar="CALIB.json", default=None,
                   help="with --track: the cameras to render")
    p.add_argument("--json", action="store_true", help="print the truth as one JSON object")
    p.set_defaults(run=_run_render)


def _run_render(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {quote(args.out)} exists and is not a directory")
    check_range("--cameras", args.cameras, 1, 4)
    rates = _per_camera("--fps", args.fps, args.cameras)
    for fps in rates:
        check_range("--fps", fps, 10.0, 1000.0, unit="frames/s")
    starts = _per_camera("--t0", args.t0, args.cameras)
    for t0 in starts:
        check_range("--t0", t0, 0.0, 1.0, unit="s")
    if args.track is not None and (args.fps != (240.0,) or args.t0 != (0.0,)):
        raise CliError("--fps and --t0 do not apply with --track (the cameras' rates and "
                       "starts are the calibration's)")
    w, h = args.size
    if not (64 <= w <= 3840 and 48 <= h <= 2160):
        raise CliError(f"--size {w}x{h} is outside 64x48 to 3840x2160")
    if args.speed is not None:
        check_range("--speed", args.speed, 1.0, 40.0, unit="m/s")
    if args.margin is not None:
        check_range("--margin", args.margin, -0.5, 0.5, unit="m")
    if (args.track is None) != (args.calibration is None):
        raise CliError("--track and --calibration go together (render a given track with "
                       "given cameras)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"--out {quote(args.out)}: cannot create it ({exc.strerror})") from None
    if not os.access(out, os.W_OK):
        raise CliError(f"--out {quote(args.out)} is not writable")
    from ._render import render_scene
    from ._scenes import make_scene

    if args.track is not None:
        scene = _scene_from_track(args)
    else:
        kwargs = {"preset": args.preset, "cams": args.cameras,
                  "fps": rates[0] if len(set(rates)) == 1 else rates,
                  "image_size": (w, h), "rig": args.rig}
        if any(starts):
            kwargs["t0_s"] = starts
        if args.speed is not None:
            kwargs["speed_mps"] = args.speed
        if args.margin is not None:
            if args.scene not in ("stopped", "cleared"):
                raise CliError("--margin applies to --scene stopped and cleared")
            kwargs["margin_m"] = args.margin
        try:
            scene = make_scene(args.scene, seed=args.seed, decoys=args.decoys, **kwargs)
        except ValueError as exc:
            raise CliError(str(exc)) from None
    for cam in scene.cameras:
        if scene.frame_count(cam) < 2:
            raise CliError(f"--t0 {cam.t0_s:g} s leaves camera {cam.name} no frames of the "
                           f"{scene.duration_s:.2f} s clip")
    total = sum(scene.frame_count(c) for c in scene.cameras)
    progress = _progress(f"rendering {total} frames") if sys.stderr.isatty() else None
    truth = render_scene(scene, out, codec=args.codec,
                         progress=None if progress is None else progress.update)
    if progress is not None:
        progress.close()
    if args.json:
        print(json.dumps(truth))
    else:
        verdict = "GOAL" if truth["goal"] else "no goal"
        print(f"{scene.name}: {scene.description}")
        print(f"truth: {verdict}, margin {truth['margin_m'] * 1000 + 0.0:+.1f} mm"
              + (f", whole ball over at t = {truth['crossing']['t']:.4f} s, x = "
                 f"{truth['crossing']['x']:+.3f} m, z = {truth['crossing']['z']:.3f} m"
                 if truth["crossing"] else ""))
        print(f"wrote {', '.join(truth['videos'].values())}, calib.json, truth.json, track.csv "
              f"to {out}")
    return EXIT_OK


def _scene_from_track(args):
    from ._calibration import CalibrationError, load_calibration
    from ._goal import GoalFrame
    from ._path import BallPath
    from ._scenes import Scene, random_look

    try:
        calib = load_calibration(args.calibration)
    except CalibrationError as exc:
        raise CliError(str(exc)) from None
    try:
        text = Path(args.track).read_text(encoding="utf-8")
        path = BallPath.from_csv(text)
    except FileNotFoundError:
        raise CliError(f"--track {quote(args.track)}: no such file") from None
    except (OSError, ValueError, KeyError) as exc:
        raise CliError(f"--track {quote(args.track)}: not a track CSV ({exc})") from None
    import numpy as np

    goal = GoalFrame.from_calibration(calib)
    duration = path.end_s - max(path.start_s, 0.0)
    # (The exposure within the fastest camera's frame time.)
    look = random_look(np.random.default_rng(args.seed), max(c.fps for c in calib.cameras))
    return Scene("track", calib.goal.preset, goal, path, calib.cameras, duration, look,
                 description=f"the track {args.track}")


class _progress:
    def __init__(self, label: str):
        from rich.progress import Progress

        self._p = Progress(transient=True)
        self._p.start()
        self._task = self._p.add_task(label, total=None)

    def update(self, done: int, total: int) -> None:
        self._p.update(self._task, completed=done, total=total)

    def close(self) -> None:
        self._p.stop()


# ---------------------------------------------------------------------------- calibrate


def _register_calibrate(sub) -> None:
    p = sub.add_parser(
        "calibrate", help="camera pose from clicked image points of the goal frame",
        description="Find a camera's pose with cv2.solvePnP from image points of known goal-"
                    "frame points and write (or add it to) a calibration file.")
    p.add_argument("--image", metavar="FRAME.png",
                   help="a frame of the camera (its size is checked)")
    p.add_argument("--points", metavar="POINTS.json",
                   help='{"left-post-base": [u, v], ...} or {"points": [{"name" | "world": '
                        '[x, y, z], "image": [u, v]}, ...]}')
    p.add_argument("--intrinsics", metavar="K.json",
                   help='{"K": [[fx,0,cx],[0,fy,cy],[0,0,1]], "dist": [k1,k2,p1,p2,k3]} '
                        "(or a calibration file: its camera --name)")
    p.add_argument("--out", metavar="CALIB.json",
                   help="calibration file to write (a camera of the same name in it is "
                        "replaced, others are kept)")
    p.add_argument("--name", default="cam0", help="the camera's name")
    p.add_argument("--fps", type=finite, default=None,
                   help="frame rate, 1-10000 frames/s (default: from --intrinsics, else 240)")
    p.add_argument("--t0", type=finite, default=0.0, help="time of frame 0, s")
    p.add_argument("--preset", choices=("football", "futsal"), default="football")
    p.add_argument("--max-error", type=finite, default=3.0, metavar="PX",
                   help="refuse a pose whose RMS reprojection error exceeds this, px")
    p.add_argument("--list-points", action="store_true",
                   help="print the named goal-frame points and exit")
    p.set_defaults(run=_run_calibrate)


def _run_calibrate(args: argparse.Namespace) -> int:
    from ._calibrate import CalibrateError, calibrate_camera, named_points

    if args.list_points:
        for name, xyz in named_points(args.preset).items():
            print(f"{name:24s} {xyz[0]:+8.3f} {xyz[1]:+8.3f} {xyz[2]:+7.3f}")
        return EXIT_OK
    # Not argparse's required=: --list-points must work alone.
    missing = [flag for flag, value in (("--image", args.image), ("--points", args.points),
                                        ("--intrinsics", args.intrinsics), ("--out", args.out))
               if value is None]
    if missing:
        raise CliError(f"calibrate needs {', '.join(missing)} (or --list-points alone)")
    check_output_path("--out", args.out, (".json",))
    check_range("--max-error", args.max_error, 0.01, 1000.0, unit="px")
    if args.fps is not None:
        check_range("--fps", args.fps, 1.0, 10000.0, unit="frames/s")
    try:
        report = calibrate_camera(image=args.image, points=args.points,
                                  intrinsics=args.intrinsics, out=args.out, name=args.name,
                                  fps=args.fps, t0_s=args.t0, preset=args.preset,
                                  max_error_px=args.max_error)
    except CalibrateError as exc:
        raise CliError(str(exc)) from None
    print(f"camera {args.name}: pose from {len(report['points'])} points, reprojection RMS "
          f"{report['rms_px']:.2f} px, worst {report['max_px']:.2f} px "
          f"({report['worst']})")
    for row in report["points"]:
        print(f"  {row['name']:24s} {row['error_px']:6.2f} px")
    c = report["centre_m"]
    print(f"camera centre ({c[0]:+.2f}, {c[1]:+.2f}, {c[2]:+.2f}) m; written to {args.out}")
    return EXIT_OK


# -------------------------------------------------------------------------------- judge


def _register_judge(sub) -> None:
    p = sub.add_parser(
        "judge", help="judge goal-line crossings from video (files or live cameras)",
        description="Judge goal-line crossings per Law 10 from calibrated videos or live "
                    "cameras, with the kickopt physics.")
    p.add_argument("--calibration", required=True, metavar="CALIB.json",
                   help="the calibration file (DESIGN.md format; unknown keys are ignored)")
    p.add_argument("--video", action="append", default=[], metavar="[NAME=]PATH",
                   help="a video file, in the calibration's camera order or as NAME=PATH")
    p.add_argument("--camera", action="append", default=[], metavar="[NAME=]INDEX",
                   help="a live camera (OpenCV device index), in camera order or NAME=INDEX")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per line: decisions, then a summary")
    p.add_argument("--log", metavar="FILE.jsonl", default=None,
                   help="append every decision (flushed and fsynced)")
    p.add_argument("--track", metavar="OUT.csv", default=None,
                   help="write the reconstructed 3D track (t,x,y,z,track,segment,"
                        "uncertainty_m,cameras)")
    p.add_argument("--realtime", action="store_true",
                   help="pace video files at their frame rate (a rehearsal of a live session)")
    p.add_argument("--duration", type=finite, default=None, metavar="S",
                   help="live cameras: stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--port", default=None, help="wristband serial port (or pyserial URL)")
    p.add_argument("--key", default=None, help="the wristband's key file (from `band pair`)")
    p.add_argument("--state-dir", type=Path, default=None,
                   help="wristband link state (default $XDG_STATE_HOME/kickopt)")
    p.add_argument("--baud", type=integer, default=9600,
                   help="wristband serial speed, 50 to 4000000 baud")
    p.set_defaults(run=_run_judge)


def _pairs(values: list[str], names: tuple[str, ...], flag: str) -> dict[str, str]:
    for v in values:
        # NAME=PATH whose NAME is not a camera (a path of that name is not there, the part
        # after '=' is).
        name, _, rest = v.partition("=")
        if name not in names and rest and not Path(v).exists() and Path(rest).exists():
            raise CliError(f"{flag} {quote(v)}: the calibration has no camera {name!r} (its "
                           f"cameras: {', '.join(names)})")
    named = [v for v in values if "=" in v and v.split("=", 1)[0] in names]
    if named and len(named) != len(values):
        raise CliError(f"{flag}: give every value as NAME=... or none (mixed: "
                       f"{', '.join(quote(v) for v in values)})")
    if named:
        out = {}
        for v in values:
            name, rest = v.split("=", 1)
            if name in out:
                raise CliError(f"{flag}: camera {name!r} given twice")
            out[name] = rest
        return out
    if len(values) > len(names):
        raise CliError(f"{flag}: {len(values)} given but the calibration has {len(names)} "
                       f"cameras ({', '.join(names)})")
    return dict(zip(names, values, strict=False))


def _run_judge(args: argparse.Namespace) -> int:
    from ._calibration import CalibrationError, load_calibration

    if not args.video and not args.camera:
        raise CliError("give --video PATH (one per camera) or --camera INDEX")
    if args.video and args.camera:
        raise CliError("--video and --camera cannot be mixed")
    if args.realtime and args.camera:
        raise CliError("--realtime paces video files; live cameras are real time already")
    if (args.port is None) != (args.key is None):
        raise CliError("--port and --key go together (the wristband and its key)")
    # The band commands' range (kickopt band --help): pyserial's own complaint names no flag.
    check_range("--baud", args.baud, 50, 4_000_000, unit="baud")
    if args.duration is not None:
        check_range("--duration", args.duration, 0.0, 1e6, open_lo=True, unit="s")
    check_output_path("--track", args.track, (".csv",))
    if args.log is not None:
        _check_log(args.log)
    try:
        calib = load_calibration(args.calibration)
    except CalibrationError as exc:
        raise CliError(str(exc)) from None
    from ._video import CameraSource, FileSource, VideoError

    names = calib.names
    given = _pairs(args.video or args.camera, names, "--video" if args.video else "--camera")
    missing = [n for n in names if n not in given]
    used = [calib.camera(n) for n in names if n in given]
    if missing:
        print(f"kickopt judge: note: no {'live camera' if args.camera else 'video'} for "
              f"camera(s) {', '.join(missing)}; judging "
              f"with {', '.join(c.name for c in used)}", file=sys.stderr)
    from ._calibration import Calibration

    calib = Calibration(tuple(used), calib.goal, calib.ball_radius_m)
    sources = []
    # A rehearsal's clock starts at the earliest camera's first frame (a camera that started
    # later delivers its frames later).
    epoch_s = min(c.t0_s for c in calib.cameras)
    try:
        for k, cam in enumerate(calib.cameras):
            value = given[cam.name]
            if args.camera:
                try:
                    device = int(value)
                except ValueError:
                    raise CliError(f"--camera {quote(value)}: expected a device index") from None
                sources.append(CameraSource(device, cam, k))
            else:
                sources.append(FileSource(value, cam, k, realtime=args.realtime,
                                          epoch_s=epoch_s))
                if sources[-1].rate_note:
                    print(f"kickopt judge: note: {sources[-1].rate_note}", file=sys.stderr)
    except VideoError as exc:
        for s in sources:
            s.close()
        raise CliError(str(exc)) from None
    try:
        return _judge_loop(args, calib, sources)
    finally:
        for s in sources:
            s.close()


def _check_log(path: str) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise CliError(f"--log {quote(path)} is a directory: give a file name")
    if not os.path.isdir(directory):
        raise CliError(f"--log {quote(path)}: directory {quote(directory)} does not exist")
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        os.close(fd)
    except OSError as exc:
        raise CliError(f"--log {quote(path)}: cannot append to it ({exc.strerror})") from None


class _Output:
    """Decisions to stdout (human or JSON lines), the durable log and the wristband."""

    def __init__(self, args, calib):
        self.json = args.json
        self.log_fd = None
        if args.log is not None:
            self.log_fd = os.open(args.log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self.band = None
        self.band_failures = 0
        if args.port is not None:
            self.band = _Band(args, self)
        self.session = time.strftime("%Y-%m-%dT%H:%M:%S")
        self.calibration = os.path.abspath(args.calibration)

    def log(self, record: dict) -> None:
        if self.log_fd is None:
            return
        from device._files import append_line

        record = {"ts": time.strftime("%Y-%m-%dT%H:%M:%S"), "session": self.session,
                  "calibration": self.calibration, **record}
        append_line(self.log_fd, json.dumps(record))

    def decision(self, record: dict) -> None:
        self.log(record)
        if self.json:
            print(json.dumps(record), flush=True)
        else:
            print(_human(record), flush=True)
        if self.band is not None and record["event"] == "goal":
            self.band.send(record)

    def warning(self, message: str) -> None:
        record = {"event": "warning", "message": message}
        self.log(record)
        if self.json:
            print(json.dumps(record), flush=True)
        else:
            print(f"warning: {message}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.band is not None:
            self.band.close()
        if self.log_fd is not None:
            os.close(self.log_fd)


def _human(r: dict) -> str:
    mm = lambda v: "?" if v is None else f"{v * 1000:+.0f} mm"  # noqa: E731
    sig = "?" if r.get("uncertainty_m") is None else f"{r['uncertainty_m'] * 1000:.0f} mm"
    where = (f"x = {r['x']:+.3f} m, z = {r['z']:.3f} m" if r.get("x") is not None else "")
    if r["event"] == "goal":
        return (f"GOAL at t = {r['t']:.4f} s (decided at frame {r['frame']}, "
                f"{r['latency_s'] * 1000:.0f} ms later): whole ball over the line at {where}, "
                f"margin {mm(r['margin_m'])} ± {sig}")
    label = "NO GOAL" if r["event"] == "no_goal" else "UNCERTAIN"
    extra = f" ({r['reason']})" if r.get("reason") else ""
    return (f"{label}: nearest at t = {r['t']:.4f} s, {where}, margin {mm(r['margin_m'])} "
            f"± {sig}{extra}")


class _Band:
    """Sends goals to the wristband from a worker thread (the judge never waits on it)."""

    def __init__(self, args, output: _Output):
        from device._files import KeyFileError, load_key
        from device._link import BandLink, LinkError, default_state_dir

        try:
            key = load_key(args.key)
        except KeyFileError as exc:
            raise CliError(f"--key: {exc}") from None
        try:
            self.link = BandLink(args.port, key, state_dir=args.state_dir or default_state_dir(),
                                 baud=args.baud, give_up_after=1.0)
        except LinkError as exc:
            raise CliError(f"--port {quote(args.port)}: {exc}") from None
        self.output = output
        self.queue: list[dict] = []
        self.cond = threading.Condition()
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        self.next_id = int(time.time()) & 0xFFFFFF

    def send(self, record: dict) -> None:
        with self.cond:
            self.queue.append(record)
            self.cond.notify()

    def _run(self) -> None:
        from device._link import LinkError

        while True:
            with self.cond:
                while not self.queue and not self.stop:
                    self.cond.wait(0.1)
                if not self.queue and self.stop:
                    return
                record = self.queue.pop(0)
            self.next_id = (self.next_id + 1) & 0xFFFFFFFF
            crossing_ms = int(max(record.get("t") or 0.0, 0.0) * 1000) & 0xFFFFFFFF
            margin_mm = int(max(-32768, min(32767, round((record.get("margin_m") or 0) * 1000))))
            try:
                d = self.link.goal(self.next_id, crossing_ms, margin_mm)
                self.output.log({"event": "band", "decision_id": self.next_id, "ok": True,
                                 "seq": d.seq, "attempts": d.attempts,
                                 "latency_ms": round(d.latency_s * 1000, 1)})
            except LinkError as exc:
                self.output.band_failures += 1
                self.output.log({"event": "band", "decision_id": self.next_id, "ok": False,
                                 "error": str(exc)})
                print(f"kickopt judge: ALARM: the wristband did not acknowledge the goal "
                      f"({exc})", file=sys.stderr, flush=True)

    def close(self) -> None:
        with self.cond:
            self.stop = True
            self.cond.notify()
        self.thread.join(timeout=5.0)
        self.link.close()


def _judge_loop(args, calib, sources) -> int:
    import numpy as np

    from ._judge import Judge
    from ._video import instant_rate, synchronised

    output = _Output(args, calib)
    judge = Judge(calib)
    live = bool(args.camera) or args.realtime
    # Compile the physics fits before a live session starts (the first goal must not wait on
    # a compile); for files, beside the first frames' processing.
    warm = threading.Thread(target=judge.fitter.warm_up, daemon=True)
    warm.start()
    if live:
        warm.join()
    judge.fitter.wait_ready = warm.join
    start = time.perf_counter()
    deadline = None if args.duration is None else time.monotonic() + args.duration
    # When each instant's first frame arrived, by its frame time (for live latency).
    arrivals: dict[float, float] = {}
    instants = 0
    error = None
    reported_drops = [0] * len(sources)

    def emit(decisions):
        now = time.monotonic()
        for d in decisions:
            record = d.to_json()
            if live and math.isfinite(d.t_s):
                after = [t for t in arrivals if t >= d.t_s]
                if after:
                    record["wall_latency_s"] = round(now - arrivals[min(after)], 4)
            output.decision(record)

    try:
        for group in synchronised(sources):
            instants += 1
            first = min((f for f in group if f is not None), key=lambda f: f.t_s)
            arrivals[first.t_s] = first.arrived_s
            # (Bounded: about 4 s of instants, which come at most at the fastest camera's rate.)
            if len(arrivals) > 4 * instant_rate(calib.cameras):
                for key in sorted(arrivals)[: len(arrivals) // 2]:
                    del arrivals[key]
            emit(judge.feed(group))
            for message in judge.warnings:
                output.warning(message)
            judge.warnings.clear()
            for k, s in enumerate(sources):
                dropped = getattr(s, "dropped", 0)
                if dropped > reported_drops[k]:
                    output.warning(f"{s.name} dropped {dropped - reported_drops[k]} frame(s) "
                                   f"(judge or camera too slow)")
                    reported_drops[k] = dropped
            if deadline is not None and time.monotonic() > deadline:
                break
        emit(judge.finish())
        for message in judge.warnings:
            output.warning(message)
    except KeyboardInterrupt:
        emit(judge.finish())
        output.warning("interrupted")
    elapsed = time.perf_counter() - start
    for s in sources:
        if s.error:
            error = s.error
            output.warning(s.error)
    # Where each file's frames end (cameras at different rates have different counts): one
    # that ends more than a frame of the slowest camera before the others is reported.
    ends = [float(s.camera.frame_time_s(s.delivered)) if hasattr(s, "delivered") else None
            for s in sources]
    slowest_s = max(1.0 / s.camera.fps for s in sources)
    if (all(e is not None for e in ends) and max(ends) - min(ends) > slowest_s + 1e-9
            and error is None):
        short = min(range(len(sources)), key=lambda k: ends[k])
        output.warning(f"{sources[short].name} ends at {ends[short]:.3f} s "
                       f"({sources[short].delivered} frames), the others up to "
                       f"{max(ends):.3f} s: the cameras' streams do not cover the same time")
    sync = judge.consistency()
    if sync is not None and error is None:
        error = sync
        output.warning(sync)
    if args.track:
        _write_track(args.track, judge.track_rows())
    goal = any(d.verdict.value == "goal" for d in judge.decisions)
    frames = judge.frames_seen
    summary = {"event": "summary", "goal": goal, "frames": frames,
               "processing_fps": round(instants / max(elapsed, 1e-9), 1),
               "cameras": len(sources), "instants": instants,
               "decisions": len(judge.decisions), "fits": judge.fits,
               "fit_seconds": round(judge.fit_seconds, 3)}
    code = EXIT_OK
    if error is not None:
        summary["error"] = error
        code = EXIT_BROKEN
    elif not judge.tracker.history:
        message = (f"no moving ball was seen in {frames} frames of {len(sources)} camera(s)")
        summary["error"] = message
        code = EXIT_EMPTY
    output.band_failures and summary.update(band_alarms=output.band_failures)
    output.log(summary)
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        # (No goal given is not a ball known to have stayed out: an uncertain play says so.)
        doubt = any(d.verdict.value == "uncertain" for d in judge.decisions)
        head = "GOAL" if goal else "no goal given (uncertain)" if doubt else "no goal"
        print(f"{head}: {len(judge.decisions)} decision(s), "
              f"{frames} frames from {len(sources)} camera(s) at "
              f"{summary['processing_fps']:.0f} instants/s", flush=True)
    output.close()
    if code == EXIT_OK and output.band_failures:
        code = EXIT_BAND
    if code != EXIT_OK and "error" in summary:
        print(f"kickopt judge: error: {summary['error']}", file=sys.stderr)
    del np
    return code


def _write_track(path: str, rows) -> None:
    from device._files import atomic_write_bytes

    lines = ["t,x,y,z,track,segment,uncertainty_m,cameras"]
    for t, x, y, z, track, seg, sig, n in rows:
        lines.append(f"{t:.6f},{x:.5f},{y:.5f},{z:.5f},{track},{seg},{sig:.5f},{n}")
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
