"""``kickopt solve``: the inverse problem at the command line."""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from ._args import (
    EXIT_NOT_A_GOAL,
    CliError,
    add_scenario_arguments,
    build_integrator,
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

EXIT_UNREACHABLE = EXIT_NOT_A_GOAL
# Monte Carlo kicks behind the least-effort kick's P(goal) in a robust answer's trade-off.
TRADE_SAMPLES = 2048
# kickopt._solve.PARAMETERS, spelled out so that building the parser imports no JAX.
PARAMETERS = ("speed", "elevation", "azimuth", "sidespin", "topspin")
PENALTIES = ("penalty", "futsal-penalty", "futsal-second-penalty")


def _noise(text: str) -> dict[str, float]:
    out = {}
    for item in text.split(","):
        key, _, value = item.partition("=")
        key = key.strip()
        if key not in ("speed", "elevation", "azimuth", "spin") or not value:
            raise argparse.ArgumentTypeError(
                f"--noise {quote(text)}: use speed=S,elevation=S,azimuth=S,spin=S")
        out[key] = finite(value)
        if out[key] < 0:
            raise argparse.ArgumentTypeError(f"--noise {key}: must be >= 0")
    return out


def register(sub) -> None:
    """Add ``solve`` to the ``kickopt`` sub-command parsers."""
    p = sub.add_parser("solve", help="find the kick that puts the ball on a target",
                       description="Find the kick whose goal-line crossing is the target.")
    add_scenario_arguments(p)
    p.add_argument("--target", default="top-corner",
                   help="a named region or a point. Regions: the corners (top-corner: the far "
                        "top corner; near-top-corner, top-left, top-right, bottom-left, "
                        "bottom-right) and centre are the part of the clean-entry opening "
                        "within 0.75 m in x and z of a point one ball radius plus --clearance "
                        "inside the frame; band is seed 001's 1.70-1.85 m band (ball centre) "
                        "beside the post on --side; goal is the whole clean-entry opening. "
                        "X,Z in metres is a point, hit within 1 mm")
    for name, unit in (("speed", "M/S"), ("elevation", "DEG"), ("azimuth", "DEG"),
                       ("sidespin", "REV/S"), ("topspin", "REV/S")):
        p.add_argument(f"--{name}", type=finite, default=None, metavar=unit,
                       help=f"fix the {name} (else searched when free)")
    p.add_argument("--free", default=None, metavar="LIST",
                   help=f"searched parameters, comma-separated from {','.join(PARAMETERS)} "
                        "(default: elevation,azimuth for the penalties, at 20 m/s unless "
                        "--speed is given; speed,elevation,azimuth,sidespin otherwise; a value "
                        "flag fixes its parameter)")
    p.add_argument("--max-speed", type=finite, default=40.0, metavar="M/S",
                   help="fastest kick searched, 1-60 m/s")
    p.add_argument("--min-speed", type=finite, default=5.0, metavar="M/S",
                   help="slowest kick searched, m/s")
    p.add_argument("--max-spin", type=finite, default=15.0, metavar="REV/S",
                   help="bound on |sidespin| and |topspin|, rev/s")
    p.add_argument("--prefer", choices=("effort", "robust"), default=None,
                   help="robust: the kick most likely to score under --noise (its aim free "
                        "inside a region); effort: the clean goal nearest the region's exact "
                        "point (a point: the point itself) with the least speed and spin "
                        "(default: robust for a region, effort for a point)")
    p.add_argument("--noise", type=_noise, default={}, metavar="K=S,...",
                   help="execution noise, one standard deviation each: speed (m/s), elevation,"
                        " azimuth (deg), spin (rev/s) (default speed=1,elevation=1,azimuth=1,"
                        "spin=1)")
    p.add_argument("--clearance", type=finite, default=0.05, metavar="M",
                   help="inset of named corners and the gap over a wall, m")
    p.add_argument("--starts", type=integer, default=8, help="multi-start batch size, 1-64")
    p.add_argument("--seed", type=seed, default=0, help="Monte Carlo seed")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="save top and side views and the goal mouth")

    p.set_defaults(run=run)


