"""``kickopt fit``: the flight model fitted to measured tracks, and a model file from it."""

from __future__ import annotations

import argparse
import math
import os

from ._args import (
    CliError,
    check_output_path,
    check_range,
    finite,
    integer,
    json_text,
    quote,
    vector,
)

# kickopt._fit.FREE_CHOICES and DEFAULT_FREE, spelled out so that the parser imports no JAX.
FREE_CHOICES = ("x0_m", "y0_m", "z0_m", "speed_mps", "elevation_deg", "azimuth_deg",
                "sidespin_rps", "topspin_rps", "riflespin_rps", "cd_scale", "cl_scale",
                "drag_crisis_speed_mps")
FREE_GROUPS = {"position": ("x0_m", "y0_m", "z0_m"),
               "launch": ("x0_m", "y0_m", "z0_m", "speed_mps", "elevation_deg",
                          "azimuth_deg"),
               "spin": ("sidespin_rps", "topspin_rps"),
               "model": ("cd_scale", "cl_scale")}
DEFAULT_FREE = None  # kickopt._fit's: cd_scale from one flight, cd_scale and cl_scale from several
# A runs statistic below this says the residuals are systematic, not noise (p < 0.001).
RUNS_Z_SYSTEMATIC = -3.1


def register(sub) -> None:
    """Add ``fit`` to the ``kickopt`` sub-command parsers."""
    p = sub.add_parser(
        "fit", help="fit launch state, spin and drag/lift factors to measured tracks",
        description="Fit the flight model to measured ball tracks (CSV with t,x,y,z in s and "
                    "m, pitch frame; optional segment and uncertainty_m columns, e.g. from "
                    "kickopt judge --track): every flight's launch state and spin, and the "
                    "model's cd_scale and cl_scale shared by all, by optax L-BFGS through the "
                    "integrator, with Gauss-Newton uncertainties. --out writes a model file "
                    "for --model-file.")
    p.add_argument("tracks", nargs="+", metavar="TRACK.csv", help="one or more track files")
    p.add_argument("--preset", choices=("football", "futsal"), default="football",
                   help="the ball")
    p.add_argument("--model-file", default=None, metavar="FILE.json",
                   help="start from this aero model (its conditions are held, its factors "
                        "are the starting point)")
    p.add_argument("--air-density", type=finite, default=None, metavar="KG/M3",
                   help="air density during the measurement, 0.5-1.5 (default 1.20)")
    p.add_argument("--wind", type=vector, default=None, metavar="VX,VY[,VZ]",
                   help="wind during the measurement, m/s (default none)")
    p.add_argument("--spin-decay", type=finite, default=None, metavar="S",
                   help="spin e-folding time, s (default 8)")
    p.add_argument("--free", default=DEFAULT_FREE, metavar="LIST",
                   help="what to fit, comma-separated: " + ", ".join(FREE_CHOICES)
                        + "; or the groups position, launch, spin (side and top), model "
                          "(cd_scale, cl_scale). Default: launch,spin,cd_scale for one flight "
                          "(one flight cannot tell cl_scale from its spin), launch,spin,model "
                          "for several")
    p.add_argument("--noise", type=finite, default=None, metavar="M",
                   help="measurement noise per coordinate (1 sd), m, if known: the fit then "
                        "says how well the model explains the track (chi^2)")
    p.add_argument("--segment", type=integer, default=None, metavar="ID",
                   help="fit only this segment of each track (default every segment, each a "
                        "flight of its own)")
    p.add_argument("--method", choices=("lm", "lbfgs"), default="lm",
                   help="Levenberg-Marquardt, or optax's L-BFGS (slower here: "
                        "benchmarks/README.md, \"Model fit\")")
    p.add_argument("--out", default=None, metavar="MODEL.json",
                   help="write the fitted model for --model-file")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="residuals against time, and the track with the fitted flight")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def _free(text: str) -> tuple[str, ...]:
    out: list[str] = []
    for item in (s.strip() for s in text.split(",")):
        names = FREE_GROUPS.get(item, (item,))
        for name in names:
            if name not in FREE_CHOICES:
                raise CliError(f"--free {quote(text)}: {quote(item)} is not one of "
                               f"{', '.join(FREE_CHOICES)} or {', '.join(FREE_GROUPS)}")
            if name not in out:
                out.append(name)
    if not out:
        raise CliError("--free: give at least one quantity")
    return tuple(out)


