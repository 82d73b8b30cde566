"""kickopt: simulate, solve and audit set-piece kicks, and drive the referee's wristband.

Degrees, m/s and rev/s at the command line; SI and radians inside.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence

EXIT_USAGE = 2


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump, exit 2
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _vector(text: str) -> tuple[float, ...]:
    parts = text.split(",")
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,Z in metres, got {text!r}")
    try:
        return tuple(_finite(p.strip()) for p in parts)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y or X,Y,Z with finite numbers in metres, got {text!r}"
        ) from None


def check_range(flag: str, value: float, lo: float, hi: float, *, open_lo=False, open_hi=False,
                unit: str = "") -> None:
    """Raise a one-line :class:`CliError` when ``value`` is outside ``lo..hi``."""
    below = value <= lo if open_lo else value < lo
    above = value >= hi if open_hi else value > hi
    if below or above:
        left, right = ("(" if open_lo else "["), (")" if open_hi else "]")
        raise CliError(f"{flag} {value:g} is outside the valid range {left}{lo:g}, {hi:g}{right}"
                       f"{' ' + unit if unit else ''}")


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """Flags shared by ``simulate`` and ``solve``: where, what ball, which model."""
    from ._scenario import SCENARIOS

    p.add_argument("--scenario", choices=SCENARIOS, default="corner", help="set piece")
    p.add_argument("--side", choices=("left", "right"), default="left", help="corner side")
    p.add_argument("--pitch-width", type=_finite, default=None, metavar="M",
                   help="pitch width for corners, m (football default 68)")
    p.add_argument("--from", dest="spot", type=_vector, default=None, metavar="X,Y[,Z]",
                   help="ball centre in the pitch frame, m (Z defaults to the ball radius)")
    p.add_argument("--preset", choices=("football", "futsal"), default=None,
                   help="ball and goal (default: futsal for futsal scenarios, else football)")
    p.add_argument("--wall-players", type=int, default=4, metavar="N",
                   help="free kick: players in the wall (0-10)")
    p.add_argument("--wall-height", type=_finite, default=None, metavar="M",
                   help="free kick: wall height, m (default 1.85)")
    p.add_argument("--model", choices=("aero", "seed-corner", "vacuum"), default="aero")
    p.add_argument("--integrator", choices=("rk4", "diffrax"), default="rk4")
    p.add_argument("--air-density", type=_finite, default=None, metavar="KG/M3",
                   help="air density (default 1.20)")
    p.add_argument("--wind", type=_vector, default=None, metavar="VX,VY[,VZ]",
                   help="wind velocity in the pitch frame, m/s")
    p.add_argument("--spin-decay", type=_finite, default=None, metavar="S",
                   help="spin e-folding time, s (default 8)")


def build_scenario(args: argparse.Namespace):
    """The scenario the flags describe (raises ValueError with a one-line message)."""
    from . import _scenario as sc
    from ._presets import get_preset

    preset_name = args.preset or ("futsal" if args.scenario.startswith("futsal") else "football")
    if args.scenario.startswith("futsal") and preset_name != "futsal":
        raise CliError(f"--scenario {args.scenario} needs --preset futsal")
    preset = get_preset(preset_name)
    if args.wall_height is not None:
        check_range("--wall-height", args.wall_height, 0.5, 3.0, unit="m")
    if args.scenario == "corner":
        scenario = sc.corner(preset, args.side, args.pitch_width)
        if args.spot is not None:
            scenario = sc.spot(preset, args.spot, name="corner")
        return scenario
    if args.scenario == "free-kick":
        position = args.spot if args.spot is not None else (0.0, -20.0)
        height = sc.WALL_HEIGHT_M if args.wall_height is None else args.wall_height
        return sc.free_kick(preset, position, args.wall_players, height)
    mark = {"penalty": preset.penalty_marks_m[0], "futsal-penalty": 6.0,
            "futsal-second-penalty": 10.0}[args.scenario]
    position = args.spot if args.spot is not None else (0.0, -mark)
    return sc.spot(preset, position, name=args.scenario)


def build_model(args: argparse.Namespace, scenario):
    """The model the flags describe, for the scenario's ball."""
    from ._models import SPIN_DECAY_TIME_S, Aero, SeedCorner, Vacuum
    from ._presets import AIR_DENSITY_KGPM3, get_preset

    if args.model == "vacuum":
        return Vacuum()
    if args.model == "seed-corner":
        return SeedCorner()
    density = AIR_DENSITY_KGPM3 if args.air_density is None else args.air_density
    check_range("--air-density", density, 0.5, 1.5, unit="kg/m^3")
    wind = (0.0, 0.0, 0.0) if args.wind is None else (tuple(args.wind) + (0.0,))[:3]
    check_range("--wind speed", math.hypot(*wind), 0.0, 30.0, unit="m/s")
    decay = SPIN_DECAY_TIME_S if args.spin_decay is None else args.spin_decay
    check_range("--spin-decay", decay, 0.1, 1000.0, unit="s")
    return Aero.for_ball(get_preset(scenario.preset).ball, air_density_kgpm3=density,
                         wind_mps=wind, spin_decay_s=decay)


def build_integrator(args: argparse.Namespace):
    """The integrator the flags describe."""
    from ._integrate import RK4

    if args.integrator == "diffrax":
        from ._diffrax import Diffrax

        return Diffrax()

    return RK4()