def _free_and_fixed(args):
    defaults = {"speed": 20.0 if args.scenario in PENALTIES else 25.0, "elevation": 20.0,
                "azimuth": 0.0, "sidespin": 0.0, "topspin": 0.0}
    given = {n: getattr(args, n) for n in PARAMETERS if getattr(args, n) is not None}
    if args.free is not None:
        free = tuple(s.strip() for s in args.free.split(",") if s.strip())
        bad = [n for n in free if n not in PARAMETERS]
        if bad or not free:
            raise CliError(f"--free {args.free!r}: choose from {','.join(PARAMETERS)}")
        both = [n for n in free if n in given]
        if both:
            raise CliError(f"--{both[0]} fixes a parameter that --free also lists")
    elif args.scenario in PENALTIES:
        free = tuple(n for n in ("elevation", "azimuth") if n not in given)
    else:
        free = tuple(n for n in ("speed", "elevation", "azimuth", "sidespin") if n not in given)
    if not free:
        raise CliError("nothing to search: every parameter is fixed (use --free)")
    values = {**defaults, **given}
    return free, values


def run(args: argparse.Namespace) -> int:
    """``kickopt solve``."""
    check_output_path("--plot", args.plot, (".png",))
    check_range("--max-speed", args.max_speed, 1.0, 60.0, unit="m/s")
    check_range("--min-speed", args.min_speed, 0.5, args.max_speed, open_hi=True, unit="m/s")
    check_range("--max-spin", args.max_spin, 0.0, 50.0, open_lo=True, unit="rev/s")
    check_range("--clearance", args.clearance, 0.0, 1.0, unit="m")
    check_range("--starts", args.starts, 1, 64)
    free, values = _free_and_fixed(args)
    for name, lo, hi, unit in (("speed", 0.0, 60.0, "m/s"), ("elevation", -90.0, 90.0, "deg"),
                               ("azimuth", -180.0, 180.0, "deg"),
                               ("sidespin", -50.0, 50.0, "rev/s"),
                               ("topspin", -50.0, 50.0, "rev/s")):
        if getattr(args, name) is not None:
            check_range(f"--{name}", getattr(args, name), lo, hi, open_lo=name == "speed",
                        unit=unit)
    scenario = build_scenario(args)
    model = build_model(args, scenario)
    integrator = build_integrator(args)

    from .._evaluate import Noise
    from .._find import find_kick, prefetch_find
    from .._kick import Kick
    from .._solve import default_bounds
    from .._targets import resolve_target

    try:
        target = resolve_target(args.target, scenario, args.clearance, args.side)
    except ValueError as exc:  # an unknown name or a malformed X,Z
        raise CliError(str(exc)) from None
    prefer = args.prefer or ("robust" if target.is_region else "effort")
    n = args.noise
    noise = Noise(n.get("speed", 1.0), math.radians(n.get("elevation", 1.0)),
                  math.radians(n.get("azimuth", 1.0)), 2 * math.pi * n.get("spin", 1.0))
    fixed = Kick.from_cli_units(values["speed"], values["elevation"], values["azimuth"],
                                values["sidespin"], values["topspin"])
    bounds = default_bounds(args.max_speed, args.min_speed, args.max_spin)
    wall = args.clearance if scenario.wall is not None else 0.0
    kw = dict(free=free, fixed=fixed, bounds=bounds, prefer=prefer, noise=noise,
              clearance_m=args.clearance, num_starts=args.starts, seed=args.seed,
              save_samples=args.plot is not None)
    start = time.perf_counter()
    # Cold start: each program is traced and starts compiling while the next is traced.
    prefetch_find(scenario, target, model, integrator, **kw)
    answer = find_kick(scenario, target, model, integrator, **kw)
    report = _report(answer, scenario, model, integrator, noise, free, wall, args)
    report["wall_time_s"] = time.perf_counter() - start
    if args.plot:
        from .._solve_plot import plot_solution

        plot_solution(answer.verification.flight, scenario, target, args.plot,
                      title=_title(scenario, target, answer, model))
    if args.json:
        print(json_text(report))
    if report["status"] != "successful":
        print(f"kickopt solve: {report['reason']}", file=sys.stderr)
        return EXIT_NOT_A_GOAL
    if not args.json:
        print(_table(report, scenario, target, noise))
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0


