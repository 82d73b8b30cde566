"""``kickopt sweep``: success maps over grids, P(goal) by Monte Carlo, shards and their merge,
and the built-in studies."""

from __future__ import annotations

import argparse
import json
import os
import sys

from ._args import (
    CliError,
    add_scenario_arguments,
    build_model,
    build_scenario,
    check_output_path,
    check_range,
    finite,
    integer,
    json_text,
    quote,
    seed,
)

# kickopt._parameters.PARAMETERS' names, spelled out so that building the parser imports no JAX.
PARAMETER_NAMES = ("speed", "elevation", "azimuth", "sidespin", "topspin", "cd_scale",
                   "cl_scale", "drag_crisis_speed", "air_density", "wind_x", "wind_y",
                   "spin_decay")
KICK_FLAGS = (("speed", 27.0, "M/S", "launch speed, (0, 60] m/s"),
              ("elevation", 20.0, "DEG", "angle above the horizontal, (-90, 90) deg"),
              ("azimuth", 0.0, "DEG", "from the line ball->goal centre, positive towards +x"),
              ("sidespin", 0.0, "REV/S", "about the vertical; positive curls to the kicker's "
                                         "left"),
              ("topspin", 0.0, "REV/S", "positive dips the ball, negative floats it"))
STUDIES = ("penalty-window",)
MAX_POINTS = 10**9


def grid_axis(text: str) -> tuple[str, list[float]]:
    """An argparse type: ``NAME=LO:HI:N`` or ``NAME=V1,V2,...``."""
    name, sep, spec = text.partition("=")
    name = name.strip()
    if not sep or name not in PARAMETER_NAMES:
        raise argparse.ArgumentTypeError(
            f"--grid {quote(text)}: use NAME=LO:HI:N or NAME=V1,V2,... with NAME one of "
            f"{', '.join(PARAMETER_NAMES)}")
    try:
        if ":" in spec:
            lo, hi, n = spec.split(":")
            lo, hi, n = finite(lo), finite(hi), int(n)
            if not 1 <= n <= 100_000:
                raise argparse.ArgumentTypeError(f"--grid {name}: N {n} outside 1 to 100000")
            if n > 1 and not lo < hi:
                raise argparse.ArgumentTypeError(f"--grid {name}: LO {lo:g} must be below HI "
                                                 f"{hi:g}")
            values = [lo + (hi - lo) * i / max(n - 1, 1) for i in range(n)]
        else:
            values = sorted(finite(v) for v in spec.split(","))
    except (ValueError, argparse.ArgumentTypeError) as exc:
        if isinstance(exc, argparse.ArgumentTypeError) and str(exc).startswith("--grid"):
            raise
        raise argparse.ArgumentTypeError(
            f"--grid {quote(text)}: use NAME=LO:HI:N (N a whole number) or NAME=V1,V2,..."
        ) from None
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"--grid {name}: values repeat")
    return name, values


def noise_spec(text: str) -> dict[str, float]:
    """An argparse type: ``NAME=SIGMA,...`` (``spin`` sets sidespin and topspin)."""
    out = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in PARAMETER_NAMES + ("spin",):
            raise argparse.ArgumentTypeError(
                f"--noise {quote(text)}: use NAME=SIGMA,... with NAME one of spin, "
                f"{', '.join(PARAMETER_NAMES)}")
        sigma = finite(value)
        if sigma < 0:
            raise argparse.ArgumentTypeError(f"--noise {key}: must be >= 0, got {sigma:g}")
        for k in (("sidespin", "topspin") if key == "spin" else (key,)):
            out[k] = sigma
    return out


def shard_spec(text: str) -> tuple[int, int]:
    """An argparse type: ``I/N`` with 0 <= I < N."""
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard {quote(text)}: use I/N, e.g. 0/4") from None
    if not 0 <= i < n <= 100_000:
        raise argparse.ArgumentTypeError(f"--shard {text}: need 0 <= I < N <= 100000")
    return i, n


