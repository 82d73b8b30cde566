"""Fitting the flight model to measured tracks: launch state, spin and the model's factors.

A track is ball-centre positions ``(t, x, y, z)`` in the pitch frame (m, s), from a tracking
system, a video analysis or ``kickopt judge --track``. Each free flight (a track, or each
segment of one between contacts) has its own launch state at its first sample: position,
speed, elevation, azimuth, sidespin, topspin (and riflespin on request); the model's scale
factors (``cd_scale``, ``cl_scale``, optionally the drag-crisis speed) are shared by all of
them. The flight is integrated by RK4 with the track's own sample times as step ends
(subdivided to at most :data:`MAX_STEP_S`), so the model is compared with the measurement at
exactly the measured times, and the weighted sum of squared position residuals is minimised
with optax's L-BFGS (zoom line search) in one ``lax.while_loop``, differentiating through
the integrator. The uncertainties are the Gauss-Newton covariance at the minimum,
``s^2 (J^T J)^-1`` with ``J`` the residuals' Jacobian (``jax.jacfwd``) and ``s^2`` the
residual variance per degree of freedom (or 1 when the measurement noise is given).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Float

from . import _programs
from ._kick import TWO_PI, Kick, launch_state
from ._models import AbstractModel, Aero, GoffCarreDrag, SaturatingLift
from ._parameters import apply

# Kick parameters of each flight, in the order of the parameter vector, with their user
# unit, the SI value of one user unit and the optimiser's scale (SI).
TRACK_PARAMETERS = (
    ("x0_m", "m", 1.0, 0.1), ("y0_m", "m", 1.0, 0.1), ("z0_m", "m", 1.0, 0.1),
    ("speed_mps", "m/s", 1.0, 1.0), ("elevation_deg", "deg", math.pi / 180, 0.02),
    ("azimuth_deg", "deg", math.pi / 180, 0.02), ("sidespin_rps", "rev/s", TWO_PI, TWO_PI),
    ("topspin_rps", "rev/s", TWO_PI, TWO_PI), ("riflespin_rps", "rev/s", TWO_PI, TWO_PI),
)
# Model parameters shared by all flights (names of kickopt._parameters), with the same.
MODEL_PARAMETERS = (("cd_scale", "", 1.0, 0.05), ("cl_scale", "", 1.0, 0.1),
                    ("drag_crisis_speed_mps", "m/s", 1.0, 1.0))
_MODEL_NAMES = {"cd_scale": "cd_scale", "cl_scale": "cl_scale",
                "drag_crisis_speed_mps": "drag_crisis_speed"}
LAUNCH = ("x0_m", "y0_m", "z0_m", "speed_mps", "elevation_deg", "azimuth_deg", "sidespin_rps",
          "topspin_rps")
# One flight cannot separate cl_scale from its spin: at every instant the lift measures
# cl_scale C_L(S) and the drag cd_scale C_D(S), two numbers for three unknowns (S = r w / v),
# and only the slow change of S along the flight tells them apart. Flights with different
# spins share cd_scale and cl_scale, which pins them down. So one flight fits cd_scale
# (cl_scale held), several fit both.
DEFAULT_FREE_ONE = LAUNCH + ("cd_scale",)
DEFAULT_FREE = LAUNCH + ("cd_scale", "cl_scale")
FREE_CHOICES = tuple(p[0] for p in TRACK_PARAMETERS + MODEL_PARAMETERS)
MIN_SAMPLES = 6
# Longest RK4 step between two samples, s (10 ms: ~1e-8 m of integration error).
MAX_STEP_S = 0.01
# Residuals are divided by this when the measurement noise is not given, m: it keeps the
# objective of order one per sample and does not change the minimum.
NOMINAL_NOISE_M = 0.01
MAX_ITERATIONS = 2000
GRADIENT_TOLERANCE = 1e-9
# Levenberg-Marquardt stops when a step predicts less than this fraction of the cost.
LM_TOLERANCE = 1e-12
LM_DIAGONAL_FLOOR = 1e-12
LM_ITERATIONS = 200
METHODS = ("lm", "lbfgs")
# An eigenvalue of J^T J this far below the largest marks a direction the tracks do not
# determine: its parameters get an infinite sigma.
SINGULAR_RATIO = 1e-12


class Track(NamedTuple):
    """One free flight's measured ball-centre positions.

    Attributes:
        t_s: sample times, increasing, s.
        position_m: ``(N, 3)`` positions in the pitch frame, m.
        sigma_m: per-sample position uncertainty (``(N,)``, m), or None.
        name: where it came from (file and segment), for messages.
    """

    t_s: np.ndarray
    position_m: np.ndarray
    sigma_m: np.ndarray | None
    name: str


def read_tracks(path: str, segment: int | None = None,
                skipped: list[str] | None = None) -> list[Track]:
    """Read a track CSV: a header with ``t,x,y,z`` (s, m; any order, other columns ignored),
    optionally ``segment`` (one free flight per segment id) and ``uncertainty_m`` or
    ``sigma_m`` (m). Lines starting with ``#`` are comments.

    Arguments:
        path: the CSV file.
        segment: keep only this segment id (default all).
        skipped: if given, the names of segments too short to fit (under 6 samples: a
            bounce, a few frames after a contact) are appended to it and the segments left
            out; without it, and always when no segment is long enough, that is an error.

    Returns:
        One :class:`Track` per segment.

    Raises:
        ValueError: one line naming the file, line and problem.
    """
    try:
        with open(path, newline="") as f:
            lines = [line for line in f if line.strip() and not line.lstrip().startswith("#")]
    except OSError as exc:
        raise ValueError(f"{path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text CSV file") from None
    rows = list(csv.reader(lines))
    if not rows:
        raise ValueError(f"{path}: empty (expected a header t,x,y,z and samples)")
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in ("t", "x", "y", "z") if c not in header]
    if missing:
        raise ValueError(f"{path}: the header {','.join(header)!r} lacks column(s) "
                         f"{','.join(missing)} (expected t,x,y,z in s and m)")
    col = {c: header.index(c) for c in ("t", "x", "y", "z")}
    seg_col = next((header.index(c) for c in ("segment", "segment_id") if c in header), None)
    sig_col = next((header.index(c) for c in ("uncertainty_m", "sigma_m", "uncertainty")
                    if c in header), None)
    data, segs, sigmas = [], [], []
    for number, row in enumerate(rows[1:], start=2):
        try:
            values = [float(row[col[c]]) for c in ("t", "x", "y", "z")]
            seg = int(float(row[seg_col])) if seg_col is not None else 0
            sig = float(row[sig_col]) if sig_col is not None else math.nan
        except (ValueError, IndexError):
            raise ValueError(f"{path}: line {number}: expected numbers in t,x,y,z, got "
                             f"{','.join(row)[:80]!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{path}: line {number}: t, x, y, z must be finite")
        if abs(values[1]) > 200 or abs(values[2]) > 200 or not -1.0 <= values[3] <= 100.0:
            raise ValueError(f"{path}: line {number}: position ({values[1]:g}, {values[2]:g}, "
                             f"{values[3]:g}) m is not on a pitch (|x|, |y| <= 200, "
                             "-1 <= z <= 100): are the units metres?")
        if sig_col is not None and not (math.isfinite(sig) and sig > 0):
            raise ValueError(f"{path}: line {number}: uncertainty must be a positive number")
        data.append(values)
        segs.append(seg)
        sigmas.append(sig)
    data, segs, sigmas = np.asarray(data), np.asarray(segs), np.asarray(sigmas)
    ids = [s for s in dict.fromkeys(segs.tolist())]
    if segment is not None:
        if segment not in ids:
            raise ValueError(f"{path}: no segment {segment} (segments: "
                             f"{', '.join(map(str, ids)) or 'none'})")
        ids = [segment]
    tracks = []
    for s in ids:
        sel = segs == s
        t = data[sel, 0]
        name = path if seg_col is None else f"{path} segment {s}"
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"{name}: times must increase strictly")
        if t.size < MIN_SAMPLES:
            if skipped is not None and seg_col is not None and len(ids) > 1:
                skipped.append(name)
                continue
            raise ValueError(f"{name}: {t.size} samples; a fit needs at least {MIN_SAMPLES}")
        if t[-1] - t[0] > 30.0:
            raise ValueError(f"{name}: spans {t[-1] - t[0]:.1f} s; a kick's flight lasts "
                             "under 30 s (are the times in seconds?)")
        tracks.append(Track(t, data[sel, 1:], sigmas[sel] if sig_col is not None else None,
                            name))
    if not tracks:
        raise ValueError(f"{path}: no segment has the {MIN_SAMPLES} samples a fit needs")
    return tracks


# A sample whose centre is this far (or 3 of its sigmas, whichever is more) above the ball's
# radius is off the ground, m. A flight that never rises 3 cm lasts under 0.16 s
# (2 sqrt(2 h / g)): too short to tell the model anything.
GROUND_CLEARANCE_M = 0.03
# Fewer samples than this (or 5 %) above the clearance are outliers of a roll, not a flight.
GROUND_OUTLIERS = 3
# Samples less certain than this (one camera's depth, m) cannot tell a roll from a flight.
GROUND_SIGMA_M = 0.05


def on_the_ground(track: Track, radius_m: float, noise_m: float | None = None) -> bool:
    """Whether a track stays on the ground throughout: a roll, a slide or a ball at rest
    (e.g. a segment of ``kickopt judge --track`` before a keeper stops the ball), which the
    flight model (no ground in it) cannot describe.

    Arguments:
        track: the track.
        radius_m: the ball's radius, m (the height of its centre on the ground).
        noise_m: the measurement noise (1 sd, m) where the track has no ``sigma_m``.

    Returns:
        True where the samples certain enough to tell (sigma at most
        :data:`GROUND_SIGMA_M`; at least :data:`MIN_SAMPLES` of them) have their centre within
        max(:data:`GROUND_CLEARANCE_M`, 3 sigma) of ``radius_m`` above the ground, all but
        fewer than :data:`GROUND_OUTLIERS` (or 5 %) of them.
    """
    n = track.t_s.size
    sigma = (track.sigma_m if track.sigma_m is not None
             else np.full(n, 0.0 if noise_m is None else noise_m))
    sure = sigma <= GROUND_SIGMA_M
    if np.count_nonzero(sure) < MIN_SAMPLES:
        return False
    height = track.position_m[sure, 2] - radius_m
    off = np.count_nonzero(height > np.maximum(GROUND_CLEARANCE_M, 3.0 * sigma[sure]))
    # A 3-sigma outlier or two is noise: a flight has a run of samples off the ground.
    return bool(off < max(GROUND_OUTLIERS, 0.05 * height.size))


def track_positions(
    model: AbstractModel, y0: Float[Array, 9], times_s: Float[Array, " N"], substeps: int
) -> Float[Array, "N 3"]:
    """Ball-centre positions at the given times, by RK4 from ``y0`` at ``times_s[0]``.

    Arguments:
        model: the flight model.
        y0: the state at the first time.
        times_s: non-decreasing times, s (a repeated time is a zero step: padding).
        substeps: RK4 steps per interval (static).

    Returns:
        ``(N, 3)`` positions, m.
    """
    stage_a = jnp.asarray([0.0, 0.5, 0.5, 1.0], y0.dtype)
    stage_w = jnp.asarray([1.0, 2.0, 2.0, 1.0], y0.dtype) / 6.0

    def rk4(y, h):
        # The stages in a loop: one copy of the model in the program, which the optimiser's
        # line search, the gradient and the Jacobian each trace again (compile time).
        def stage(carry, coefficients):
            total, k_prev = carry
            a, w = coefficients
            k = model.vector_field(0.0, y + (a * h) * k_prev)
            return (total + w * k, k), None

        (total, _), _ = jax.lax.scan(stage, (jnp.zeros_like(y), jnp.zeros_like(y)),
                                     (stage_a, stage_w))
        return y + h * total

    def interval(y, dt):
        h = dt / substeps
        y = jax.lax.fori_loop(0, substeps, lambda _, y: rk4(y, h), y)
        return y, y[:3]

    _, positions = jax.lax.scan(interval, y0, jnp.diff(times_s))
    return jnp.concatenate([y0[None, :3], positions])


class _Problem(eqx.Module):
    theta0: Float[Array, "T 9"]  # per-flight kick parameters, SI
    shared0: Float[Array, " 3"]
    times: Float[Array, "T N"]
    measured: Float[Array, "T N 3"]
    weights: Float[Array, "T N"]  # 1 / sigma (0 for padding)
    model: AbstractModel
    track_free: tuple[int, ...] = eqx.field(static=True)
    shared_free: tuple[int, ...] = eqx.field(static=True)
    substeps: int = eqx.field(static=True)

    def unpack(self, u):
        """Per-flight and shared parameters (SI) from the optimiser's variables."""
        n_t = len(self.track_free)
        num_tracks = self.theta0.shape[0]
        track_scale = jnp.asarray([p[3] for p in TRACK_PARAMETERS], u.dtype)
        shared_scale = jnp.asarray([p[3] for p in MODEL_PARAMETERS], u.dtype)
        theta = self.theta0
        if n_t:
            per = u[:n_t * num_tracks].reshape(num_tracks, n_t)
            idx = jnp.asarray(self.track_free)
            theta = theta.at[:, idx].add(per * track_scale[idx])
        shared = self.shared0
        if self.shared_free:
            idx = jnp.asarray(self.shared_free)
            shared = shared.at[idx].add(u[n_t * num_tracks:] * shared_scale[idx])
        return theta, shared

    def fitted_model(self, shared):
        names = tuple(_MODEL_NAMES[p[0]] for p in MODEL_PARAMETERS)
        if not isinstance(self.model, Aero):
            return self.model
        return apply(Kick(0.0, 0.0, 0.0), self.model, names, shared)[1]

    def residuals(self, u):
        """Weighted residuals, ``(T, N, 3)`` flattened."""
        theta, shared = self.unpack(u)
        model = self.fitted_model(shared)

        def one(th, times, measured, weights):
            kick = Kick(th[3], th[4], th[5], th[6], th[7], th[8])
            y0 = launch_state(kick, th[:3])
            positions = track_positions(model, y0, times - times[0], self.substeps)
            return (positions - measured) * weights[:, None]

        return jax.vmap(one)(theta, self.times, self.measured, self.weights).reshape(-1)


