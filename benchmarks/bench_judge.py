"""Goal-line judging on rendered clips: accuracy, decisions, latency and throughput.

Renders randomised scenes with ``vision.make_scene`` / ``render_scene`` (camera poses,
lighting, grass, ball texture, motion blur, sensor noise and H.264 compression all drawn from
each scene's seed), judges each clip with ``vision.Judge`` exactly as ``kickopt judge`` does
(PyAV decoding threads included), and compares with the truth of the rendered path:

- crossing-position error: the judged whole-ball crossing (x, z) against the path's;
- decisions: correct wherever the true margin is beyond 15 mm; ``uncertain`` allowed only
  inside that band; false goals counted separately;
- latency: from the first frame after the whole-ball crossing to the frame at which the goal
  was decided (video time);
- throughput: instants per second of the whole pipeline (one frame per camera each), against
  decoding alone (the floor) measured on the same files in the same run;
- the track fit: Levenberg-Marquardt against optax L-BFGS on the same segments;
- the detector: the followed ball's blob centres and radii against the truth's projection.

Groups: ``2cam-240`` (two 1280x720 cameras at 240 fps: shots at 5-35 m/s, side netting,
post, bar, lobs, stopped and cleared near the line, decoys in some), ``stress-240`` (the same
rig with looks beyond the renderer's random ranges: low sun, dim drifting light, the whole
frame exposed, heavy noise and compression), ``1cam-60`` (one camera at 60 fps),
``seed-30fps`` (seed 003's kick-speed test: one 640x480 camera at 30 fps, futsal),
``looks-240`` (the 2cam-240 rig under looks beyond the random ranges the other way: hard
midday sun, overcast, a dry pitch with an orange ball, a yellow ball on dark grass),
``2cam-240-1080p`` (the 2cam-240 kicks with 1920x1080 cameras; ``--only 2cam-240-1080p`` for
it alone) and ``woodwork-240`` (forty more kicks off the posts and the bar, seeds 510-529,
under every look). ``--size WxH`` renders every 1280x720 group at another size instead.

``--mixed 240,120`` judges a handful of the ``2cam-240`` kicks (shots, post, bar, stopped,
cleared) twice: as rendered at 240 + 240 and with the cameras at the given rates (group
``2cam-240+120``; the same kicks, looks and poses), and prints them side by side.

Run: ``.venv/bin/python benchmarks/bench_judge.py`` (about an hour here under load; ``--quick`` for
a smaller sample, ``--keep DIR`` to keep the clips, ``--json FILE`` for the per-clip rows).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from vision import RIGS, Judge, load_calibration, make_scene, render_scene  # noqa: E402
from vision._video import FileSource, instant_rate, synchronised  # noqa: E402

BAND_M = 0.015
# Seed 003's kick-speed test (Table 3): distance (m), time (s), speed (m/s), signalled?
SEED_KICKS = [(6.5, 0.56, 11.6, False), (8.0, 0.96, 8.3, True), (1.0, 0.33, 3.0, True),
              (6.0, 0.28, 21.4, False), (4.5, 0.37, 12.2, False), (7.0, 0.58, 12.1, False),
              (6.5, 0.34, 19.1, True), (5.0, 0.31, 16.1, False), (2.0, 0.26, 7.7, False),
              (3.0, 0.94, 3.2, False), (0.5, 0.45, 1.1, True), (7.0, 0.89, 7.9, False),
              (3.5, 0.17, 20.6, False)]


# The kicks of the three- and four-camera groups: (family, seed) of 2cam-240 entries.
MULTI_KICKS = [("shot", 1201), ("shot", 3001), ("wide", 501), ("post", 502), ("bar", 501),
               ("lob", 502), ("stopped", 702), ("stopped", 705), ("cleared", 801),
               ("cleared", 802)]
# Group 2cam-240-1080p: the 2cam-240 kicks with 1920x1080 cameras (the acceptance clips' renderer
# may use other image sizes; the same seeds give the same poses and looks); not in the quick
# sample.
HD_SIZE = (1920, 1080)


def size_suffix(image_size) -> str:
    """A group's name's suffix for cameras of another size than the plan's 1280x720."""
    w, h = image_size
    return "" if (w, h) == (1280, 720) else (f"-{h}p" if w * 9 == h * 16 else f"-{w}x{h}")