def register(sub) -> None:
    """Add ``sweep`` (and ``sweep merge``) to the ``kickopt`` sub-command parsers."""
    p = sub.add_parser(
        "sweep", help="success maps over parameter grids, P(goal) by Monte Carlo",
        description="Evaluate many kicks at once: a grid of up to four parameters (--grid), a "
                    "Monte Carlo sample around one kick (--noise, --samples) or a built-in "
                    "study (--study). `kickopt sweep merge SHARD.npz ... --out FILE.npz` joins "
                    "the shards of a sweep run with --shard I/N.")
    p.add_argument("action", nargs="?", choices=("merge",), default=None,
                   help="merge: join shard files (given after it) into one sweep file")
    p.add_argument("shards", nargs="*", metavar="SHARD.npz", help="merge: the shard files")
    add_scenario_arguments(p)
    for name, default, metavar, text in KICK_FLAGS:
        p.add_argument(f"--{name}", type=finite, default=default, metavar=metavar, help=text)
    p.add_argument("--grid", type=grid_axis, action="append", default=[],
                   metavar="NAME=LO:HI:N",
                   help="a grid axis (1 to 4 of them; NAME=V1,V2,... lists values): "
                        f"{', '.join(PARAMETER_NAMES)}, in m/s, deg, rev/s, kg/m^3, s or "
                        "plain factors")
    p.add_argument("--noise", type=noise_spec, default=None, metavar="NAME=SIGMA,...",
                   help="Monte Carlo: standard deviations about the kick, e.g. speed=1,"
                        "elevation=1,azimuth=1,spin=1")
    p.add_argument("--samples", type=integer, default=100_000, metavar="N",
                   help="Monte Carlo samples")
    p.add_argument("--seed", type=seed, default=0, help="Monte Carlo seed")
    p.add_argument("--study", choices=STUDIES, default=None,
                   help="penalty-window: seed 001's elevation window into the 1.70-1.85 m "
                        "band from the futsal penalty mark, against speed, with and without "
                        "drag")
    p.add_argument("--tolerance", type=finite, default=1e-3, metavar="M",
                   help="goal-plane accuracy the RK4 step is chosen for, 1e-5 to 0.1 m")
    p.add_argument("--step", type=finite, default=None, metavar="S",
                   help="expert: this RK4 step instead of the one chosen for --tolerance, s")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                   help="arithmetic (float32 for accelerators; its error is measured in "
                        "benchmarks/README.md)")
    p.add_argument("--chunk", type=integer, default=65536, metavar="N",
                   help="kicks per call of the compiled program (bounds memory)")
    p.add_argument("--devices", default="all", metavar="all|N",
                   help="devices to shard over (on a CPU, all = one per core)")
    p.add_argument("--shard", type=shard_spec, default=None, metavar="I/N",
                   help="evaluate slice I of N of the sweep only (needs --out); join the "
                        "slices with `kickopt sweep merge`")
    p.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="jax.distributed: the coordinator's address (every process gets the "
                        "same one)")
    p.add_argument("--num-processes", type=integer, default=None, metavar="N",
                   help="jax.distributed: how many processes")
    p.add_argument("--process-id", type=integer, default=None, metavar="I",
                   help="jax.distributed: this process, 0 to N-1 (0 writes the outputs)")
    p.add_argument("--flight", choices=("whole", "contact-free"), default="whole",
                   help="whose outcomes: the whole flight's (default: bounces, posts and bar, "
                        "nets, wall, as kickopt simulate judges it) or the contact-free "
                        "flight's (clean entries only, what kickopt solve plans on; faster)")
    p.add_argument("--out", default=None, metavar="FILE.npz",
                   help="write the sweep (a .json for --study)")
    p.add_argument("--csv", default=None, metavar="FILE.csv", help="also write one row per kick")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="success map (2-D), profile (1-D), goal-mouth scatter (Monte Carlo)")
    p.add_argument("--mark-solution", default=None, metavar="TARGET",
                   help="2-D kick grids: solve for TARGET (as kickopt solve --target) over the "
                        "two axes and mark the kick on the map")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _progress(args, total_label: str):
    """A rich progress bar on a terminal (stderr), else nothing; returns (callback, stop)."""
    if args.quiet or not sys.stderr.isatty():
        return None, lambda: None
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("kicks"), TimeElapsedColumn(), TextColumn("eta"),
                   TimeRemainingColumn(), console=Console(stderr=True), transient=True)
    task = bar.add_task(f"{total_label} (choosing the step, compiling)", total=None)
    bar.start()

    def update(done, total):
        bar.update(task, completed=done, total=total, description=total_label)

    return update, bar.stop