def _launch_coefficients(u, problem: _Problem):
    """Each flight's C_D and C_L at launch (the model's laws at its speed and spin ratio)."""
    theta, shared = problem.unpack(u)
    model = problem.fitted_model(shared)

    def one(th):
        y0 = launch_state(Kick(th[3], th[4], th[5], th[6], th[7], th[8]), th[:3])
        v_rel = y0[3:6] - model.wind_mps.astype(y0.dtype)
        speed = jnp.sqrt(jnp.sum(v_rel * v_rel))
        spin = y0[6:9]
        spin_perp = spin - jnp.dot(spin, v_rel) * v_rel / (speed * speed)
        ratio = model.radius_m * jnp.sqrt(jnp.sum(spin_perp * spin_perp) + 1e-18) / speed
        return jnp.stack([model.cd_scale * model.drag(speed, ratio),
                          model.cl_scale * model.lift(ratio)])

    return jax.vmap(one)(theta)


def _loss(u, problem):
    r = problem.residuals(u)
    return 0.5 * jnp.sum(r * r)


def _finish(u, problem: _Problem):
    """What the host needs from the minimum, in the minimiser's own program: the parameters
    (SI) and each flight's launch C_D and C_L with their Jacobian in ``u``."""
    theta, shared = problem.unpack(u)
    if isinstance(problem.model, Aero):
        coef, coef_jac = _launch_coefficients(u, problem), jax.jacfwd(_launch_coefficients)(
            u, problem)
    else:
        coef = coef_jac = None
    return theta, shared, coef, coef_jac