def plan(quick: bool, size=None, preset=None):
    """The clips: (group, family, seed, kwargs, decoys).

    ``quick`` picks a subset of the full plan, the same clips with the same seeds (a clip kept
    with ``--keep`` by one is the same clip for the other). ``size`` (w, h): every group's
    1280x720 cameras at this size instead, the groups named with its suffix
    (`size_suffix`), group 2cam-240-1080p left out. ``preset`` ("futsal"): every group's
    football kicks on that goal with its ball instead (the same families, seeds and looks; the
    groups named with the preset, e.g. 2cam-240-futsal), groups 2cam-240-1080p and seed-30fps
    left out.
    """
    if preset is not None and preset != "football":
        return [(f"{group}-{preset}", fam, seed, dict(kw, preset=preset), decoys)
                for group, fam, seed, kw, decoys in plan(quick, size)
                if "preset" not in kw and not group.endswith(size_suffix(HD_SIZE))]
    if size is not None and tuple(size) != (1280, 720):
        out = []
        for group, fam, seed, kw, decoys in plan(quick):
            if group.endswith(size_suffix(HD_SIZE)):
                continue
            if kw.get("image_size") == (1280, 720):
                group, kw = group + size_suffix(size), dict(kw, image_size=tuple(size))
            out.append((group, fam, seed, kw, decoys))
        return out
    size = (1280, 720)
    two = {"cams": 2, "fps": 240.0, "image_size": size}
    out = []  # (entry, in the quick sample)
    speeds = [5, 8, 12, 16, 20, 25, 30, 35]
    for v in speeds:
        for s in (1, 2):
            out.append((("2cam-240", "shot", 100 * v + s, dict(speed_mps=float(v), **two),
                         False), s == 1))
    for fam in ("wide", "post", "bar", "lob"):
        for s in (1, 2, 3):
            out.append((("2cam-240", fam, 500 + s, dict(two), s % 2 == 0), s == 1))
    margins = [-0.10, -0.05, -0.03, -0.02, 0.02, 0.03, 0.05, 0.10]
    for k, m in enumerate(margins):
        out.append((("2cam-240", "stopped", 700 + k, dict(margin_m=m, **two), k % 2 == 1),
                    m in (-0.10, -0.03, 0.03, 0.10)))
    for k, m in enumerate([-0.06, -0.03, 0.03, 0.06]):
        out.append((("2cam-240", "cleared", 800 + k, dict(margin_m=m, **two), False),
                    k in (0, 3)))
    # Rigs of three and four cameras (``camera_rig``: the third behind the goal, seeing the
    # mouth through the net, the fourth along the line from the other side), on kicks of
    # every family; none in the quick sample.
    by_seed = {(fam, seed): (kw, decoys) for (_, fam, seed, kw, decoys), _ in out}
    for n in (3, 4):
        for fam, seed in MULTI_KICKS:
            kw, decoys = by_seed[(fam, seed)]
            out.append(((f"{n}cam-240", fam, seed, dict(kw, cams=n), decoys), False))
    for (fam, seed), (kw, decoys) in by_seed.items():
        out.append((("2cam-240" + size_suffix(HD_SIZE), fam, seed,
                     dict(kw, image_size=HD_SIZE), decoys), False))
    one = {"cams": 1, "fps": 60.0, "image_size": size}
    for v in [10, 15, 20, 25, 30]:
        out.append((("1cam-60", "shot", 900 + v, dict(speed_mps=float(v), **one), False),
                    v in (15, 30)))
    # Looks pushed beyond the renderer's random ranges (the acceptance clips come from another
    # renderer): low sun and long shadows, dim light drifting by 25 %, the whole frame time
    # exposed (the longest blur), heavy noise and compression, dark corners.
    stress = [("shot", dict(speed_mps=10.0)), ("shot", dict(speed_mps=20.0)),
              ("shot", dict(speed_mps=30.0)), ("wide", {}), ("post", {}),
              ("stopped", dict(margin_m=-0.05)), ("stopped", dict(margin_m=0.05)),
              ("cleared", dict(margin_m=0.06))]
    for k, (fam, kw) in enumerate(stress):
        out.append((("stress-240", fam, 1100 + k, dict(stress=True, **kw, **two), k % 3 == 2),
                    k % 2 == 0))
    seed_cam = {"cams": 1, "fps": 30.0, "image_size": (640, 480), "preset": "futsal"}
    for k, (dist, _, speed, _) in enumerate(SEED_KICKS):
        out.append((("seed-30fps", "seed-kick", 1000 + k,
                     dict(speed_mps=speed, distance_m=dist, **seed_cam), False), k % 3 == 0))
    # Looks beyond the random ranges the other way from stress-240: hard midday sun over a
    # dark ambient, overcast (no sun, no shadows), a dry pale pitch with a plain orange ball,
    # a yellow panelled ball on dark grass with a long exposure.
    families = [("shot", dict(speed_mps=16.0)), ("stopped", dict(margin_m=0.04)),
                ("stopped", dict(margin_m=-0.04)), ("post", {}), ("cleared", dict(margin_m=0.05))]
    for j, look in enumerate(OTHER_LOOKS):
        for k, (fam, kw) in enumerate(families):
            seed = 1300 + 5 * j + k
            out.append((("looks-240", fam, seed, dict(look=look, **kw, **two), False),
                        k == 0))
    # More kicks off the woodwork (group woodwork-240): the posts and the bar at seeds
    # 510-529, the looks cycling through the plain one and OTHER_LOOKS, decoys in every
    # fourth; none in the quick sample.
    cycle = [None, "overcast", "yellow", "bright", "dry"]
    for fam in ("post", "bar"):
        for k, seed in enumerate(range(510, 530)):
            look = cycle[k % len(cycle)]
            kw = dict(two) if look is None else dict(two, look=look)
            out.append((("woodwork-240", fam, seed, kw, k % 4 == 3), False))
    return [entry for entry, in_quick in out if in_quick or not quick]