def _devices(args):
    import jax

    devices = jax.devices()
    if args.devices == "all":
        return devices
    n = _device_count(args.devices)
    if not 1 <= n <= len(devices):
        hint = (" (on a CPU: start with XLA_FLAGS=--xla_force_host_platform_device_count="
                f"{n})") if devices[0].platform == "cpu" else ""
        raise CliError(f"--devices {n}: {len(devices)} device(s) available{hint}")
    return devices[:n]


# The most devices --devices asks for (on a CPU each is a simulated host device).
MAX_DEVICES = 1024


def _device_count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise CliError(f"--devices {quote(text)}: use all or a whole number") from None
    if not 1 <= n <= MAX_DEVICES:
        raise CliError(f"--devices {n}: use all or a whole number from 1 to {MAX_DEVICES}")
    return n


def _start_runtime(args) -> None:
    """Host devices per core (``--devices all`` on a CPU) and ``jax.distributed``; before any
    computation."""
    distributed = [args.coordinator, args.num_processes, args.process_id]
    if any(v is not None for v in distributed) and not all(v is not None for v in distributed):
        raise CliError("--coordinator, --num-processes and --process-id go together")
    if args.num_processes is not None:
        check_range("--num-processes", args.num_processes, 1, 4096)
        check_range("--process-id", args.process_id, 0, args.num_processes - 1)
    from jax._src import xla_bridge

    flags = os.environ.get("XLA_FLAGS", "")
    # Read when JAX creates its CPU client (nothing to do once it has; no effect on a GPU).
    if ("xla_force_host_platform_device_count" not in flags
            and not xla_bridge.backends_are_initialized()):
        wanted = os.cpu_count() or 1
        if args.devices != "all":
            wanted = _device_count(args.devices)
        os.environ["XLA_FLAGS"] = (f"{flags} --xla_force_host_platform_device_count="
                                   f"{wanted}").strip()
    if args.coordinator is not None:
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)


def _stop_runtime(args) -> None:
    """Leave ``jax.distributed`` together: every process waits at its shutdown barrier until
    all arrive, so that none exits (and closes its collective sockets) while another still
    exchanges data or writes the outputs (an early exit reset process 0's gloo connection)."""
    if args.coordinator is None:
        return
    import jax

    try:
        jax.distributed.shutdown()
    except Exception as exc:  # a peer that already failed: its own error says why
        print(f"kickopt sweep: note: leaving jax.distributed: {str(exc)[:200]}",
              file=sys.stderr)


def _base(args, scenario, model):
    from .._kick import Kick

    for name, lo, hi, unit in (("speed", 0.0, 60.0, "m/s"), ("elevation", -90.0, 90.0, "deg"),
                               ("azimuth", -180.0, 180.0, "deg"),
                               ("sidespin", -50.0, 50.0, "rev/s"),
                               ("topspin", -50.0, 50.0, "rev/s")):
        check_range(f"--{name}", getattr(args, name), lo, hi, unit=unit)
    return Kick.from_cli_units(args.speed, args.elevation, args.azimuth, args.sidespin,
                               args.topspin)


def _meta(mode, names, scenario, model, kick, result, tolerance, extra):
    from .._model_file import model_to_dict
    from .._parameters import PARAMETERS

    wall = scenario.wall
    return {
        "mode": mode, "names": list(names),
        "units": [PARAMETERS[n].unit for n in names],
        "scenario": {
            "name": scenario.name, "preset": scenario.preset,
            "ball_position_m": [float(v) for v in scenario.ball_position_m],
            "goal_width_m": float(scenario.goal_width_m),
            "goal_height_m": float(scenario.goal_height_m),
            "line_width_m": float(scenario.line_width_m),
            "ball_radius_m": float(scenario.ball_radius_m),
            "wall": None if wall is None else {
                "centre_m": [float(v) for v in wall.centre_m],
                "normal": [float(v) for v in wall.normal],
                "half_width_m": float(wall.half_width_m), "height_m": float(wall.height_m)}},
        "model": model_to_dict(model),
        "kick": {k: kick.to_cli_units()[k] for k in ("speed_mps", "elevation_deg",
                                                     "azimuth_deg", "sidespin_rps",
                                                     "topspin_rps")},
        "integrator": {"name": "rk4", "step_s": result.integrator.step_s,
                       "t_max_s": result.integrator.t_max_s},
        "tolerance_m": tolerance, "pilot_error_m": result.pilot_error_m,
        "dtype": result.dtype, "size": result.size,
        "flight": "whole" if result.whole_flight else "contact-free", **extra,
    }