def _minimise_lm_unjitted(u0, problem: _Problem, max_iterations: int):
    """Levenberg-Marquardt on the weighted residuals, in one ``lax.while_loop``.

    Each trial point's residuals and Jacobian come from one forward-mode pass
    (``jax.jacfwd`` with the residuals as auxiliary output), so the loop holds one copy of
    the integrator and its tangents; the damping is Marquardt's (a multiple of the diagonal
    of ``J^T J``, invariant to the parameters' units), raised after a rejected step and
    lowered after a good one (Nielsen's rule).
    """
    def linearise(u):
        jac, r = jax.jacfwd(lambda v: (problem.residuals(v),) * 2, has_aux=True)(u)
        return r, jac

    r0, j0 = linearise(u0)

    def step(carry):
        u, r, jac, lam, nu, i, _, _ = carry
        grad = jac.T @ r
        hessian = jac.T @ jac
        diag = jnp.maximum(jnp.diag(hessian), LM_DIAGONAL_FLOOR * jnp.max(jnp.diag(hessian)))
        delta = jnp.linalg.solve(hessian + lam * jnp.diag(diag), -grad)
        r_new, jac_new = linearise(u + delta)
        cost, cost_new = 0.5 * jnp.sum(r * r), 0.5 * jnp.sum(r_new * r_new)
        predicted = -(delta @ grad) - 0.5 * delta @ hessian @ delta
        rho = (cost - cost_new) / jnp.maximum(predicted, 1e-300)
        accept = (cost_new < cost) & jnp.isfinite(cost_new)
        lam_next = jnp.where(accept, lam * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3),
                             lam * nu)
        nu_next = jnp.where(accept, 2.0, 2.0 * nu)
        small = predicted <= LM_TOLERANCE * jnp.maximum(cost, 1e-300)
        return (jnp.where(accept, u + delta, u), jnp.where(accept, r_new, r),
                jnp.where(accept, jac_new, jac), lam_next, nu_next, i + 1,
                (accept & small) | (lam_next > 1e16), jnp.sqrt(jnp.sum(grad * grad)))

    def cond(carry):
        return (carry[5] < max_iterations) & ~carry[6]

    init = (u0, r0, j0, jnp.asarray(1e-3, u0.dtype), jnp.asarray(2.0, u0.dtype),
            jnp.asarray(0), jnp.asarray(False), jnp.asarray(jnp.inf, u0.dtype))
    u, r, jac, _, _, iterations, done, gnorm = jax.lax.while_loop(cond, step, init)
    return (u, iterations, done, r, jac), _finish(u, problem)