def _simulate_parser(sub) -> None:
    p = sub.add_parser("simulate", help="simulate one kick and judge it per Law 10",
                       description="Simulate one kick and judge it per Law 10.")
    add_scenario_arguments(p)
    p.add_argument("--speed", type=_finite, default=27.0, metavar="M/S", help="launch speed")
    p.add_argument("--elevation", type=_finite, default=20.0, metavar="DEG",
                   help="angle above the horizontal, (-90, 90)")
    p.add_argument("--azimuth", type=_finite, default=0.0, metavar="DEG",
                   help="from the line ball->goal centre, positive towards +x")
    p.add_argument("--sidespin", type=_finite, default=0.0, metavar="REV/S",
                   help="about the vertical; positive curls to the kicker's left")
    p.add_argument("--topspin", type=_finite, default=0.0, metavar="REV/S",
                   help="positive dips the ball, negative (backspin) floats it")
    p.add_argument("--riflespin", type=_finite, default=0.0, metavar="REV/S",
                   help="about the velocity (no Magnus force)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="save top and side views")


def check_kick_flags(args: argparse.Namespace) -> None:
    """Validate the kick flags of ``simulate`` (one-line errors)."""
    check_range("--speed", args.speed, 0.0, 60.0, open_lo=True, unit="m/s")
    check_range("--elevation", args.elevation, -90.0, 90.0, open_lo=True, open_hi=True,
                unit="deg")
    check_range("--azimuth", args.azimuth, -180.0, 180.0, unit="deg")
    for flag in ("sidespin", "topspin", "riflespin"):
        check_range(f"--{flag}", getattr(args, flag), -50.0, 50.0, unit="rev/s")


def check_plot_path(path: str | None) -> None:
    """Fail before any work when ``--plot`` cannot be written."""
    if path is None:
        return
    if not path.lower().endswith(".png"):
        raise CliError(f"--plot {path!r}: the file name must end in .png")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory) or not os.access(directory, os.W_OK):
        raise CliError(f"--plot {path!r}: directory {directory} does not exist or is not writable")


def run_simulate(args: argparse.Namespace) -> int:
    """``kickopt simulate``."""
    check_kick_flags(args)
    check_plot_path(args.plot)
    scenario = build_scenario(args)
    model = build_model(args, scenario)
    integrator = build_integrator(args)

    from ._flight import simulate
    from ._kick import Kick
    from ._report import flight_table, flight_to_dict

    kick = Kick.from_cli_units(args.speed, args.elevation, args.azimuth, args.sidespin,
                               args.topspin, args.riflespin)
    flight = simulate(kick, scenario, model, integrator, save_samples=args.plot is not None)
    report = flight_to_dict(flight, model=model.name, integrator=integrator.name)
    report["scenario"] = scenario.name
    report["preset"] = scenario.preset
    report["kick"] = {
        "speed_mps": args.speed, "elevation_deg": args.elevation, "azimuth_deg": args.azimuth,
        "sidespin_rps": args.sidespin, "topspin_rps": args.topspin,
        "riflespin_rps": args.riflespin,
        "from": [float(v) for v in scenario.ball_position_m],
    }
    if args.plot:
        from ._plot import plot_flight

        plot_flight(flight, scenario, args.plot,
                    title=f"{scenario.name}: {report['outcome']} ({model.name})")
    if args.json:
        print(json.dumps(report))
    else:
        print(f"{scenario.name} ({scenario.preset}): {args.speed:g} m/s "
              f"({args.speed * 3.6:.1f} km/h), elevation {args.elevation:g} deg, "
              f"azimuth {args.azimuth:g} deg, sidespin {args.sidespin:g} rev/s, "
              f"topspin {args.topspin:g} rev/s")
        print(flight_table(report))
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0


def make_parser() -> argparse.ArgumentParser:
    """The full ``kickopt`` argument parser."""
    parser = _Parser(prog="kickopt", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _simulate_parser(sub)
    from ._solve_cli import register as _register_solve

    _register_solve(sub)
    try:
        from device import _cli as band_cli
    except ImportError:  # the band commands are optional at runtime
        band_cli = None
    if band_cli is not None and hasattr(band_cli, "register"):
        band_cli.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``kickopt`` console script.

    Arguments:
        argv: arguments (default ``sys.argv[1:]``).

    Returns:
        Exit code: 0 ok, 2 bad input, 3 unreachable target, other non-zero for runtime errors.
    """
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "band":
            from device import _cli as band_cli

            return band_cli.run(args)
        from ._config import configure_jax

        configure_jax()
        if args.command == "simulate":
            return run_simulate(args)
        if args.command in ("solve", "reproduce"):
            from ._solve_cli import run as _run_solve

            return _run_solve(args)
        parser.error(f"unknown command {args.command!r}")
    except (CliError, ValueError) as exc:
        print(f"kickopt {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"kickopt {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


def console() -> None:
    """The ``kickopt`` console script: :func:`main`, then a prompt exit.

    Tearing down the interpreter with JAX and its compiled programs loaded takes a quarter
    of a second here, as long as the rest of a warm ``kickopt solve``. Every file the CLI
    writes is complete (atomic replace, fsynced logs) before :func:`main` returns, so the
    process flushes its output, waits for any background compile, and ends without it.
    """
    code = main()
    from . import _programs

    _programs.wait()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, OSError):  # e.g. `kickopt solve | head`: output was cut
            pass
    os._exit(code)


if __name__ == "__main__":
    console()