def run(args: argparse.Namespace) -> int:
    """``kickopt sweep``."""
    if args.action == "merge":
        return _run_merge(args)
    if args.shards:
        raise CliError(f"unexpected argument {quote(args.shards[0])} (shard files follow "
                       "`kickopt sweep merge`)")
    check_output_path("--plot", args.plot, (".png",))
    check_output_path("--csv", args.csv, (".csv",))
    if args.integrator != "rk4":
        raise CliError("--integrator diffrax: sweeps integrate with RK4 at the step chosen for "
                       "--tolerance (a vmapped adaptive solve runs as long as its slowest lane)")
    check_range("--tolerance", args.tolerance, 1e-5, 0.1, unit="m")
    check_range("--chunk", args.chunk, 128, 2**24)
    if args.step is not None:
        check_range("--step", args.step, 1e-4, 0.5, open_lo=True, unit="s")
    if args.study is not None:
        return _run_study(args)
    modes = [bool(args.grid), args.noise is not None]
    if sum(modes) != 1:
        raise CliError("give --grid (1 to 4 axes), or --noise with --samples (Monte Carlo), or "
                       "--study")
    check_output_path("--out", args.out, (".npz",))
    if args.shard is not None and args.out is None:
        raise CliError("--shard needs --out (the shard's file, for `kickopt sweep merge`)")
    if args.shard is not None and (args.plot or args.csv or args.mark_solution):
        raise CliError("--shard writes only --out: plot and CSV the merged file")
    _start_runtime(args)
    try:
        return _run_sweep(args)
    finally:
        _stop_runtime(args)