def _sun(elevation_deg: float, azimuth: float) -> tuple[float, float, float]:
    e = math.radians(elevation_deg)
    return (math.cos(e) * math.cos(azimuth), math.cos(e) * math.sin(azimuth), math.sin(e))


# The looks of group looks-240: each a change of the scene's random look (the rng: the seed's).
OTHER_LOOKS = {
    "bright": lambda look, rng: dataclasses.replace(
        look, sun_direction=_sun(70.0, rng.uniform(0, 6.28)), sun_rgb=(1.0, 0.97, 0.9),
        ambient_rgb=(0.12, 0.13, 0.15), exposure_s=1 / 4000, noise_dn=1.0, shadows=True),
    "overcast": lambda look, rng: dataclasses.replace(
        look, sun_rgb=(0.05, 0.05, 0.05), ambient_rgb=(0.7, 0.72, 0.75), shadows=False),
    "dry": lambda look, rng: dataclasses.replace(
        look, grass_rgb=((0.35, 0.33, 0.18), (0.38, 0.36, 0.2)), ball_texture="plain",
        ball_rgb=((0.95, 0.55, 0.10), (0.95, 0.55, 0.10))),
    "yellow": lambda look, rng: dataclasses.replace(
        look, grass_rgb=((0.05, 0.2, 0.04), (0.07, 0.28, 0.05)), ball_texture="panels",
        ball_rgb=((0.95, 0.85, 0.15), (0.10, 0.15, 0.55)), exposure_s=1 / 300),
}


# The kicks of ``--mixed``: (family, seed) of 2cam-240 entries of the plan.
MIXED_KICKS = [("shot", 1201), ("shot", 2501), ("shot", 3501), ("post", 501), ("bar", 502),
               ("stopped", 702), ("stopped", 705), ("cleared", 803)]


def mixed_plan(rates: tuple[float, ...]):
    """``MIXED_KICKS`` at 240 + 240 (as in the plan) and at ``rates`` (group ``2cam-A+B``)."""
    full = {(fam, seed): (kw, decoys) for group, fam, seed, kw, decoys in plan(False)
            if group == "2cam-240"}
    name = "2cam-" + "+".join(f"{r:g}" for r in rates)
    out = []
    for fam, seed in MIXED_KICKS:
        kw, decoys = full[(fam, seed)]
        out.append(("2cam-240", fam, seed, kw, decoys))
        out.append((name, fam, seed, dict(kw, fps=rates), decoys))
    return out


