"""``kickopt sensitivity``: which parameter matters most, and how precise must the kick be."""

from __future__ import annotations

import argparse
import math
import sys

from ._args import (
    EXIT_NOT_A_GOAL,
    CliError,
    add_scenario_arguments,
    build_integrator,
    build_model,
    build_scenario,
    check_range,
    finite,
    json_text,
    quote,
)
from ._sweep import KICK_FLAGS, PARAMETER_NAMES, noise_spec

SOLVE_PARAMETERS = ("speed", "elevation", "azimuth", "sidespin", "topspin")
PENALTIES = ("penalty", "futsal-penalty", "futsal-second-penalty")
# Each output's unit in the table, with the factor from SI.
OUTPUT_UNITS = {"crossing_x_m": ("cm", 100.0), "crossing_z_m": ("cm", 100.0),
                "flight_time_s": ("ms", 1000.0), "margin_m": ("cm", 100.0)}


def register(sub) -> None:
    """Add ``sensitivity`` to the ``kickopt`` sub-command parsers."""
    p = sub.add_parser(
        "sensitivity", help="Jacobian of the crossing, ranking and tolerances of a kick",
        description="For one kick (the same flags as simulate, or --solve TARGET), the "
                    "Jacobian of the goal-line crossing point, the time to the line and the "
                    "margin with respect to every kick and model parameter (jax.jacfwd), "
                    "ranked by effect under --noise, and how far each parameter alone may "
                    "move before the outcome changes (a root solve on the outcome).")
    add_scenario_arguments(p)
    for name, default, metavar, text in KICK_FLAGS:
        p.add_argument(f"--{name}", type=finite, default=None, metavar=metavar,
                       help=f"{text} (default {default:g}; with --solve: fixes it)")
    p.add_argument("--solve", default=None, metavar="TARGET",
                   help="solve for TARGET first (as kickopt solve --target), then analyse the "
                        "solved kick")
    p.add_argument("--free", default=None, metavar="LIST",
                   help=f"with --solve: searched parameters from {','.join(SOLVE_PARAMETERS)}")
    p.add_argument("--parameters", default=None, metavar="LIST",
                   help=f"parameters to analyse (default all: {','.join(PARAMETER_NAMES)}; "
                        "the kick's only for a non-aero model)")
    p.add_argument("--noise", type=noise_spec, default=None, metavar="NAME=SIGMA,...",
                   help="the scale that ranks the parameters (default speed=1, elevation=1, "
                        "azimuth=1 deg, spin=1 rev/s, cd_scale=0.05, cl_scale=0.1, "
                        "air_density=0.03, wind 1 m/s, drag_crisis_speed=1, spin_decay=2)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def _kick_values(args) -> dict[str, float]:
    values = {name: (default if getattr(args, name) is None else getattr(args, name))
              for name, default, _, _ in KICK_FLAGS}
    for name, lo, hi, unit in (("speed", 0.0, 60.0, "m/s"), ("elevation", -90.0, 90.0, "deg"),
                               ("azimuth", -180.0, 180.0, "deg"),
                               ("sidespin", -50.0, 50.0, "rev/s"),
                               ("topspin", -50.0, 50.0, "rev/s")):
        check_range(f"--{name}", values[name], lo, hi, unit=unit)
    return values


def _solve(args, scenario, model, values):
    """The kick ``--solve`` asks for (exit 3 when no kick reaches the target)."""

    from .._evaluate import Noise
    from .._find import find_kick
    from .._integrate import RK4
    from .._kick import Kick
    from .._solve import SolveStatus, default_bounds
    from .._targets import resolve_target

    given = {n for n in SOLVE_PARAMETERS if getattr(args, n) is not None}
    if args.free is not None:
        free = tuple(s.strip() for s in args.free.split(",") if s.strip())
        if not free or any(n not in SOLVE_PARAMETERS for n in free):
            raise CliError(f"--free {quote(args.free)}: choose from {','.join(SOLVE_PARAMETERS)}")
    elif args.scenario in PENALTIES:
        free = tuple(n for n in ("elevation", "azimuth") if n not in given)
    else:
        free = tuple(n for n in ("speed", "elevation", "azimuth", "sidespin") if n not in given)
    if not free:
        raise CliError("--solve: nothing to search: every parameter is fixed (use --free)")
    try:
        target = resolve_target(args.solve, scenario, 0.05, args.side)
    except ValueError as exc:
        # The target's own message names kickopt solve's flag.
        raise CliError(str(exc).replace("--target", "--solve", 1)) from None
    fixed = Kick.from_cli_units(values["speed"], values["elevation"], values["azimuth"],
                                values["sidespin"], values["topspin"])
    # As `kickopt solve --target` would answer (a region: the most likely goal in it; a point:
    # the least-effort kick onto it), verified.
    answer = find_kick(scenario, target, model, RK4(), free=free, fixed=fixed,
                       bounds=default_bounds(), prefer="robust" if target.is_region else "effort",
                       noise=Noise())
    if answer.status != SolveStatus.SUCCESSFUL:
        print(f"kickopt sensitivity: no clean goal found for --solve {args.solve} "
              f"({answer.status.message}, solving for {', '.join(free)}); "
              f"kickopt solve --target {args.solve} says why", file=sys.stderr)
        return None
    return answer.kick


def run(args: argparse.Namespace) -> int:
    """``kickopt sensitivity``."""
    values = _kick_values(args)
    if args.free is not None and args.solve is None:
        raise CliError("--free goes with --solve")
    scenario = build_scenario(args)
    model = build_model(args, scenario)
    integrator = build_integrator(args)
    if args.integrator == "diffrax":  # jacfwd through diffeqsolve needs forward mode
        import dataclasses

        import diffrax

        integrator = dataclasses.replace(integrator, adjoint=diffrax.ForwardMode())

    from .._kick import Kick
    from .._parameters import PARAMETERS, check_names
    from .._sensitivity import default_parameters, sensitivity, to_dict

    if args.parameters is not None:
        names = tuple(s.strip() for s in args.parameters.split(",") if s.strip())
    else:
        names = default_parameters(model)
    try:
        check_names(names, model, "--parameters name")
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if not names:
        raise CliError("--parameters: give at least one")
    if args.solve is not None:
        kick = _solve(args, scenario, model, values)
        if kick is None:
            return EXIT_NOT_A_GOAL
    else:
        kick = Kick.from_cli_units(values["speed"], values["elevation"], values["azimuth"],
                                   values["sidespin"], values["topspin"])
    result = sensitivity(kick, scenario, model, integrator, names, args.noise)
    report = to_dict(result)
    report["scenario"] = scenario.name
    report["model"] = model.name
    report["integrator"] = integrator.name
    if args.solve is not None:
        report["solved_for"] = args.solve
    if args.json:
        print(json_text(report))
        return 0
    _print_table(report, result, scenario, PARAMETERS)
    return 0


def _print_table(report, result, scenario, parameters) -> None:
    import numpy as np

    out = report["outputs"]
    kick = {k: report["parameters"].get(k) for k in ("speed_mps", "elevation_deg",
                                                       "azimuth_deg", "sidespin_rps",
                                                       "topspin_rps")}
    where = ", ".join(f"{float(v):.2f}" for v in np.asarray(scenario.ball_position_m))
    print(f"{scenario.name} ({scenario.preset}) from ({where}) m: "
          + ", ".join(f"{k.rsplit('_', 1)[0]} {v:g}" for k, v in kick.items() if v is not None)
          + f" -> {report['outcome'].upper()}")
    if out["crossing_x_m"] is not None:
        print(f"crossing x {out['crossing_x_m']:+.3f} m, z {out['crossing_z_m']:.3f} m at "
              f"t = {out['flight_time_s']:.3f} s; margin {out['margin_m']:+.3f} m inside the "
              "clean-entry opening")
    else:
        print(f"never reaches the goal line (ends {-out['margin_m']:.2f} m short)")
    head = ("parameter", "value", "d crossing x", "d crossing z", "d time", "d margin",
            "noise", "shift", "tolerance -", "tolerance +")
    rows = []
    for j in result.rank:
        name = result.names[j]
        p = parameters[name]
        cells = [name, f"{result.values[j]:.4g} {p.unit}".strip()]
        for i, o in enumerate(("crossing_x_m", "crossing_z_m", "flight_time_s", "margin_m")):
            unit, factor = OUTPUT_UNITS[o]
            value = result.jacobian[i, j] * p.step * factor
            cells.append(f"{value:+.3g} {unit}" if math.isfinite(value) else "-")
        cells.append(f"{result.noise[j]:g} {p.unit}".strip())
        shift = result.effect_m[j] if math.isfinite(result.effect_m[j]) else \
            result.margin_effect_m[j]
        cells.append(f"{shift * 100:.2g} cm")
        tol = result.tolerances[name]
        for side in ("minus", "plus"):
            if tol[side] is None:
                cells.append(f"> {tol['span']:g}")
            else:
                cells.append(f"{tol[side]:.3g} ({tol[side + '_outcome']})")
        rows.append(cells)
    widths = [max(len(h), *(len(r[k]) for r in rows)) for k, h in enumerate(head)]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    print("d columns: the change per 1 m/s, deg, rev/s, s or 1 m/s of wind, per 0.01 of a "
          "scale factor or kg/m^3; shift: the crossing point's movement in the goal plane "
          "under the noise (1 sd); tolerance: how far the parameter alone may move, down and "
          "up, before the outcome changes (and to what)")
