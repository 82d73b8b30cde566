"""What every ``kickopt`` command shares: exit codes, the parser, value types, range checks,
output-path checks and the scenario, model and integrator flags.

Degrees, m/s and rev/s at the command line; SI and radians inside.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import tempfile

EXIT_OK = 0
EXIT_INTERNAL = 1  # a bug or an unexpected runtime failure, never the user's input
EXIT_USAGE = 2  # bad input: one line naming the flag and its valid range
EXIT_NOT_A_GOAL = 3  # the command ran, and the answer is "no goal" (solve: no clean goal)

# At most this much of a value the user gave is quoted back in an error message.
QUOTE_CHARS = 80


def json_text(obj) -> str:
    """``obj`` as strict JSON: NaN and infinities (an undetermined sigma, a missing value)
    become ``null``, which every JSON parser reads (``json.dumps`` writes ``Infinity``,
    which strict parsers such as ``jq`` and JavaScript's reject)."""

    def clean(value):
        if isinstance(value, float):
            return value if math.isfinite(value) else None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v) for v in value]
        return value

    return json.dumps(clean(obj), allow_nan=False)


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def quote(text: object) -> str:
    """``repr`` of a user's value, cut to :data:`QUOTE_CHARS` characters."""
    text = str(text)
    if len(text) > QUOTE_CHARS:
        text = text[: QUOTE_CHARS - 3] + "..."
    return repr(text)


class HelpFormatter(argparse.HelpFormatter):
    """Help text that states the default of every flag that has one."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or action.default is None or action.default is False
                or action.default is argparse.SUPPRESS):
            return text
        if action.option_strings and action.nargs != 0:
            return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """``argparse`` with one-line errors (exit 2), values that start with a minus sign
    (``--from -5,-22``, ``--wind -3,0``) and the defaults in the help."""

    # A negative number, or a list of numbers that starts with one: a value, not a flag.
    _VALUE = re.compile(r"^-(\d|\.\d)[\d.eE+\-,]*$")

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._VALUE

    def error(self, message: str):
        # argparse quotes whole values ("invalid choice: 'xxxx...'"): cut long ones.
        message = re.sub(r"'([^']{" + str(QUOTE_CHARS + 1) + r",})'",
                         lambda m: quote(m.group(1)), message)
        # ... and lists others as they are ("unrecognized arguments: --out xxxx...").
        message = re.sub(r"[^\s']{" + str(QUOTE_CHARS + 1) + r",}",
                         lambda m: m.group(0)[: QUOTE_CHARS - 3] + "...", message)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def finite(text: str) -> float:
    """An argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {quote(text)}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {quote(text)}")
    return value


def vector(text: str) -> tuple[float, ...]:
    """An argparse type: ``X,Y`` or ``X,Y,Z``, finite numbers."""
    parts = text.split(",")
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,Z, got {quote(text)}")
    try:
        return tuple(finite(p.strip()) for p in parts)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y or X,Y,Z with finite numbers, got {quote(text)}") from None