_minimise_lm = eqx.filter_jit(_minimise_lm_unjitted)


@eqx.filter_jit
def _minimise(u0, problem: _Problem, max_iterations: int):
    optimiser = optax.lbfgs(memory_size=20,
                            linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=40))
    loss = lambda u: _loss(u, problem)  # noqa: E731
    value_and_grad = optax.value_and_grad_from_state(loss)

    def step(carry):
        u, state, i, _, _ = carry
        value, grad = value_and_grad(u, state=state)
        updates, state = optimiser.update(grad, state, u, value=value, grad=grad,
                                          value_fn=loss)
        u_next = optax.apply_updates(u, updates)
        return u_next, state, i + 1, value, optax.tree.norm(grad)

    def cond(carry):
        _, _, i, value, gnorm = carry
        return (i < max_iterations) & ((i == 0) | (gnorm > GRADIENT_TOLERANCE
                                                   * jnp.maximum(1.0, value)))

    init = (u0, optimiser.init(u0), jnp.asarray(0), jnp.asarray(jnp.inf, u0.dtype),
            jnp.asarray(jnp.inf, u0.dtype))
    u, _, iterations, _, gnorm = jax.lax.while_loop(cond, step, init)
    r = problem.residuals(u)
    jac = jax.jacfwd(problem.residuals)(u)
    return (u, iterations, gnorm, r, jac), _finish(u, problem)