def build(family, seed, kwargs, decoys, rig="line"):
    if rig != "line":
        kwargs = dict(kwargs, rig=rig)
    if family == "seed-kick":
        kw = dict(kwargs)
        dist = kw.pop("distance_m")
        speed = kw.pop("speed_mps")
        if speed < 4.0:
            # The seed's slowest kicks roll: a rolling ball reaching the line at its speed.
            return make_scene("stopped", seed=seed, margin_m=0.6, speed_mps=speed,
                              keeper=False, **kw)
        rng = np.random.default_rng(seed)
        origin = (float(rng.uniform(-0.8, 0.8)), -max(dist, 1.5))
        try:
            return make_scene("shot", seed=seed, speed_mps=speed, origin_m=origin, **kw)
        except ValueError:
            # No kick in the air covers the distance at the seed's (average) speed: the ball
            # was driven along the ground.
            return make_scene("stopped", seed=seed, margin_m=0.6, speed_mps=speed,
                              keeper=False, **kw)
    kw = dict(kwargs)
    look = kw.pop("look", None)
    if look is not None:
        scene = make_scene(family, seed=seed, decoys=decoys, **kw)
        changed = OTHER_LOOKS[look](scene.look, np.random.default_rng(seed))
        return dataclasses.replace(scene, name=f"{scene.name}+{look}", look=changed)
    if kw.pop("stress", False):
        scene = make_scene(family, seed=seed, decoys=decoys, **kw)
        rng = np.random.default_rng(seed + 7)
        elevation = math.radians(rng.uniform(5.0, 12.0))
        azimuth = rng.uniform(0.0, 2.0 * math.pi)
        look = dataclasses.replace(
            scene.look, sun_direction=(math.cos(elevation) * math.cos(azimuth),
                                       math.cos(elevation) * math.sin(azimuth),
                                       math.sin(elevation)),
            sun_rgb=tuple(0.4 * c for c in scene.look.sun_rgb), exposure_s=0.98 / kw["fps"],
            noise_dn=6.0, crf=33, gain_amplitude=0.25, gain_period_s=0.5, vignette=0.5,
            shadows=True)
        return dataclasses.replace(scene, name=scene.name + "+stress", look=look)
    return make_scene(family, seed=seed, decoys=decoys, **kw)


def _is_kept(clip: Path, scene) -> bool:
    # A kept clip is reused only if it is this scene (its truth names the scene) seen by
    # these cameras (a clip of the same kick on another rig or image size is rendered again).
    truth_file = clip / "truth.json"
    if (not truth_file.exists()
            or json.loads(truth_file.read_text()).get("scene") != scene.name):
        return False
    kept = load_calibration(clip / "calib.json").cameras
    return len(kept) == len(scene.cameras) and all(
        np.allclose(a.centre_m, b.centre_m, atol=1e-6) and a.fps == b.fps and a.t0_s == b.t0_s
        and a.image_size == b.image_size for a, b in zip(kept, scene.cameras, strict=True))


def judge_clip(clip: Path, method: str = "lm"):
    calib = load_calibration(clip / "calib.json")
    sources = [FileSource(clip / f"{c.name}.mp4", c, k) for k, c in enumerate(calib.cameras)]
    judge = Judge(calib)
    for fitter in (judge.fitter.air, judge.fitter.ground):
        object.__setattr__(fitter, "method", method)
    judge.fitter.warm_up()
    start = time.perf_counter()
    cpu0, main0 = time.process_time(), time.thread_time()
    decisions = []
    instants = 0
    # Steady state: from the instant the backgrounds are built and blended (the first half
    # second of video) to the end, as a long live stream runs.
    settle = int(0.5 * instant_rate(calib.cameras))
    t_settled = None
    for group in synchronised(sources):
        instants += 1
        decisions.extend(judge.feed(group))
        if instants == settle:
            t_settled = time.perf_counter()
    decisions.extend(judge.finish())
    wall = time.perf_counter() - start
    judge.steady_per_s = (math.nan if t_settled is None else
                          (instants - settle) / max(time.perf_counter() - t_settled, 1e-9))
    judge.cpu_s = time.process_time() - cpu0  # every thread: decoding, judging, fits
    judge.main_cpu_s = time.thread_time() - main0  # the judging thread alone
    for s in sources:
        s.close()
    return decisions, instants, wall, judge