def integer(text: str) -> int:
    """An argparse type: a whole number."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {quote(text)}") from None


def seed(text: str) -> int:
    """An argparse type: a random seed, a whole number in [0, 2**32)."""
    value = integer(text)
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in [0, 4294967295], got "
                                         f"{quote(text)}")
    return value


def _number(x: float) -> str:
    # Whole numbers in full (a chunk of 16777216, not 1.67772e+07), others as %g.
    if math.isfinite(x) and x == int(x) and abs(x) < 1e16:
        return str(int(x))
    return f"{x:g}"


def check_range(flag: str, value: float, lo: float, hi: float, *, open_lo=False, open_hi=False,
                unit: str = "") -> None:
    """Raise a one-line :class:`CliError` when ``value`` is outside ``lo..hi``."""
    below = value <= lo if open_lo else value < lo
    above = value >= hi if open_hi else value > hi
    if below or above:
        left, right = ("(" if open_lo else "["), (")" if open_hi else "]")
        raise CliError(f"{flag} {_number(value)} is outside the valid range "
                       f"{left}{_number(lo)}, {_number(hi)}{right}"
                       f"{' ' + unit if unit else ''}")


def check_output_path(flag: str, path: str | None, suffixes: tuple[str, ...]) -> None:
    """Fail before any work when an output file cannot be written.

    Arguments:
        flag: the flag, for the message.
        path: the path given (``None``: nothing to check).
        suffixes: accepted file-name endings, e.g. ``(".png",)``.
    """
    if path is None:
        return
    if not path.lower().endswith(suffixes):
        raise CliError(f"{flag} {quote(path)}: the file name must end in {' or '.join(suffixes)}")
    if os.path.isdir(path):
        raise CliError(f"{flag} {quote(path)} is a directory: give a file name")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise CliError(f"{flag} {quote(path)}: directory {quote(directory)} does not exist")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise CliError(f"{flag} {quote(path)}: not writable")
    try:  # the file is written beside its final name and renamed: try exactly that
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".kickopt-check-"):
            pass
    except OSError as exc:
        raise CliError(f"{flag} {quote(path)}: cannot write in {quote(directory)} "
                       f"({exc.strerror or exc})") from None


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """Flags shared by the commands that kick a ball: where, what ball, which model."""
    from .._scenario import SCENARIOS

    p.add_argument("--scenario", choices=SCENARIOS, default="corner", help="set piece")
    p.add_argument("--side", choices=("left", "right"), default="left",
                   help="corner side, seen from the pitch facing the goal")
    p.add_argument("--pitch-width", type=finite, default=None, metavar="M",
                   help="pitch width for corners, m (default 68 football, 20 futsal)")
    p.add_argument("--from", dest="spot", type=vector, default=None, metavar="X,Y[,Z]",
                   help="ball centre in the pitch frame, m (Z defaults to the ball radius; "
                        "default: the scenario's spot, free kick 0,-20)")
    p.add_argument("--preset", choices=("football", "futsal"), default=None,
                   help="ball and goal (default: futsal for futsal scenarios, else football)")
    p.add_argument("--wall-players", type=integer, default=4, metavar="N",
                   help="free kick: players in the wall, 0-10")
    p.add_argument("--wall-height", type=finite, default=None, metavar="M",
                   help="free kick: wall height, m (default 1.85)")
    p.add_argument("--wall-offset", type=finite, default=0.0, metavar="M",
                   help="free kick: shift the wall along itself, m, positive towards +x; by "
                        "default its outer end is on the line ball -> near post, -10 to 10")
    p.add_argument("--surface", choices=("grass", "turf", "futsal-court"), default=None,
                   help="the ground the ball bounces, skids and rolls on (default grass for "
                        "football, futsal-court for futsal)")
    p.add_argument("--frame-shape", choices=("round", "square", "rectangular", "elliptical"),
                   default="round",
                   help="cross-section of the posts and bar (Law 1); rectangular and "
                        "elliptical are 12 cm wide by 10 cm deep (8 by 6 cm for futsal)")
    p.add_argument("--model", choices=("aero", "seed-corner", "vacuum"), default=None,
                   help="flight model (default aero, or the --model-file's)")
    p.add_argument("--model-file", default=None, metavar="FILE.json",
                   help="a model file (e.g. written by kickopt fit); --air-density, --wind "
                        "and --spin-decay given as well override its values")
    p.add_argument("--integrator", choices=("rk4", "diffrax"), default="rk4",
                   help="fixed-step RK4 or adaptive diffrax Tsit5")
    p.add_argument("--air-density", type=finite, default=None, metavar="KG/M3",
                   help="air density, 0.5-1.5 kg/m^3 (default 1.20)")
    p.add_argument("--wind", type=vector, default=None, metavar="VX,VY[,VZ]",
                   help="wind velocity in the pitch frame, m/s (default none)")
    p.add_argument("--spin-decay", type=finite, default=None, metavar="S",
                   help="spin e-folding time, s (default 8)")


def build_scenario(args: argparse.Namespace):
    """The scenario the flags describe (one-line :class:`CliError` on bad input)."""
    from .. import _scenario as sc
    from .._presets import get_preset

    futsal_scenario = args.scenario.startswith("futsal")
    preset_name = args.preset or ("futsal" if futsal_scenario else "football")
    if futsal_scenario and preset_name != "futsal":
        raise CliError(f"--scenario {args.scenario} needs --preset futsal (or no --preset)")
    if args.scenario == "penalty" and preset_name == "futsal":
        raise CliError("--scenario penalty is the football penalty (11 m): for futsal use "
                       "--scenario futsal-penalty (6 m) or futsal-second-penalty (10 m)")
    preset = get_preset(preset_name)
    if args.wall_height is not None:
        check_range("--wall-height", args.wall_height, 0.5, 3.0, unit="m")
    if args.pitch_width is not None and args.scenario != "corner":
        raise CliError("--pitch-width applies to --scenario corner only")
    try:
        ground = {"frame": _frame(preset, getattr(args, "frame_shape", "round")),
                  "surface": getattr(args, "surface", None)}
        if args.scenario == "corner":
            if args.spot is not None:
                return sc.spot(preset, args.spot, name="corner", **ground)
            return sc.corner(preset, args.side, args.pitch_width, **ground)
        if args.scenario == "free-kick":
            position = args.spot if args.spot is not None else (0.0, -20.0)
            height = sc.WALL_HEIGHT_M if args.wall_height is None else args.wall_height
            return sc.free_kick(preset, position, args.wall_players, height,
                                args.wall_offset, **ground)
        mark = {"penalty": preset.penalty_marks_m[0], "futsal-penalty": 6.0,
                "futsal-second-penalty": 10.0}[args.scenario]
        position = args.spot if args.spot is not None else (0.0, -mark)
        return sc.spot(preset, position, name=args.scenario, **ground)
    except ValueError as exc:  # the library's checks of the values the flags gave
        raise CliError(str(exc)) from None


def _frame(preset, shape: str):
    """The preset's goal frame in a cross-section shape: rectangular and elliptical sections
    are the line's width across and 5/6 of it deep (Law 1 leaves the depth free up to the
    width's 12 cm)."""
    from .._frame import frame_for

    width = preset.goal.line_width_m
    depth = width if shape in ("round", "square") else round(width * 5.0 / 6.0, 4)
    return frame_for(preset.name, preset.goal, shape, width_m=width, depth_m=depth)