def _initial_state(track: Track, model: AbstractModel) -> np.ndarray:
    """A starting point: launch position and velocity from a quadratic fit to the first
    0.15 s, and the spin whose Magnus force explains the curvature of the first 0.5 s.

    The acceleration of a quadratic fit, less gravity and less its part along the velocity
    (drag), is the Magnus acceleration ``(rho A / 2m) C_L v^2``, perpendicular to the spin:
    its direction gives the spin axis, the inverse of the model's lift law at that C_L the
    spin ratio. Without it the search starts at no spin, where cl_scale and the spin trade
    off freely, and can stop in a worse minimum.
    """
    t = track.t_s - track.t_s[0]

    def quadratic(duration):
        n = int(max(6, min(t.size, np.searchsorted(t, duration) + 1)))
        basis = np.stack([np.ones(n), t[:n], 0.5 * t[:n] ** 2], axis=1)
        coef, *_ = np.linalg.lstsq(basis, track.position_m[:n], rcond=None)
        return coef

    p0, v0, _ = quadratic(0.15)
    speed = float(np.linalg.norm(v0))
    elevation = math.asin(max(-1.0, min(1.0, v0[2] / max(speed, 1e-9))))
    to_goal = -p0[:2] / max(np.linalg.norm(p0[:2]), 1e-9)
    h = v0[:2] / max(np.linalg.norm(v0[:2]), 1e-9)
    # The inverse of kickopt.launch_direction: h is to_goal turned clockwise by the azimuth.
    azimuth = math.atan2(to_goal[1] * h[0] - to_goal[0] * h[1],
                         to_goal[0] * h[0] + to_goal[1] * h[1])
    spin = np.zeros(3)
    if isinstance(model, Aero) and isinstance(model.lift, SaturatingLift) and speed > 1.0:
        _, v_mid, accel = quadratic(0.5)
        v_hat = v_mid / max(np.linalg.norm(v_mid), 1e-9)
        magnus = accel + np.array([0.0, 0.0, float(model.gravity_mps2)])
        magnus = magnus - np.dot(magnus, v_hat) * v_hat
        k = float(model.drag_factor_per_m) * float(model.cl_scale)
        c_l = np.linalg.norm(magnus) / max(k * np.dot(v_mid, v_mid), 1e-9)
        c_max, s_half = float(model.lift.c_max), float(model.lift.s_half)
        if 1e-4 < c_l < 0.9 * c_max:
            ratio = s_half * c_l / (c_max - c_l)
            axis = np.cross(v_hat, magnus / np.linalg.norm(magnus))
            omega = axis * ratio * np.linalg.norm(v_mid) / float(model.radius_m)
            # In the launch frame: sidespin about z, topspin about z x v_h, riflespin about v.
            ce, se = math.cos(elevation), math.sin(elevation)
            direction = np.array([ce * h[0], ce * h[1], se])
            frame = np.stack([[0.0, 0.0, 1.0], [-h[1], h[0], 0.0], direction], axis=1)
            spin = np.linalg.solve(frame, omega)
            spin[2] = 0.0  # riflespin: no force, not seen
    return np.asarray([p0[0], p0[1], p0[2], speed, elevation, azimuth, *spin])


