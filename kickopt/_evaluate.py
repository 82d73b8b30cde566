"""Scoring a kick under execution noise: Monte Carlo P(goal) and tolerance windows.

Both evaluate many perturbed copies of a kick with one compiled program (a fixed-size chunk
of RK4 flights at 100 ms steps) and judge each per Law 10.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import numpy as np
from jaxtyping import Array, Float

from . import _programs
from ._arrays import as_array
from ._flight import simulate_unjitted
from ._integrate import RK4, AbstractIntegrator
from ._kick import TWO_PI, Kick
from ._models import AbstractModel
from ._outcome import Outcome
from ._scenario import Scenario

PARAMETERS = ("speed", "elevation", "azimuth", "sidespin", "topspin")


def kick_from_parameters(p) -> Kick:
    """The kick of a parameter vector (speed, elevation, azimuth, sidespin, topspin), SI."""
    return Kick(p[0], p[1], p[2], p[3], p[4], p[0] * 0.0)


class Noise(NamedTuple):
    """Execution noise: independent Gaussian standard deviations, SI units.

    Attributes:
        speed_mps, elevation_rad, azimuth_rad: launch errors.
        spin_radps: error of both sidespin and topspin.
    """

    speed_mps: float = 1.0
    elevation_rad: float = math.radians(1.0)
    azimuth_rad: float = math.radians(1.0)
    spin_radps: float = TWO_PI * 1.0

    def sigma(self) -> Float[Array, 5]:
        """Standard deviations in parameter order."""
        return as_array([self.speed_mps, self.elevation_rad, self.azimuth_rad,
                         self.spin_radps, self.spin_radps], float)


# RK4 step of the Monte Carlo and tolerance evaluations. Against 5 ms steps, on 4096 noisy
# copies of each solved default kick: no outcome changed, crossings within 3 µm (free kick)
# and 37 µm (corner), wall gaps within 3 µm; at 50 ms it took twice as long for the same
# outcomes (benchmarks/README.md, "Evaluation step"). Far below the execution noise sampled.
EVALUATION_STEP_S = 0.1
# Kicks per call of the evaluation program: P(goal) and the tolerance scans pad to whole
# chunks, so one compiled program serves both.
EVALUATION_CHUNK = 2048
EVALUATION_BLOCK = 128


def _outcome_chunk(params, scenario, model, integrator):
    def one(p):
        flight = simulate_unjitted(kick_from_parameters(p), scenario, model, integrator,
                                  whole_flight=False)
        return flight.outcome, flight.wall_clearance_m, flight.crossing_position_m[::2]

    # Blocks of EVALUATION_BLOCK lanes one after another: a block's working set stays in
    # cache (measured 2048 -> 128 lanes: 0.60 -> 0.33 s for 10^4 kicks).
    blocks = params.reshape(-1, EVALUATION_BLOCK, params.shape[-1])
    codes, gaps, crossings = jax.lax.map(jax.vmap(one), blocks)
    return codes.reshape(-1), gaps.reshape(-1), crossings.reshape(-1, 2)


def _outcomes(params, scenario, model, integrator):
    """Outcome codes, wall gaps and crossing points (x, z; NaN where none) of many kicks,
    ``(n, 5)`` SI parameters."""
    params = np.asarray(params, dtype=float)
    n = params.shape[0]
    padded = np.concatenate([params, np.repeat(params[-1:], (-n) % EVALUATION_CHUNK, axis=0)])
    # Every chunk dispatched before any is read back: XLA runs them while Python goes on.
    outs = [_programs.call("outcomes", _outcome_chunk,
                           jax.device_put(padded[i:i + EVALUATION_CHUNK]), scenario, model,
                           integrator)
            for i in range(0, padded.shape[0], EVALUATION_CHUNK)]
    parts = [[np.asarray(a) for a in out] for out in outs]
    return tuple(np.concatenate(column)[:n] for column in zip(*parts, strict=True))


def evaluation_integrator(integrator: AbstractIntegrator) -> RK4:
    """The RK4 used for Monte Carlo P(goal) and tolerance scans: 100 ms steps (10^4 flights)."""
    # Stages in a loop: in 128-lane blocks the four unrolled stages run no faster (0.05 s per
    # 2048 kicks either way, measured) and take 0.3 s longer to compile.
    return RK4(step_s=EVALUATION_STEP_S, t_max_s=min(integrator.t_max_s, 4.0))


def _scores(codes, gaps, clearance_m):
    return (np.asarray(codes) == Outcome.GOAL) & (np.asarray(gaps) >= clearance_m)


def goal_fractions(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel,
    noise: Noise,
    *,
    region: tuple[float, float, float, float] | None = None,
    num_samples: int = 10_000,
    seed: int = 0,
    clearance_m: float = 0.0,
    integrator: AbstractIntegrator | None = None,
) -> tuple[float, float]:
    """Monte Carlo P(goal) under execution noise, and P(goal with the crossing in a region).

    Arguments:
        kick: the intended kick.
        scenario, model: as for :func:`kickopt.simulate`.
        noise: Gaussian execution errors.
        region: ``(x_lo, x_hi, z_lo, z_hi)`` of the crossing, m (default: anywhere).
        num_samples: Monte Carlo samples.
        seed: seed of numpy's default generator (fixed seeds give common random numbers
            across kicks).
        clearance_m: a free kick's wall must also be cleared by this much.
        integrator: default :func:`evaluation_integrator` of ``RK4()``.

    Returns:
        ``(p_goal, p_goal_in_region)``: fractions of the simulated noisy kicks.
    """
    integrator = evaluation_integrator(RK4()) if integrator is None else integrator
    p = np.asarray([float(v) for v in tuple(kick)[:5]], dtype=float)
    eps = np.random.default_rng(seed).standard_normal((num_samples, 5))
    codes, gaps, crossings = _outcomes(p + eps * np.asarray(noise.sigma()), scenario, model,
                                       integrator)
    ok = _scores(codes, gaps, clearance_m)
    if region is None:
        inside = ok
    else:
        x, z = crossings[:, 0], crossings[:, 1]
        with np.errstate(invalid="ignore"):
            inside = ok & (x >= region[0]) & (x <= region[1]) & (z >= region[2]) & (
                z <= region[3])
    return float(np.mean(ok)), float(np.mean(inside))


def p_goal(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel,
    noise: Noise,
    *,
    num_samples: int = 10_000,
    seed: int = 0,
    clearance_m: float = 0.0,
    integrator: AbstractIntegrator | None = None,
) -> float:
    """Monte Carlo probability that the kick scores under execution noise (arguments as for
    :func:`goal_fractions`).

    Returns:
        The fraction of simulated noisy kicks that are goals.
    """
    return goal_fractions(kick, scenario, model, noise, num_samples=num_samples, seed=seed,
                          clearance_m=clearance_m, integrator=integrator)[0]


# How far each parameter is scanned for its tolerance window (CLI units: m/s, deg, rev/s),
# coarse points over the span, then fine points between an edge's last hit and first miss.
TOLERANCE_SPAN = {"speed": 6.0, "elevation": 6.0, "azimuth": 6.0, "sidespin": 6.0,
                  "topspin": 6.0}
TOLERANCE_POINTS = 121
TOLERANCE_FINE_POINTS = 26
TOLERANCE_UNITS = {"speed": ("m/s", 1.0), "elevation": ("deg", math.radians(1.0)),
                   "azimuth": ("deg", math.radians(1.0)), "sidespin": ("rev/s", TWO_PI),
                   "topspin": ("rev/s", TWO_PI)}


def tolerances(
    kick: Kick,
    scenario: Scenario,
    model: AbstractModel,
    parameters: tuple[str, ...],
    *,
    clearance_m: float = 0.0,
    integrator: AbstractIntegrator | None = None,
) -> dict[str, dict]:
    """How far each parameter alone may move, down and up, and the kick still scores.

    A coarse scan over ``±TOLERANCE_SPAN`` brackets each edge; a fine scan between the last
    point that scores and the first that does not resolves it to ``resolution``.

    Arguments:
        kick: the kick.
        scenario, model: as for :func:`kickopt.simulate`.
        parameters: names from :data:`PARAMETERS`.
        clearance_m: required wall clearance.
        integrator: default :func:`evaluation_integrator` of ``RK4()``.

    Returns:
        ``{name: window}`` in CLI units, one signed convention: ``minus <= 0 <= plus``, the
        largest moves that still score. ``minus``/``plus`` is ``None`` where the edge is
        closer than ``resolution`` (``minus_below_resolution``/``plus_below_resolution``
        say so) or where the kick itself does not score (``scores`` false); where it scores
        to the end of the scan it is the span, with ``minus_open``/``plus_open`` true.
    """
    integrator = evaluation_integrator(RK4()) if integrator is None else integrator
    p = np.asarray([float(v) for v in tuple(kick)[:5]])

    def scan(offsets_by_name):
        rows = []
        for name, offsets in offsets_by_name:
            batch = np.repeat(p[None], len(offsets), axis=0)
            batch[:, PARAMETERS.index(name)] += np.asarray(offsets) * TOLERANCE_UNITS[name][1]
            rows.append(batch)
        codes, gaps, _ = _outcomes(np.concatenate(rows), scenario, model, integrator)
        ok = _scores(codes, gaps, clearance_m)
        out, i = [], 0
        for _, offsets in offsets_by_name:
            out.append(ok[i:i + len(offsets)])
            i += len(offsets)
        return out

    grids = {n: np.linspace(-TOLERANCE_SPAN[n], TOLERANCE_SPAN[n], TOLERANCE_POINTS)
             for n in parameters}
    coarse = dict(zip(parameters, scan([(n, grids[n]) for n in parameters]), strict=True))
    mid = TOLERANCE_POINTS // 2
    edges, fine_jobs = {}, []
    for name in parameters:
        good, grid = coarse[name], grids[name]
        if not good[mid]:
            continue
        for sign in (-1, 1):
            j = mid
            while 0 <= j + sign < TOLERANCE_POINTS and good[j + sign]:
                j += sign
            if not 0 <= j + sign < TOLERANCE_POINTS:
                edges[name, sign] = (float(grid[j]), True)  # scores to the end of the scan
                continue
            fine = np.linspace(grid[j], grid[j + sign], TOLERANCE_FINE_POINTS)
            fine_jobs.append(((name, sign), fine))
    if fine_jobs:
        results = scan([(key[0], grid) for key, grid in fine_jobs])
        for (key, fine), good in zip(fine_jobs, results, strict=True):
            last = np.flatnonzero(~good)
            k = (last[0] - 1) if last.size else len(fine) - 1
            edges[key] = (float(fine[max(k, 0)]), False)
    out = {}
    for name in parameters:
        unit = TOLERANCE_UNITS[name][0]
        step = float(grids[name][1] - grids[name][0])
        resolution = step / (TOLERANCE_FINE_POINTS - 1)
        window = {"unit": unit, "resolution": resolution, "scores": bool(coarse[name][mid]),
                  "minus": None, "plus": None, "minus_below_resolution": False,
                  "plus_below_resolution": False, "minus_open": False, "plus_open": False}
        for sign, side in ((-1, "minus"), (1, "plus")):
            if (name, sign) not in edges:
                continue
            value, open_end = edges[name, sign]
            if open_end:
                window[side], window[f"{side}_open"] = value, True
            elif abs(value) < 0.5 * resolution:
                window[f"{side}_below_resolution"] = True
            else:
                window[side] = value
        out[name] = window
    return out