def build_model(args: argparse.Namespace, scenario):
    """The model the flags describe, for the scenario's ball."""
    from .._models import SPIN_DECAY_TIME_S, Aero, SeedCorner, Vacuum
    from .._presets import AIR_DENSITY_KGPM3, get_preset

    if getattr(args, "model_file", None) is not None:
        return _model_from_file(args, scenario)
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


def _model_from_file(args: argparse.Namespace, scenario):
    """``--model-file``, with the condition flags given on top."""
    import dataclasses

    from .._model_file import load_model_file
    from .._models import Aero

    try:
        model = load_model_file(args.model_file)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.model is not None and args.model != model.name:
        raise CliError(f"--model {args.model} contradicts --model-file {quote(args.model_file)}"
                       f", a {model.name} model: give one of them")
    if not isinstance(model, Aero):
        return model
    radius = float(scenario.ball_radius_m)
    if abs(float(model.radius_m) - radius) > 1e-9:
        raise CliError(f"--model-file {quote(args.model_file)} is for a ball of radius "
                       f"{float(model.radius_m):g} m; the {scenario.preset} ball's is "
                       f"{radius:g} m")
    changes = {}
    if args.air_density is not None:
        check_range("--air-density", args.air_density, 0.5, 1.5, unit="kg/m^3")
        changes["air_density_kgpm3"] = args.air_density
    if args.wind is not None:
        wind = (tuple(args.wind) + (0.0,))[:3]
        check_range("--wind speed", math.hypot(*wind), 0.0, 30.0, unit="m/s")
        changes["wind_mps"] = wind
    if args.spin_decay is not None:
        check_range("--spin-decay", args.spin_decay, 0.1, 1000.0, unit="s")
        changes["spin_decay_s"] = args.spin_decay
    return dataclasses.replace(model, **changes) if changes else model


def build_integrator(args: argparse.Namespace):
    """The integrator the flags describe."""
    from .._integrate import RK4

    if args.integrator == "diffrax":
        from .._diffrax import Diffrax

        return Diffrax()
    return RK4()