def judge_row(clip: Path, group: str, family: str, seed: int, name: str, truth: dict,
              cameras: int, fps: float, decoys: bool) -> dict:
    """Judge one kept clip and score it against its truth (one printed line, one row)."""
    decisions, instants, wall, judge = judge_clip(clip)
    row = {"clip": clip.name, "group": group, "family": family, "seed": seed, "scene": name,
           "decoys": decoys, "cameras": cameras, "fps": fps,
           "instants": instants, "wall_s": wall, "instants_per_s": instants / wall,
           "steady_instants_per_s": judge.steady_per_s,
           "ray_rejects": judge.tracker.ray_rejects,
           "fit_s": judge.fit_seconds, "fits": judge.fits,
           "cpu_ms_per_instant": 1000 * judge.cpu_s / instants,
           "main_cpu_ms_per_instant": 1000 * judge.main_cpu_s / instants,
           "load": os.getloadavg()[0]}
    row.update(score(truth, decisions, fps))
    row.update(detector_errors(clip, judge))
    err = row.get("crossing_error_m")
    print(f"{group:10s} {name:28s} truth {'G' if truth['goal'] else '-'} "
          f"{truth['margin_m'] * 1000:+8.1f} mm  judged {row['verdict']:9s} "
          f"{row.get('judged_margin_m', math.nan) * 1000:+8.1f} ± "
          f"{row.get('judged_sigma_m', math.nan) * 1000:5.1f} mm  "
          f"{'ok ' if row['correct'] else 'BAD'} "
          f"cross {'' if err is None else f'{err * 1000:6.1f} mm'} "
          f"lat {row.get('latency_frames', '')} "
          f"{row['instants_per_s']:6.1f} inst/s cpu {row['cpu_ms_per_instant']:.2f} ms",
          flush=True)
    return row


def detector_errors(clip: Path, judge) -> dict:
    """The followed ball's blobs against the rendered truth: centre errors (px) and the ratio
    of the measured radius to the true one, per blob."""
    from vision._camera import apparent_radius_px, project
    from vision._path import BallPath

    path = BallPath.from_csv((clip / "track.csv").read_text())
    centre, ratio = [], []
    for track in judge.tracker.history:
        for o in track.observations:
            for k, b in o.blobs.items():
                cam = judge.cameras[k]
                p = np.asarray(path.position_at(o.frame_times[k]), float).reshape(1, 3)
                uv = project(cam, p)[0]
                centre.append(math.hypot(b.u - uv[0], b.v - uv[1]))
                ratio.append(b.radius_px / float(apparent_radius_px(cam, p, judge.goal
                                                                    .ball_radius_m)[0]))
    return {"centre_px": centre, "radius_ratio": ratio}


def decode_rate(clip: Path) -> float:
    calib = load_calibration(clip / "calib.json")
    sources = [FileSource(clip / f"{c.name}.mp4", c, k) for k, c in enumerate(calib.cameras)]
    start = time.perf_counter()
    n = sum(1 for _ in synchronised(sources))
    wall = time.perf_counter() - start
    for s in sources:
        s.close()
    return n / wall


def judge_decoded(clip: Path) -> tuple[float, float]:
    """The judging thread alone: ``Judge.feed`` over a clip decoded beforehand (no decoding
    threads beside it), CPU ms per instant of that thread: over the whole clip, and after
    its first 0.5 s (the backgrounds built and blended, as a long live stream runs)."""
    calib = load_calibration(clip / "calib.json")
    sources = [FileSource(clip / f"{c.name}.mp4", c, k) for k, c in enumerate(calib.cameras)]
    groups = list(synchronised(sources))
    for s in sources:
        s.close()
    judge = Judge(calib)
    judge.fitter.warm_up()
    settle = int(0.5 * instant_rate(calib.cameras))
    cpu0 = time.thread_time()
    cpu_settled = math.nan
    for k, group in enumerate(groups):
        judge.feed(group)
        if k + 1 == settle:
            cpu_settled = time.thread_time()
    judge.finish()
    cpu1 = time.thread_time()
    whole = 1000.0 * (cpu1 - cpu0) / max(len(groups), 1)
    steady = 1000.0 * (cpu1 - cpu_settled) / max(len(groups) - settle, 1)
    return whole, steady


