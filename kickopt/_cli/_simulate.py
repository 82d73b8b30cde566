"""``kickopt simulate``: one kick, judged per Law 10."""

from __future__ import annotations

import argparse

from ._args import (
    add_scenario_arguments,
    build_integrator,
    build_model,
    build_scenario,
    check_output_path,
    check_range,
    finite,
    json_text,
)


def register(sub) -> None:
    """Add ``simulate`` to the ``kickopt`` sub-command parsers."""
    p = sub.add_parser("simulate", help="simulate one kick and judge it per Law 10",
                       description="Simulate one kick and judge it per Law 10.")
    add_scenario_arguments(p)
    p.add_argument("--speed", type=finite, default=27.0, metavar="M/S",
                   help="launch speed, 0-60 m/s (0: a placed or dropped ball)")
    p.add_argument("--elevation", type=finite, default=20.0, metavar="DEG",
                   help="angle above the horizontal, [-90, 90) deg (negative: into the "
                        "ground)")
    p.add_argument("--azimuth", type=finite, default=0.0, metavar="DEG",
                   help="from the line ball->goal centre, positive towards +x, -180 to 180 deg")
    p.add_argument("--sidespin", type=finite, default=0.0, metavar="REV/S",
                   help="about the vertical; positive curls to the kicker's left, -50 to 50")
    p.add_argument("--topspin", type=finite, default=0.0, metavar="REV/S",
                   help="positive dips the ball, negative (backspin) floats it, -50 to 50")
    p.add_argument("--riflespin", type=finite, default=0.0, metavar="REV/S",
                   help="about the velocity (no Magnus force), -50 to 50")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="save top and side views")
    p.set_defaults(run=run)


def check_kick_flags(args: argparse.Namespace) -> None:
    """Validate the kick flags (one-line errors)."""
    check_range("--speed", args.speed, 0.0, 60.0, unit="m/s")
    check_range("--elevation", args.elevation, -90.0, 90.0, open_hi=True, unit="deg")
    check_range("--azimuth", args.azimuth, -180.0, 180.0, unit="deg")
    for flag in ("sidespin", "topspin", "riflespin"):
        check_range(f"--{flag}", getattr(args, flag), -50.0, 50.0, unit="rev/s")


def run(args: argparse.Namespace) -> int:
    """``kickopt simulate``."""
    check_kick_flags(args)
    check_output_path("--plot", args.plot, (".png",))
    scenario = build_scenario(args)
    model = build_model(args, scenario)
    integrator = build_integrator(args)

    from .._flight import simulate
    from .._kick import Kick
    from .._report import flight_table, flight_to_dict

    kick = Kick.from_cli_units(args.speed, args.elevation, args.azimuth, args.sidespin,
                               args.topspin, args.riflespin)
    flight = simulate(kick, scenario, model, integrator, save_samples=args.plot is not None)
    report = flight_to_dict(flight, model=model.name, integrator=integrator.name,
                            ball_radius_m=float(scenario.ball_radius_m),
                            line_width_m=float(scenario.line_width_m))
    report["scenario"] = scenario.name
    report["preset"] = scenario.preset
    report["surface"] = scenario.surface.name
    report["frame_shape"] = scenario.frame.shape
    report["kick"] = {
        "speed_mps": args.speed, "elevation_deg": args.elevation, "azimuth_deg": args.azimuth,
        "sidespin_rps": args.sidespin, "topspin_rps": args.topspin,
        "riflespin_rps": args.riflespin,
        "from": [float(v) for v in scenario.ball_position_m],
    }
    title = (f"{scenario.name}: {args.speed:g} m/s, {args.elevation:g} deg, azimuth "
             f"{args.azimuth:g} deg, sidespin {args.sidespin:g} rev/s -> {report['outcome']}"
             f" ({model.name})")
    if args.plot:
        from .._plot import plot_flight

        plot_flight(flight, scenario, args.plot, title=title)
    if args.json:
        print(json_text(report))
    else:
        print(f"{scenario.name} ({scenario.preset}): {args.speed:g} m/s "
              f"({args.speed * 3.6:.1f} km/h), elevation {args.elevation:g} deg, "
              f"azimuth {args.azimuth:g} deg, sidespin {args.sidespin:g} rev/s, "
              f"topspin {args.topspin:g} rev/s")
        print(flight_table(report))
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0