class FitResult(NamedTuple):
    """A model fit.

    Attributes:
        tracks: per flight, ``{name: {"value", "sigma"}}`` of its kick parameters (user
            units) with its ``name``, ``samples`` and ``residual_rms_m``.
        shared: ``{name: {"value", "sigma"}}`` of the model parameters.
        model: the fitted model.
        residual_rms_m: RMS of the 3-D position residuals over all samples, m.
        residual_rms_horizontal_m, residual_rms_vertical_m: per coordinate: the RMS of the
            x and y residuals together, and of z, m.
        noise_estimate_m: the residuals' standard deviation per coordinate and degree of
            freedom, m: the measurement noise, if the model fits.
        chi2_per_dof: weighted residual sum of squares per degree of freedom when the
            measurement noise is known (about 1 for a model that fits), else NaN.
        runs_z: the Wald-Wolfowitz runs statistic of the residual signs along each track
            (about N(0, 1) for noise; strongly negative for a systematic misfit).
        iterations: iterations of the method.
        converged: whether it met its tolerance.
        covariance: of the free parameters in user units, ``(F, F)``.
        free_names: their names (``track k: name`` for per-flight ones).
        correlations: the strongest correlations between free parameters.
        residuals_m: per flight, ``(N, 3)`` residuals (model - measurement), m.
        free: what was fitted.
    """

    tracks: list[dict]
    shared: dict
    model: AbstractModel
    residual_rms_m: float
    residual_rms_horizontal_m: float
    residual_rms_vertical_m: float
    noise_estimate_m: float
    chi2_per_dof: float
    runs_z: float
    iterations: int
    converged: bool
    covariance: np.ndarray
    free_names: list[str]
    correlations: list[dict]
    residuals_m: list[np.ndarray]
    free: tuple[str, ...]


def _runs_z(signs: Sequence[np.ndarray]) -> float:
    """Wald-Wolfowitz runs test over several sequences of residual signs (pooled)."""
    runs = expected = variance = 0.0
    for s in signs:
        s = s[s != 0]
        n_pos, n_neg = float(np.sum(s > 0)), float(np.sum(s < 0))
        n = n_pos + n_neg
        if n_pos == 0 or n_neg == 0:
            continue
        runs += 1 + np.sum(s[1:] != s[:-1])
        mu = 2 * n_pos * n_neg / n + 1
        expected += mu
        variance += (mu - 1) * (mu - 2) / (n - 1)
    return float((runs - expected) / math.sqrt(variance)) if variance > 0 else math.nan