def _run_sweep(args) -> int:
    scenario = build_scenario(args)
    model = build_model(args, scenario)
    kick = _base(args, scenario, model)

    import jax
    import numpy as np

    from .._integrate import RK4
    from .._parameters import PARAMETERS, check_names
    from .._parameters import values as parameter_values
    from .._sweep import GridSampler, NormalSampler, sweep
    from .._sweep_file import save, save_csv, sweep_arrays

    if args.grid:
        names = [name for name, _ in args.grid]
        if not 1 <= len(names) <= 4:
            raise CliError(f"--grid: 1 to 4 axes, got {len(names)}")
        if len(set(names)) != len(names):
            raise CliError("--grid: each parameter may be an axis once")
        for name, values in args.grid:
            p = PARAMETERS[name]
            check_range(f"--grid {name}", min(values), p.lo, p.hi, unit=p.unit)
            check_range(f"--grid {name}", max(values), p.lo, p.hi, unit=p.unit)
        try:
            check_names(names, model, "grid axis")
        except ValueError as exc:
            raise CliError(str(exc)) from None
        sampler = GridSampler(tuple(names), tuple(jax.device_put(np.asarray(v, float))
                                                  for _, v in args.grid))
        size = sampler.size
        mode = "grid"
        extra = {"axes": [v for _, v in args.grid], "shape": list(sampler.shape)}
    else:
        check_range("--samples", args.samples, 1, MAX_POINTS)
        noise = {k: v for k, v in args.noise.items() if v > 0}
        if not noise:
            raise CliError("--noise: every standard deviation is zero")
        try:
            check_names(list(noise), model, "--noise parameter")
        except ValueError as exc:
            raise CliError(str(exc)) from None
        mean = dict(zip(noise, parameter_values(kick, model, list(noise)), strict=True))
        sampler = NormalSampler.build(mean, noise, args.seed)
        names = list(sampler.names)
        size = args.samples
        mode = "monte-carlo"
        extra = {"mean": [mean[n] for n in names], "sigma": [noise[n] for n in names],
                 "seed": args.seed, "samples": size}
    if size > MAX_POINTS:
        raise CliError(f"the sweep has {size} points; at most {MAX_POINTS}")
    devices = _devices(args)
    index_range = None
    if args.shard is not None:
        i, n = args.shard
        if n > size:
            raise CliError(f"--shard {i}/{n}: the sweep has only {size} points")
        index_range = (i * size // n, (i + 1) * size // n)
        extra["shard"] = {"index": i, "count": n}
    integrator = None if args.step is None else RK4(step_s=args.step)
    progress, stop = _progress(args, "sweep")
    try:
        result = sweep(sampler, size, kick, scenario, model, tolerance_m=args.tolerance,
                       integrator=integrator, dtype=args.dtype, chunk_size=args.chunk,
                       devices=devices, index_range=index_range, progress=progress,
                       whole_flight=args.flight == "whole")
    except ValueError as exc:  # no step meets the tolerance
        raise CliError(str(exc)) from None
    finally:
        stop()
    if jax.process_index() != 0:
        return 0
    meta = _meta(mode, names, scenario, model, kick, result, args.tolerance, extra)
    arrays = sweep_arrays(result, meta, tuple(extra["shape"]) if mode == "grid" else None)
    mark = _mark(args, names, scenario, model, kick) if args.mark_solution else None
    if args.out:
        save(args.out, arrays)
    if args.csv:
        save_csv(args.csv, arrays)
    if args.plot:
        _plot(arrays, args.plot, mark)
    report = _report(arrays, result, mode)
    if mark is not None:
        report["solution"] = mark
    if args.json:
        print(json_text(report))
    else:
        _print_report(report, args)
    return 0


def _mark(args, names, scenario, model, kick):
    """Solve for ``--mark-solution`` over the two grid axes, the other parameters fixed: the
    least-effort clean goal on the target (nearest its point), as `kickopt solve` answers."""
    from .._evaluate import Noise
    from .._find import find_kick
    from .._integrate import RK4
    from .._outcome import Outcome
    from .._solve import SolveStatus, default_bounds
    from .._targets import resolve_target

    solvable = ("speed", "elevation", "azimuth", "sidespin", "topspin")
    if len(names) != 2 or not all(n in solvable for n in names):
        raise CliError("--mark-solution needs a 2-D grid over two of "
                       f"{', '.join(solvable)}")
    try:
        target = resolve_target(args.mark_solution, scenario, 0.05, args.side)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    answer = find_kick(scenario, target, model, RK4(), free=tuple(names), fixed=kick,
                       bounds=default_bounds(60.0, 1.0, 50.0), prefer="effort", noise=Noise())
    units = answer.kick.to_cli_units()
    keys = {"speed": "speed_mps", "elevation": "elevation_deg", "azimuth": "azimuth_deg",
            "sidespin": "sidespin_rps", "topspin": "topspin_rps"}
    return {"target": target.name, "found": answer.status == SolveStatus.SUCCESSFUL,
            "kick": {keys[n]: units[keys[n]] for n in names},
            "point": [units[keys[n]] for n in names],
            "outcome": Outcome(int(answer.verification.flight.outcome)).label}


def _plot(arrays, path, mark):
    from .._sweep_plot import plot_sweep

    meta = arrays["meta"]
    meta = json.loads(str(meta)) if not isinstance(meta, dict) else meta
    shown = dict(arrays, meta=meta)
    scenario = meta["scenario"]
    title = f"{scenario['name']} ({meta['model']['model']}): "
    if meta["mode"] == "grid":
        units = {"speed": "m/s", "elevation": "deg", "azimuth": "deg", "sidespin": "rev/s",
                 "topspin": "rev/s"}
        others = [f"{k.split('_')[0]} {v:g} {units[k.split('_')[0]]}"
                  for k, v in meta["kick"].items() if k.split("_")[0] not in meta["names"]]
        title += ", ".join(others)
    else:
        import numpy as np

        k = meta["kick"]
        goals = float(np.mean(np.asarray(arrays["outcome"]) == 0))
        noise = ", ".join(f"{n} {s:g}" for n, s in zip(meta["names"], meta["sigma"],
                                                       strict=True))
        title += (f"{k['speed_mps']:g} m/s, {k['elevation_deg']:g} deg, azimuth "
                  f"{k['azimuth_deg']:g} deg, sidespin {k['sidespin_rps']:g} rev/s; noise "
                  f"(1 sd) {noise}; {meta['samples']} samples, P(goal) {goals:.3f}")
    point = tuple(mark["point"]) if mark is not None and mark["found"] else None
    plot_sweep(shown, path, title=title, mark=point)


def _report(arrays, result, mode) -> dict:
    import numpy as np

    from .._sweep import OUTCOME_LABELS, monte_carlo_summary

    meta = arrays["meta"]
    meta = json.loads(str(meta)) if not isinstance(meta, dict) else meta
    outputs = {k: np.ravel(arrays[k]) for k in ("outcome", "crossing_x_m", "crossing_z_m")}
    n = int(outputs["outcome"].size)
    report = {"mode": mode, "points": n, "scenario": meta["scenario"]["name"],
              "model": meta["model"]["model"]}
    # Which flight decided: every outcome is the whole flight's (contacts included); the
    # contact-free flight decides exactly those that meet nothing before they are decided.
    again = float(np.mean(np.ravel(arrays["whole_flight"]))) if n else 0.0
    report["flight"] = {"outcomes": meta["flight"], "whole_flight_share": again,
                        "contact_free_share": 1.0 - again}
    if mode == "monte-carlo":
        report.update(monte_carlo_summary(outputs))
        report["kick"] = meta["kick"]
        report["noise"] = dict(zip(meta["names"], meta["sigma"], strict=True))
        report["seed"] = meta["seed"]
    else:
        codes = outputs["outcome"]
        report["axes"] = {name: {"lo": float(min(v)), "hi": float(max(v)), "n": len(v),
                                 "unit": unit}
                          for name, v, unit in zip(meta["names"], meta["axes"], meta["units"],
                                                   strict=True)}
        report["outcomes"] = {label: float(np.mean(codes == i))
                              for i, label in enumerate(OUTCOME_LABELS)}
        report["p_goal"] = report["outcomes"].get("goal", 0.0)
    if "shard" in meta:
        report["shard"] = {**meta["shard"], "start": result.start, "stop": result.stop}
    report["integrator"] = {"name": "rk4", "step_s": result.integrator.step_s,
                            "t_max_s": result.integrator.t_max_s,
                            "pilot_error_m": result.pilot_error_m,
                            "tolerance_m": meta["tolerance_m"],
                            "chosen": result.pilot_error_m is not None}
    report["dtype"] = result.dtype
    report["devices"] = result.devices
    report["processes"] = result.processes
    report["wall_time_s"] = result.wall_time_s
    report["kicks_per_s"] = result.kicks_per_s
    return report


def _print_report(report, args) -> None:
    integrator = report["integrator"]
    how = (f"chosen for --tolerance {integrator['tolerance_m']:g} m: largest error on the "
           f"pilot {integrator['pilot_error_m'] * 1e3:.3f} mm" if integrator["chosen"]
           else "given with --step")
    # One chunk: the rate is the whole run's (no chunk after the first to time alone).
    one_chunk = report["kicks_per_s"] == report["points"] / report["wall_time_s"]
    print(f"sweep {report['scenario']} ({report['model']}): {report['points']} kicks in "
          f"{report['wall_time_s']:.2f} s, step choice and compilation included "
          f"({report['kicks_per_s']:,.0f} kicks/s "
          f"{'overall' if one_chunk else 'once running'}; {report['devices']} "
          f"device(s), {report['processes']} process(es), {report['dtype']})")
    print(f"integrator  RK4, {integrator['step_s'] * 1e3:g} ms steps ({how})")
    if report["flight"]["outcomes"] == "whole":
        print(f"flight      outcomes of the whole flight (bounces, frame, net, wall): "
              f"{report['flight']['whole_flight_share'] * 100:.1f} % integrated whole, the "
              "rest decided by the contact-free flight before any contact")
    else:
        print("flight      outcomes of the contact-free flight (clean entries only; "
              "--flight whole for bounces, the frame, the net and the wall)")
    if report["mode"] == "monte-carlo":
        lo, hi = report["p_goal_ci95"]
        print(f"P(goal)     {report['p_goal']:.4f} (95 % interval {lo:.4f}-{hi:.4f}, "
              f"{report['samples']} samples)")
        crossing = report["crossing"]
        if "x" in crossing:
            print(f"crossing    {crossing['fraction'] * 100:.1f} % reach the line; x "
                  f"{crossing['x']['mean_m']:+.3f} ± {crossing['x']['std_m']:.3f} m, z "
                  f"{crossing['z']['mean_m']:.3f} ± {crossing['z']['std_m']:.3f} m (1 sd)")
    else:
        axes = ", ".join(f"{k} {a['lo']:g}..{a['hi']:g} ({a['n']})"
                         for k, a in report["axes"].items())
        print(f"grid        {axes}")
    shares = ", ".join(f"{k} {v * 100:.1f} %" for k, v in report["outcomes"].items() if v > 0)
    print(f"outcomes    {shares}")
    if "solution" in report:
        s = report["solution"]
        kick = ", ".join(f"{k} {v:.3f}" for k, v in s["kick"].items())
        print(f"solution    {s['target']}: {kick} ({s['outcome']})" if s["found"] else
              f"solution    no kick over these axes reaches {s['target']}")
    for flag in ("out", "csv", "plot"):
        if getattr(args, flag, None):
            print(f"{flag:<11} {getattr(args, flag)}")


def _run_merge(args) -> int:
    if not args.shards:
        raise CliError("merge: give the shard files, e.g. kickopt sweep merge a.npz b.npz "
                       "--out sweep.npz")
    if args.out is None:
        raise CliError("merge needs --out FILE.npz")
    check_output_path("--out", args.out, (".npz",))
    check_output_path("--csv", args.csv, (".csv",))
    check_output_path("--plot", args.plot, (".png",))
    for path in args.shards:
        if not os.path.isfile(path):
            raise CliError(f"merge: {quote(path)} is not a file")
    from .._sweep_file import merge, save, save_csv

    try:
        arrays = merge(args.shards)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    save(args.out, arrays)
    if args.csv:
        save_csv(args.csv, arrays)
    if args.plot:
        _plot(arrays, args.plot, None)
    meta = json.loads(str(arrays["meta"]))
    report = {"merged": len(args.shards), "points": int(meta["size"]), "out": args.out}
    if args.json:
        print(json_text(report))
    else:
        print(f"merged {len(args.shards)} shards ({meta['size']} points) into {args.out}")
    return 0


def _run_study(args) -> int:
    check_output_path("--out", args.out, (".json",))
    if args.grid or args.noise is not None:
        raise CliError("--study runs its own sweep: drop --grid and --noise")
    _start_runtime(args)
    from .._files import atomic_write_json
    from .._studies import penalty_window

    devices = _devices(args)
    progress, stop = _progress(args, "penalty window")
    try:
        study = penalty_window(tolerance_m=args.tolerance, side=args.side, devices=devices,
                               progress=progress)
    finally:
        stop()
    if args.out:
        atomic_write_json(args.out, study)
    if args.plot:
        from .._sweep_plot import plot_penalty_window

        plot_penalty_window(study, args.plot)
    if args.json:
        print(json_text(study))
        return 0
    band = study["band"]
    print(f"penalty window, {study['scenario']}: ball centre {band['low_m']:.2f}-"
          f"{band['high_m']:.2f} m high at the line, {abs(band['x_m']):.2f} m to the "
          f"{args.side} of the centre (azimuth {study['aim_azimuth_deg']:+.2f} deg)")
    rows = {r["speed_mps"]: r for r in study["windows"]["vacuum"]}
    aero = {r["speed_mps"]: r for r in study["windows"]["aero"]}

    def fmt(row):
        return "; ".join(f"{lo:.2f}-{hi:.2f}" for lo, hi in row["elevation_deg"]) or "none"

    print(f"{'speed m/s':>9}  {'no drag (vacuum), deg':<28}  drag (aero), deg")
    for speed in sorted(rows):
        if abs(speed * 2 - round(speed * 2)) < 1e-9 and round(speed * 2) % 4 == 0:
            print(f"{speed:>9g}  {fmt(rows[speed]):<28}  {fmt(aero[speed])}")
    seed = study["seed"]
    print(f"seed 001 claims {seed['elevations_deg'][0]} or {seed['elevations_deg'][1]} deg "
          f"for any speed >= {seed['min_speed_mps'] * 3.6:.2f} km/h "
          f"({seed['min_speed_mps']:.2f} m/s)")
    for flag in ("out", "plot"):
        if getattr(args, flag, None):
            print(f"{flag:<11} {getattr(args, flag)}")
    return 0