def score(truth: dict, decisions, fps: float) -> dict:
    goal_true = truth["goal"]
    margin = truth["margin_m"]
    final = [d for d in decisions if d.verdict.value in ("goal", "no_goal", "uncertain")]
    goals = [d for d in final if d.verdict.value == "goal"]
    verdict = "goal" if goals else ("uncertain" if any(d.verdict.value == "uncertain"
                                                        for d in final) else "no_goal")
    if not final:
        verdict = "none"
    row = {"verdict": verdict, "true_goal": goal_true, "true_margin_m": margin}
    outside = abs(margin) > BAND_M
    if verdict == "goal":
        row["correct"] = goal_true
    elif verdict == "no_goal":
        row["correct"] = not goal_true
    elif verdict == "uncertain":
        row["correct"] = not outside
    else:
        row["correct"] = not goal_true and not outside
    row["false_goal"] = verdict == "goal" and not goal_true
    best = max(final, key=lambda d: d.margin_m if math.isfinite(d.margin_m) else -9,
               default=None)
    if best is not None:
        row["judged_margin_m"] = best.margin_m
        row["judged_sigma_m"] = best.uncertainty_m
    if goals and truth["crossing"]:
        g = goals[0]
        c = truth["crossing"]
        row["crossing_error_m"] = math.hypot(g.x_m - c["x"], g.z_m - c["z"])
        row["crossing_dt_s"] = g.t_s - c["t"]
        # The error per axis against the crossing's stated standard errors (x, z).
        row["crossing_dx_m"] = float(g.x_m - c["x"])
        row["crossing_dz_m"] = float(g.z_m - c["z"])
        if g.extra.get("crossing_sigma_m") is not None:
            row["crossing_sigma_m"] = list(g.extra["crossing_sigma_m"])
        after = math.ceil(c["t"] * fps - 1e-9) / fps
        row["latency_s"] = g.decided_t_s - after
        row["latency_frames"] = round((g.decided_t_s - after) * fps)
    return row