def _title(scenario, target, answer, model) -> str:
    units = answer.kick.to_cli_units()
    outcome = _outcome_label(answer.verification.flight)
    return (f"{scenario.name} -> {target.name}: {units['speed_mps']:.1f} m/s, "
            f"{units['elevation_deg']:.1f} deg, azimuth {units['azimuth_deg']:+.1f} deg, "
            f"sidespin {units['sidespin_rps']:+.1f} rev/s -> {outcome} ({model.name})")


def _outcome_label(flight) -> str:
    from .._outcome import Outcome

    return Outcome(int(flight.outcome)).label


def _kick_units(kick) -> dict:
    units = kick.to_cli_units()
    return {k: units[k] for k in ("speed_mps", "elevation_deg", "azimuth_deg", "sidespin_rps",
                                  "topspin_rps")}


def _report(answer, scenario, model, integrator, noise, free, wall, args) -> dict:
    """The ``--json`` object (and what the table shows)."""
    from .._evaluate import goal_fractions, tolerances
    from .._solve import SolveStatus
    from .._targets import DESCRIPTIONS

    target, checked = answer.target, answer.verification
    flight = checked.planned  # where it was aimed; the outcome is the whole flight's
    crossing = answer.crossing_xz_m
    ok = answer.status == SolveStatus.SUCCESSFUL
    report = {
        "status": answer.status.name.lower(),
        "kick": _kick_units(answer.kick),
        "prefer": answer.prefer,
        "target": {"name": target.name, "kind": "region" if target.is_region else "point",
                   "x": target.x_m, "z": target.z_m,
                   "region": None if target.region is None else dict(
                       zip(("x_lo", "x_hi", "z_lo", "z_hi"), target.region, strict=True)),
                   "description": DESCRIPTIONS.get(target.name, "a point: hit within 1 mm")},
        "crossing": None if crossing is None else {
            "x": crossing[0], "z": crossing[1], "t": float(flight.crossing_t_s)},
        "distance_m": answer.distance_m if crossing is not None else None,
        "outcome": _outcome_label(checked.flight),
        "entry_margin_m": _finite_or_none(checked.entry_margin_m),
        "wall_clearance_m": (_finite_or_none(flight.wall_clearance_m)
                             if scenario.wall is not None else None),
        "speed_at_goal_line_mps": _finite_or_none(flight.speed_at_crossing_mps),
        "limit": answer.limit,
        "nearest": (None if answer.nearest_xz_m is None else
                    {"x": answer.nearest_xz_m[0], "z": answer.nearest_xz_m[1],
                     "flag": _flag(answer.nearest_xz_m)}),
        "free": list(free),
        "iterations": None if answer.search is None else int(answer.search.iterations),
        "model": model.name,
        "integrator": integrator.name,
        "scenario": scenario.name,
        "notes": list(target.notes),
    }
    if model.name == "seed-corner":
        report["notes"].append("seed-corner ignores spin: its spin axis is fixed by gamma = 83 "
                               "deg; its K implies a ball radius of 0.22 m")
    if not ok:
        report["reason"] = _reason(answer, scenario, wall, args, free)
        return report
    region = target.region
    p, p_in = goal_fractions(answer.kick, scenario, model, noise, region=region,
                             seed=args.seed + 1, clearance_m=wall)
    report["p_goal"] = p
    report["p_goal_in_region"] = p_in if region is not None else None
    report["tolerances"] = tolerances(answer.kick, scenario, model, free, clearance_m=wall)
    if answer.prefer == "robust" and answer.effort_kick is not None:
        easy = _kick_units(answer.effort_kick)
        # One evaluation chunk (2048 kicks, +-0.01) is enough to show what robustness buys.
        p_easy, _ = goal_fractions(answer.effort_kick, scenario, model, noise, region=region,
                                   num_samples=TRADE_SAMPLES, seed=args.seed + 1,
                                   clearance_m=wall)
        report["trade"] = {
            "against": "the least-effort clean goal nearest the exact point",
            "kick": easy, "p_goal": p_easy, "p_goal_samples": TRADE_SAMPLES,
            "change": {k: report["kick"][k] - easy[k] for k in easy},
        }
    return report