def _model(args):
    import dataclasses

    from .._model_file import load_model_file
    from .._models import SPIN_DECAY_TIME_S, Aero
    from .._presets import AIR_DENSITY_KGPM3, get_preset

    if args.model_file is not None:
        try:
            model = load_model_file(args.model_file)
        except ValueError as exc:
            raise CliError(str(exc)) from None
        if not isinstance(model, Aero):
            raise CliError(f"--model-file {quote(args.model_file)}: a {model.name} model has "
                           "no factors to fit; give an aero model file")
    else:
        model = Aero.for_ball(get_preset(args.preset).ball)
    changes = {}
    density = args.air_density
    if density is not None or args.model_file is None:
        density = AIR_DENSITY_KGPM3 if density is None else density
        check_range("--air-density", density, 0.5, 1.5, unit="kg/m^3")
        changes["air_density_kgpm3"] = density
    if args.wind is not None:
        wind = (tuple(args.wind) + (0.0,))[:3]
        check_range("--wind speed", math.hypot(*wind), 0.0, 30.0, unit="m/s")
        changes["wind_mps"] = wind
    if args.spin_decay is not None or args.model_file is None:
        decay = SPIN_DECAY_TIME_S if args.spin_decay is None else args.spin_decay
        check_range("--spin-decay", decay, 0.1, 1000.0, unit="s")
        changes["spin_decay_s"] = decay
    return dataclasses.replace(model, **changes)


def verdict(result, noise_given: bool) -> str:
    """One line on how well the model explains the tracks."""
    rms = result.residual_rms_m * 100
    if math.isfinite(result.runs_z) and result.runs_z < RUNS_Z_SYSTEMATIC:
        why = (f"the residuals are systematic (runs test z = {result.runs_z:.1f}): the model "
               f"does not describe these tracks ({rms:.1f} cm RMS)")
    elif noise_given and result.chi2_per_dof > 2.0:
        why = (f"the residuals are {math.sqrt(result.chi2_per_dof):.1f} times the stated "
               f"noise ({rms:.1f} cm RMS): the model does not describe these tracks")
    else:
        why = f"the residuals look like measurement noise ({rms:.1f} cm RMS)"
    return why