def fit_methods(clip: Path) -> dict:
    """The goal clip's decisive fit by both methods: time and agreement."""
    out = {}
    for method in ("lm", "lbfgs"):
        t0 = time.perf_counter()
        decisions, _, _, judge = judge_clip(clip, method)
        out[method] = {"total_s": time.perf_counter() - t0, "fit_s": judge.fit_seconds,
                       "fits": judge.fits,
                       "goal": [d.to_json() for d in decisions if d.verdict.value == "goal"]}
    return out


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not WxH: {text!r}") from None
    if not (64 <= w <= 3840 and 48 <= h <= 2160):
        raise argparse.ArgumentTypeError(f"image size {w}x{h} outside 64x48 to 3840x2160")
    return w, h


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--keep", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--only", default=None, help="only this group")
    ap.add_argument("--rig", choices=RIGS, default="line",
                    help="the cameras' poses (vision.camera_rig): 'line' (the default: one "
                         "camera along the goal line, one oblique from the front) or 'corners' "
                         "(both in front on either side, above the bar); the same kicks and "
                         "looks either way")
    ap.add_argument("--alone", action="store_true",
                    help="only the judging thread alone on each clip's decoded frames (CPU ms "
                         "per instant, whole clip and after its first 0.5 s): for comparing "
                         "two versions of vision on the same kept clips")
    ap.add_argument("--mixed", default=None, metavar="FPS,FPS",
                    help="judge a handful of 2cam-240 kicks at 240 + 240 and at these rates "
                         "(e.g. 240,120), side by side")
    ap.add_argument("--no-methods", action="store_true",
                    help="skip the LM against L-BFGS comparison (L-BFGS compiles for minutes)")
    ap.add_argument("--size", type=_size, default=None, metavar="WxH",
                    help="render the plan's 1280x720 cameras at this image size instead (e.g. "
                         "1920x1080; the groups named with a suffix, e.g. 2cam-240-1080p)")
    ap.add_argument("--preset", choices=("football", "futsal"), default="football",
                    help="the goal and ball of the plan's kicks (default football; futsal: "
                         "the same families and seeds on a 3 x 2 m goal with a size-4 ball, "
                         "the groups named e.g. 2cam-240-futsal)")
    ap.add_argument("--clip", type=Path, action="append", default=[],
                    help="judge and score this rendered clip (a directory with calib.json, "
                         "the videos and truth.json) instead of the plan; repeatable")
    args = ap.parse_args()
    if args.clip:
        rows = []
        for clip in args.clip:
            truth = json.loads((clip / "truth.json").read_text())
            calib = load_calibration(clip / "calib.json")
            rates = dict.fromkeys(f"{c.fps:g}" for c in calib.cameras)
            group = (f"{len(calib.cameras)}cam-{'+'.join(rates)}"
                     if "stress" not in truth["scene"] else "stress-240")
            group += size_suffix(calib.cameras[0].image_size)
            rows.append(judge_row(clip, group, truth["scene"].split("-")[0], 0, truth["scene"],
                                  truth, len(calib.cameras), instant_rate(calib.cameras),
                                  False))
        report(rows)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
        return 0
    root = args.keep or Path(tempfile.mkdtemp(prefix="bench-judge-"))
    root.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"clips in {root}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores",
          flush=True)
    rates = None if args.mixed is None else tuple(float(v) for v in args.mixed.split(","))
    entries = plan(args.quick, args.size, args.preset) if rates is None else mixed_plan(rates)
    for group, family, seed, kwargs, decoys in entries:
        if args.only and group != args.only:
            continue
        clip = root / f"{group}-{family}-{seed}"
        try:
            scene = build(family, seed, kwargs, decoys, args.rig)
        except ValueError as exc:
            print(f"{group} {family} {seed}: no scene ({exc})", flush=True)
            continue
        if not _is_kept(clip, scene):
            render_scene(scene, clip)
        if args.alone:
            whole, steady = judge_decoded(clip)
            rows.append({"group": group, "scene": scene.name, "alone_ms": whole,
                         "alone_steady_ms": steady, "load": os.getloadavg()[0]})
            print(f"{group:10s} {scene.name:28s} judging thread alone {whole:.2f} ms CPU per "
                  f"instant, {steady:.2f} ms after 0.5 s (load {os.getloadavg()[0]:.1f})",
                  flush=True)
            continue
        truth = json.loads((clip / "truth.json").read_text())
        row = judge_row(clip, group, family, seed, scene.name, truth, len(scene.cameras),
                        instant_rate(scene.cameras), decoys)
        if family == "seed-kick":
            row["seed_speed_mps"] = kwargs["speed_mps"]
        rows.append(row)
    if args.alone:
        for group in dict.fromkeys(r["group"] for r in rows):
            rs = [r for r in rows if r["group"] == group]
            print(f"{group}: judging thread alone, median over {len(rs)} clips: "
                  f"{np.median([r['alone_ms'] for r in rs]):.2f} ms CPU per instant, "
                  f"{np.median([r['alone_steady_ms'] for r in rs]):.2f} ms after the first "
                  f"0.5 s (load average {np.median([r['load'] for r in rs]):.1f})")
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
        return 0
    report(rows)
    if rates is not None:
        side_by_side(rows)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
        return 0
    # Decoding alone on the first full-size two-camera clip: the floor of the pipeline.
    first = next((root / f"{r['group']}-{r['family']}-{r['seed']}" for r in rows
                  if r["group"] == "2cam-240"), None)
    if first is not None:
        rates = [decode_rate(first) for _ in range(3)]
        print(f"\ndecoding alone (PyAV, 2 x 1280x720 H.264, threads): "
              f"{statistics.median(rates):.0f} instants/s (median of 3)")
        alone = [judge_decoded(first) for _ in range(3)]
        print(f"judging thread alone on decoded frames ({first.name}): "
              f"{statistics.median(a[0] for a in alone):.2f} ms CPU per instant, "
              f"{statistics.median(a[1] for a in alone):.2f} ms after the first 0.5 s "
              f"(medians of 3; load average {os.getloadavg()[0]:.1f})")
        goal_clip = next((root / f"{r['group']}-{r['family']}-{r['seed']}" for r in rows
                          if r["group"] == "2cam-240" and r["verdict"] == "goal"), None)
        if goal_clip is not None and not args.no_methods:
            print("track fit, same clip:", json.dumps(fit_methods(goal_clip)))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


def side_by_side(rows):
    """``--mixed``: each kick at 240 + 240 and at the mixed rates, one line each."""
    print("\n== the same kicks, 240 + 240 against mixed rates ==")
    by = {}
    for r in rows:
        by.setdefault((r["family"], r["seed"]), {})[r["group"]] = r
    for (fam, seed), pair in by.items():
        cells = []
        for group, r in pair.items():
            err = r.get("crossing_error_m")
            cells.append(f"{group}: {r['verdict']:9s} {'ok ' if r['correct'] else 'BAD'} "
                         f"cross {'   -   ' if err is None else f'{err * 1000:5.1f} mm'} "
                         f"lat {r.get('latency_frames', '-')!s:>3} rejects {r['ray_rejects']}")
        print(f"{fam:8s} {seed:5d}  " + " | ".join(cells))