def _finite_or_none(value):
    value = float(value)
    return value if math.isfinite(value) else None


def _flag(point) -> str:
    return f"--target={point[0]:.2f},{point[1]:.2f}"


def _reason(answer, scenario, wall, args, free) -> str:
    """One line: why no clean goal was found (exit code 3)."""
    from .._solve import SolveStatus

    target, status = answer.target, answer.status
    over = (f" over a {float(scenario.wall.height_m):.2f} m wall with {wall:g} m clearance"
            if scenario.wall is not None else "")
    kind = scenario.name.split("-")[0] if scenario.name.startswith("corner") else scenario.name
    where = (f"{target.name} ({target.x_m:+.3f}, {target.z_m:.3f}) m" if not target.is_region
             else target.name)
    near = ""
    if answer.nearest_xz_m is not None and not target.is_region:
        d = target.distance_m(*answer.nearest_xz_m)
        near = f"; the nearest clean goal is {d:.2f} m away: {_flag(answer.nearest_xz_m)}"
    explain = answer.explanation
    if status == SolveStatus.OUTSIDE_REGION:
        x, z = answer.crossing_xz_m
        return (f"the clean goal nearest {target.name}'s exact point ({target.x_m:+.2f}, "
                f"{target.z_m:.2f}) m is ({x:+.2f}, {z:.2f}) m, {answer.distance_m:.2f} m away "
                f"and outside the region ({answer.limit}); try --target={x:.2f},{z:.2f} or "
                f"--target goal")
    if status == SolveStatus.NOT_CLEAN and explain is not None:
        hint = ("try --target centre or --scenario free-kick" if kind == "corner" else
                "move the target inside the frame")
        return (f"no kick up to {args.max_speed:g} m/s puts a {kind} into {where} as a clean "
                f"goal{over}: it arrives at {explain.arrival_angle_deg():.0f} deg to the goal "
                f"line and clips {explain.nearest_part(scenario)}; {hint}{near}")
    if status == SolveStatus.NOT_A_GOAL:
        outcome = _outcome_label(answer.verification.flight)
        return f"the kick that reaches {where}{over} is {outcome.upper()}, not a goal{near}"
    hint = ("raise --max-speed or --max-spin, or move the target" if "topspin" in free
            else "raise --max-speed or --max-spin, or free topspin")
    if status == SolveStatus.WALL:
        return f"no kick up to {args.max_speed:g} m/s reaches {where}{over}; {hint}{near}"
    flight = (explain or answer.verification).planned
    if bool(flight.crossed):
        x, _, z = (float(v) for v in np.asarray(flight.crossing_position_m))
        best = f"best miss {target.distance_m(x, z):.3f} m"
    else:
        best = "the best kick does not reach the line"
    return f"no kick up to {args.max_speed:g} m/s reaches {where}{over}: {best}; {hint}{near}"


def _window(t) -> str:
    if not t["scores"]:
        return "none: the kick itself does not score"

    def side(name, sign):
        if t[f"{name}_below_resolution"]:
            return f"{sign}(<{t['resolution']:.3f})"
        value = f"{t[name]:+.2f}"
        return f"beyond {value}" if t[f"{name}_open"] else value  # scores to the scan's end

    return f"{side('minus', '-')} / {side('plus', '+')} {t['unit']}"