def run(args: argparse.Namespace) -> int:
    """``kickopt fit``."""
    check_output_path("--out", args.out, (".json",))
    check_output_path("--plot", args.plot, (".png",))
    if args.noise is not None:
        check_range("--noise", args.noise, 0.0, 1.0, open_lo=True, unit="m")
    free = None if args.free is None else _free(args.free)
    for path in args.tracks:
        if not os.path.isfile(path):
            raise CliError(f"{quote(path)} is not a file")
    model = _model(args)

    from .._fit import GROUND_CLEARANCE_M, MIN_SAMPLES, fit, on_the_ground, read_tracks
    from .._model_file import save_model_file

    try:
        short: list[str] = []
        read = [t for path in args.tracks for t in read_tracks(path, args.segment, short)]
    except ValueError as exc:
        raise CliError(str(exc)) from None
    skipped = [{"name": name, "reason": f"under {MIN_SAMPLES} samples"} for name in short]
    # A roll or a ball at rest (judge tracks have them before and after contacts) is no
    # flight: fitted as one it gives nonsense spins, so it is left out and said so.
    radius_m = float(model.radius_m)
    on_ground = [on_the_ground(t, radius_m, args.noise) for t in read]
    grounded = [t for t, g in zip(read, on_ground, strict=True) if g]
    tracks = [t for t, g in zip(read, on_ground, strict=True) if not g]
    skipped += [{"name": t.name, "reason": "on the ground throughout (a roll or a ball at "
                 "rest, which the flight model does not describe)"} for t in grounded]
    if not tracks:
        names = ", ".join(t.name for t in grounded[:3]) + (", ..." if len(grounded) > 3 else "")
        raise CliError(f"no flight in the air to fit: {names} "
                       f"{'stays' if len(grounded) == 1 else 'stay'} on the ground "
                       f"throughout (centre within {100 * GROUND_CLEARANCE_M:.0f} cm of the "
                       f"ball's radius, {100 * radius_m:.1f} cm): a roll or a ball at rest")
    try:
        result = fit(tracks, model, free=free, noise_m=args.noise, method=args.method)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    quality = verdict(result, args.noise is not None
                      or any(t.sigma_m is not None for t in tracks))
    report = {
        "tracks": result.tracks,
        **result.shared,
        "residual_rms_m": result.residual_rms_m,
        "residual_rms_horizontal_m": result.residual_rms_horizontal_m,
        "residual_rms_vertical_m": result.residual_rms_vertical_m,
        "noise_estimate_m": result.noise_estimate_m,
        "chi2_per_dof": result.chi2_per_dof if math.isfinite(result.chi2_per_dof) else None,
        "runs_z": result.runs_z if math.isfinite(result.runs_z) else None,
        "fit_quality": quality,
        "iterations": result.iterations,
        "converged": result.converged,
        "correlations": result.correlations,
        "free": list(result.free),
        "skipped": skipped,
    }
    if len(result.tracks) == 1:  # one flight: its quantities under their names too
        report.update({k: v for k, v in result.tracks[0].items() if isinstance(v, dict)})
    if args.out:
        save_model_file(args.out, result.model, fit={
            k: report[k] for k in ("residual_rms_m", "noise_estimate_m", "fit_quality",
                                   "free")} | {
            "tracks": [t["name"] for t in result.tracks],
            "sigma": {k: v["sigma"] for k, v in result.shared.items()}})
        report["model_file"] = args.out
    if args.plot:
        from .._fit_plot import plot_fit

        plot_fit(tracks, result, args.plot)
    if args.json:
        print(json_text(report))
        return 0
    _print(report, result, args)
    return 0


def _print(report, result, args) -> None:
    def cell(q):
        sigma = q["sigma"]
        if not math.isfinite(sigma):  # its value is wherever the search stopped
            return "undetermined by these tracks"
        return f"{q['value']:.4g} " + ("fixed" if sigma == 0 else f"± {sigma:.3g}")

    n = sum(t["samples"] for t in result.tracks)
    method = "Levenberg-Marquardt" if args.method == "lm" else "L-BFGS"
    print(f"fit of {len(result.tracks)} flight(s), {n} samples: {result.iterations} {method} "
          f"iterations{'' if result.converged else ' (NOT converged)'}")
    for k, q in result.shared.items():
        print(f"  {k:<22} {cell(q)}")
    for t in result.tracks:
        print(f"{t['name']}: {t['samples']} samples, residual RMS "
              f"{t['residual_rms_m'] * 100:.2f} cm")
        for k, q in t.items():
            if isinstance(q, dict):
                print(f"  {k:<22} {cell(q)}")
    print(f"residual RMS {report['residual_rms_m'] * 100:.2f} cm (horizontal "
          f"{report['residual_rms_horizontal_m'] * 100:.2f}, vertical "
          f"{report['residual_rms_vertical_m'] * 100:.2f} cm per coordinate)")
    print(f"quality: {report['fit_quality']}")
    for c in report["correlations"][:3]:
        print(f"note: {c['a']} and {c['b']} are correlated ({c['correlation']:+.3f}): the "
              "tracks determine a combination of them better than either")
    for row in report["skipped"]:
        print(f"note: {row['name']} left out: {row['reason']}")
    if args.out:
        print(f"model file written to {args.out} (use it with --model-file)")
    if args.plot:
        print(f"plot written to {args.plot}")