def report(rows):
    print("\n== summary ==")
    for group in dict.fromkeys(r["group"] for r in rows):
        rs = [r for r in rows if r["group"] == group]
        errs = [r["crossing_error_m"] for r in rs if "crossing_error_m" in r]
        lat = [r["latency_frames"] for r in rs if "latency_frames" in r]
        lat_s = [r["latency_s"] for r in rs if "latency_s" in r]
        outside = [r for r in rs if abs(r["true_margin_m"]) > BAND_M]
        ok = sum(r["correct"] for r in outside)
        uncertain_out = sum(r["verdict"] == "uncertain" for r in outside)
        false_goals = sum(r["false_goal"] for r in rs)
        rate = [r["instants_per_s"] for r in rs]
        print(f"{group}: {len(rs)} clips; decisions correct {ok}/{len(outside)} beyond "
              f"±{BAND_M * 1000:.0f} mm ({uncertain_out} uncertain there); false goals "
              f"{false_goals}")
        if errs:
            print(f"  crossing error: median {np.median(errs) * 1000:.1f} mm, max "
                  f"{max(errs) * 1000:.1f} mm over {len(errs)} goals")
        if lat:
            print(f"  latency after the frame past the crossing: median {np.median(lat):.0f} "
                  f"frames ({np.median(lat_s) * 1000:.1f} ms), max {max(lat)} frames "
                  f"({max(lat_s) * 1000:.1f} ms)")
        cpu = [r["cpu_ms_per_instant"] for r in rs]
        main_cpu = [r["main_cpu_ms_per_instant"] for r in rs]
        steady = [r["steady_instants_per_s"] for r in rs
                  if math.isfinite(r.get("steady_instants_per_s", math.nan))]
        cams = rs[0]["cameras"]
        print(f"  throughput: median {np.median(rate):.0f} instants/s "
              f"(each instant one frame per camera), min {min(rate):.0f}; after the first "
              f"0.5 s (backgrounds built): median "
              f"{np.median(steady) if steady else math.nan:.0f} instants/s; CPU per instant: "
              f"median {np.median(cpu):.2f} ms in all threads, {np.median(main_cpu):.2f} ms in "
              f"the judging thread (load average {np.median([r['load'] for r in rs]):.1f})")
        # What the CPU time allows on two idle cores: the judging thread is one core's work,
        # decoding and the fits' threads share the other.
        ceiling = min(2000.0 / np.median(cpu), 1000.0 / np.median(main_cpu))
        print(f"  CPU-bound ceiling on 2 idle cores: {ceiling:.0f} instants/s, i.e. "
              f"{ceiling:.0f} frames/s for each of the {cams} camera(s)")
        rejects = [r.get("ray_rejects", 0) for r in rs]
        if rs[0]["cameras"] > 1:
            print(f"  instants whose rays all missed: median {np.median(rejects):.0f}, max "
                  f"{max(rejects)} per clip (the out-of-sync test fires at 6 of the followed "
                  f"ball's latest 24 paired instants, fewer for a slower second camera)")
        centre = [v for r in rs for v in r.get("centre_px", [])]
        ratio = [v for r in rs for v in r.get("radius_ratio", [])]
        if centre:
            print(f"  detector, {len(centre)} blobs of the followed ball: centre error median "
                  f"{np.median(centre):.2f} px, 90th percentile {np.percentile(centre, 90):.2f} "
                  f"px; measured/true radius median {np.median(ratio):.2f} (10-90 %: "
                  f"{np.percentile(ratio, 10):.2f}-{np.percentile(ratio, 90):.2f})")
        if group == "seed-30fps":
            signalled = sum(r["verdict"] == "goal" for r in rs)
            goals = sum(r["true_goal"] for r in rs)
            print(f"  seed 003's kick-speed test: {signalled} of {len(rs)} kicks signalled "
                  f"(true goals {goals}; the seed signalled 4 of 13)")


if __name__ == "__main__":
    sys.exit(main())