def _table(report, scenario, target, noise) -> str:
    kick = report["kick"]
    speed = kick["speed_mps"]
    c = report["crossing"]
    sigma = (f"speed {noise.speed_mps:g} m/s, elevation {math.degrees(noise.elevation_rad):g} "
             f"deg, azimuth {math.degrees(noise.azimuth_rad):g} deg, spin "
             f"{noise.spin_radps / (2 * math.pi):g} rev/s")
    if target.is_region:
        x_lo, x_hi, z_lo, z_hi = target.region
        aim = (f"{target.name}, region x {x_lo:+.2f}..{x_hi:+.2f} m, z {z_lo:.2f}..{z_hi:.2f} m"
               f" (exact point {target.x_m:+.3f}, {target.z_m:.3f})")
        away = f"{report['distance_m']:.3f} m from the exact point"
        if report["limit"]:
            away += f" (held off by {report['limit']})"
    else:
        aim = f"the point x {target.x_m:+.3f} m, z {target.z_m:.3f} m"
        away = f"{report['distance_m'] * 1e3:.4f} mm"
    rows = [
        ("kick", f"{speed:.2f} m/s ({speed * 3.6:.1f} km/h), elevation "
                 f"{kick['elevation_deg']:.2f} deg, azimuth {kick['azimuth_deg']:+.2f} deg"),
        ("spin", f"sidespin {kick['sidespin_rps']:+.2f} rev/s, topspin "
                 f"{kick['topspin_rps']:+.2f} rev/s"),
        ("target", aim),
        ("crossing", f"x {c['x']:+.4f} m, z {c['z']:.4f} m at t = {c['t']:.3f} s"),
        ("miss" if not target.is_region else "distance", away),
        ("outcome", report["outcome"].upper()),
        ("frame clearance", f"{report['entry_margin_m']:+.3f} m while entering"),
    ]
    if report["wall_clearance_m"] is not None:
        rows.append(("wall clearance", f"{report['wall_clearance_m']:+.3f} m"))
    rows.append(("speed at goal line", f"{report['speed_at_goal_line_mps']:.2f} m/s"))
    prob = f"{report['p_goal']:.3f} (Monte Carlo, 10^4 kicks; noise {sigma})"
    rows.append(("P(goal)", prob))
    if report["p_goal_in_region"] is not None:
        rows.append(("P(goal in region)", f"{report['p_goal_in_region']:.3f}"))
    trade = report.get("trade")
    if trade:
        ch = trade["change"]
        rows.append(("trade", f"vs the least-effort kick ({trade['kick']['speed_mps']:.1f} m/s,"
                              f" sidespin {trade['kick']['sidespin_rps']:+.1f} rev/s, P(goal) "
                              f"{trade['p_goal']:.2f}): speed {ch['speed_mps']:+.1f} m/s, "
                              f"sidespin {ch['sidespin_rps']:+.1f} rev/s, elevation "
                              f"{ch['elevation_deg']:+.1f} deg, azimuth "
                              f"{ch['azimuth_deg']:+.1f} deg"))
    for name, t in report["tolerances"].items():
        rows.append((f"tolerance {name}", _window(t)))
    rows += [("prefer", report["prefer"]), ("free", ", ".join(report["free"]))]
    if report["iterations"] is not None:
        rows.append(("iterations", str(report["iterations"])))
    rows += [
             ("wall time", f"{report['wall_time_s']:.3f} s (search, verification, scoring)"),
             ("model, integrator", f"{report['model']}, {report['integrator']}")]
    width = max(len(k) for k, _ in rows)
    lines = [f"{scenario.name} ({scenario.preset}) from "
             f"({', '.join(f'{float(v):.2f}' for v in np.asarray(scenario.ball_position_m))}) m"]
    lines += [f"{k:<{width}}  {v}" for k, v in rows]
    lines += [f"note: {note}" for note in report["notes"]]
    return "\n".join(lines)