def fit(
    tracks: Sequence[Track],
    model: AbstractModel,
    *,
    free: Sequence[str] | None = None,
    noise_m: float | None = None,
    method: str = "lm",
    max_iterations: int | None = None,
) -> FitResult:
    """Fit launch states, spins and the model's scale factors to measured tracks.

    Arguments:
        tracks: the flights (:func:`read_tracks`).
        model: the model to fit (its other fields are held; ``cd_scale``, ``cl_scale`` and
            the drag-crisis speed start from its values).
        free: which quantities to fit, from :data:`FREE_CHOICES` (per-flight ones apply to
            every flight); default :data:`DEFAULT_FREE_ONE` for one flight (``cl_scale``
            held: one flight cannot separate it from the spin), :data:`DEFAULT_FREE` for
            several.
        noise_m: the measurement noise (standard deviation per coordinate, m), if known;
            a track's own ``sigma_m`` column wins.
        method: ``"lm"`` (Levenberg-Marquardt, the default: it measures faster, see
            benchmarks/README.md, "Model fit") or ``"lbfgs"`` (optax's L-BFGS).
        max_iterations: iteration limit (default 200 for LM, 2000 for L-BFGS).

    Returns:
        The :class:`FitResult`.
    """
    if free is None:
        free = DEFAULT_FREE_ONE if len(tracks) == 1 else DEFAULT_FREE
    bad = [f for f in free if f not in FREE_CHOICES]
    if bad or not free:
        raise ValueError(f"--free {','.join(free)!r}: choose from {','.join(FREE_CHOICES)}")
    shared_names = [p[0] for p in MODEL_PARAMETERS]
    if not isinstance(model, Aero) and any(f in shared_names for f in free):
        raise ValueError(f"model {model.name} has no scale factors to fit: use the aero model "
                         "or fit the launch state only")
    if not tracks:
        raise ValueError("no tracks to fit")
    track_free = tuple(i for i, p in enumerate(TRACK_PARAMETERS) if p[0] in free)
    shared_free = tuple(i for i, p in enumerate(MODEL_PARAMETERS) if p[0] in free)
    num_free = len(track_free) * len(tracks) + len(shared_free)
    samples = sum(tr.t_s.size for tr in tracks)
    if 3 * samples <= num_free:
        raise ValueError(f"{samples} samples cannot determine {num_free} parameters")
    n_max = max(tr.t_s.size for tr in tracks)
    times = np.zeros((len(tracks), n_max))
    measured = np.zeros((len(tracks), n_max, 3))
    weights = np.zeros((len(tracks), n_max))
    longest = 0.0
    for k, tr in enumerate(tracks):
        n = tr.t_s.size
        times[k, :n], times[k, n:] = tr.t_s, tr.t_s[-1]
        measured[k, :n], measured[k, n:] = tr.position_m, tr.position_m[-1]
        sigma = tr.sigma_m if tr.sigma_m is not None else np.full(n, noise_m or NOMINAL_NOISE_M)
        weights[k, :n] = 1.0 / sigma
        longest = max(longest, float(np.max(np.diff(tr.t_s))))
    substeps = max(1, math.ceil(longest / MAX_STEP_S - 1e-9))
    shared0 = [float(model.cd_scale), float(model.cl_scale),
               float(model.drag.crisis_speed_mps) if hasattr(model.drag, "crisis_speed_mps")
               else 12.19] if isinstance(model, Aero) else [1.0, 1.0, 12.19]
    arr = lambda v: jax.device_put(np.asarray(v, float))  # noqa: E731
    problem = _Problem(arr([_initial_state(tr, model) for tr in tracks]), arr(shared0), arr(times),
                       arr(measured), arr(weights), model, track_free, shared_free, substeps)
    if method not in METHODS:
        raise ValueError(f"method {method!r}: choose from {', '.join(METHODS)}")
    u0 = arr(np.zeros(num_free))
    if method == "lm":
        args = (u0, problem, max_iterations or LM_ITERATIONS)
        # In the CLI an exported program on disk: a warm fit neither traces nor compiles.
        (u, iterations, done, r, jac), finish = (
            _programs.call("fit-lm", _minimise_lm_unjitted, *args) if _programs.enabled()
            else _minimise_lm(*args))
        converged = bool(done)
    else:
        (u, iterations, gnorm, r, jac), finish = _minimise(u0, problem,
                                                           max_iterations or MAX_ITERATIONS)
        converged = None
    u, r, jac = np.asarray(u), np.asarray(r), np.asarray(jac)
    theta, shared, coef, coef_jac = (None if a is None else np.asarray(a) for a in finish)
    fitted = model
    if isinstance(model, Aero):
        fitted = dataclasses.replace(
            model, cd_scale=float(shared[0]), cl_scale=float(shared[1]),
            drag=(dataclasses.replace(model.drag, crisis_speed_mps=float(shared[2]))
                  if isinstance(model.drag, GoffCarreDrag) else model.drag))

    # Gauss-Newton covariance of the optimiser's variables, then in user units.
    valid = np.repeat(weights.reshape(-1) > 0, 3)
    dof = max(1, int(valid.sum()) - num_free)
    chi2 = float(np.sum(r * r) / dof)
    known_noise = noise_m is not None or any(tr.sigma_m is not None for tr in tracks)
    s2 = 1.0 if known_noise else chi2
    eigval, eigvec = np.linalg.eigh(jac.T @ jac)
    keep = eigval > SINGULAR_RATIO * max(float(eigval.max()), 1e-300)
    cov_u = (eigvec[:, keep] / eigval[keep]) @ eigvec[:, keep].T * s2
    unresolved = np.abs(eigvec[:, ~keep]).max(axis=1) > 1e-3 if (~keep).any() else np.zeros(
        num_free, bool)
    to_user = []
    free_names = []
    for k in range(len(tracks)):
        for i in track_free:
            p = TRACK_PARAMETERS[i]
            to_user.append(p[3] / p[2])
            free_names.append(f"track {k}: {p[0]}")
    for i in shared_free:
        p = MODEL_PARAMETERS[i]
        to_user.append(p[3] / p[2])
        free_names.append(p[0])
    to_user = np.asarray(to_user)
    cov = cov_u * np.outer(to_user, to_user)
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    sigma[unresolved] = np.inf

    residuals_m, out_tracks = [], []
    position = 0
    for k, tr in enumerate(tracks):
        n = tr.t_s.size
        w = weights[k, :n, None]
        res = r.reshape(len(tracks), n_max, 3)[k, :n] / w
        residuals_m.append(res)
        row = {"name": tr.name, "samples": n,
               "residual_rms_m": float(np.sqrt(np.mean(np.sum(res * res, axis=1))))}
        for i, p in enumerate(TRACK_PARAMETERS):
            value = float(theta[k, i] / p[2])
            if i in track_free:
                row[p[0]] = {"value": value, "sigma": float(sigma[position])}
                position += 1
            elif p[0] != "riflespin_rps" or value != 0.0:
                row[p[0]] = {"value": value, "sigma": 0.0}
        out_tracks.append(row)
    out_shared = {}
    for i, p in enumerate(MODEL_PARAMETERS):
        if not isinstance(model, Aero):
            break
        value = float(shared[i] / p[2])
        if i in shared_free:
            out_shared[p[0]] = {"value": value, "sigma": float(sigma[position])}
            position += 1
        else:
            out_shared[p[0]] = {"value": value, "sigma": 0.0}
    if isinstance(model, Aero):
        # The drag and lift coefficients at launch are what the tracks determine best (the
        # scale factors and the spin trade off against each other): with their sigmas.
        for k, row in enumerate(out_tracks):
            cov_c = coef_jac[k] @ cov_u @ coef_jac[k].T
            for i, name in enumerate(("drag_coefficient_launch", "lift_coefficient_launch")):
                row[name] = {"value": float(coef[k, i]),
                             "sigma": float(math.sqrt(max(cov_c[i, i], 0.0)))}
    all_res = np.concatenate(residuals_m)
    d = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(d, d)
    pairs = [{"a": free_names[i], "b": free_names[j], "correlation": float(corr[i, j])}
             for i in range(num_free) for j in range(i + 1, num_free)
             if np.isfinite(corr[i, j]) and abs(corr[i, j]) >= 0.9]
    pairs.sort(key=lambda c: -abs(c["correlation"]))
    signs = [np.sign(res[:, c]) for res in residuals_m for c in range(3)]
    return FitResult(
        tracks=out_tracks, shared=out_shared, model=fitted,
        residual_rms_m=float(np.sqrt(np.mean(np.sum(all_res ** 2, axis=1)))),
        residual_rms_horizontal_m=float(np.sqrt(np.mean(all_res[:, :2] ** 2))),
        residual_rms_vertical_m=float(np.sqrt(np.mean(all_res[:, 2] ** 2))),
        noise_estimate_m=float(np.sqrt(np.sum(all_res ** 2) / dof)),
        chi2_per_dof=chi2 if known_noise else math.nan,
        runs_z=_runs_z(signs), iterations=int(iterations),
        converged=converged if converged is not None else bool(
            float(gnorm) <= GRADIENT_TOLERANCE * max(1.0, 0.5 * float(np.sum(r * r)))),
        covariance=cov, free_names=free_names, correlations=pairs[:10],
        residuals_m=residuals_m, free=tuple(free),
    )


def simulate_track(
    kick: Kick, position_m, model: AbstractModel, times_s: np.ndarray,
) -> np.ndarray:
    """Noise-free ball-centre positions of a kick at the given times (for tests and
    benchmarks: the same integration as the fit).

    Arguments:
        kick: the kick (SI).
        position_m: launch position (3,), m.
        model: the model.
        times_s: sample times from launch (the first is 0), s.

    Returns:
        ``(N, 3)`` positions, m.
    """
    times = np.asarray(times_s, float)
    substeps = max(1, math.ceil(float(np.max(np.diff(times))) / MAX_STEP_S - 1e-9))
    y0 = launch_state(Kick(*(jnp.asarray(v, dtype=float) for v in kick)),
                      jnp.asarray(position_m, dtype=float))
    return np.asarray(_track_program(model, y0, jax.device_put(times), substeps))


@eqx.filter_jit
def _track_program(model, y0, times, substeps):
    return track_positions(model, y0, times, substeps)
