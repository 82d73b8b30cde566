"""The judge's track fit: ``kickopt``'s physics fitted to the ball's images, with optax.

A segment of the track (the ball between two contacts) is one solution of a motion model:
``kickopt``'s ``aero`` model in the air, :class:`~vision._motion.RollingBall` on the ground.
Its unknowns are the state at the segment's first observation — position and velocity, and
in the air the spin (whose Magnus force bends the path) — and on the ground the rolling
resistance. They are fitted to every camera's observations at their own frame times (so
cameras need not be synchronised, and one camera is enough, with the ball's apparent size
as the measure of depth): the model is integrated with ``kickopt``'s RK4, evaluated at each
observation time on the step's cubic Hermite interpolant, projected through OpenCV's camera
model (:func:`~vision._camera.project_jax`) and compared with the measured centre and radius
in pixels. The loss is a Huber loss of the residuals (an occasional wrong blob pulls
linearly, not quadratically) plus weak priors, minimised by optax's L-BFGS with its zoom line
search inside one ``jax.lax.while_loop``. The covariance of the unknowns is the Gauss-Newton
one, ``s^2 (J^T W J + P)^-1`` with ``s^2`` the reduced chi-square when it exceeds one (a model
that fits worse than the noise says reports a wider uncertainty, not a false precision).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Bool, Float, Int

from kickopt._integrate import RK4, Events
from kickopt._models import Aero

from ._camera import padded_distortion, project_jax
from ._motion import ROLLING_RESISTANCE, RollingBall

# Scaled unknowns: position (m), velocity / 10 (m/s), spin / 50 (rad/s), so that a unit
# step in each is of a similar effect on a ball near the goal.
VELOCITY_SCALE = 10.0
SPIN_SCALE = 50.0
# Spin prior: N(0, (30 rad/s)^2) per component (about 5 rev/s): a kicked ball rarely spins
# faster (Asai et al. 2007 measured up to about 10 rev/s on curled kicks), and the spin about
# the flight direction has no force to be seen by.
SPIN_PRIOR_RADPS = 30.0
# Rolling resistance: 0.1 ± 0.05 (see vision._motion).
ROLLING_PRIOR = 0.05
HUBER_DELTA = 3.0
# The measured/true radius of a followed ball over a segment: its median runs 0.75-0.9 by
# frame rate (benchmarks/README.md, the detector lines); mean and 1 sigma of the prior that
# holds the common factor when a segment's sizes hardly constrain it.
RADIUS_FACTOR_PRIOR = (0.85, 0.2)
# A blob centre's bias, the same in every frame of one camera over a segment, as a fraction
# of the ball's radius (1 sigma per image axis): the followed ball's centres in the air are
# pulled towards its lit side by a median 0.015-0.023 radii per camera and clip, RMS
# 0.039-0.055 and up to 0.133 along the light, 0.018 across it: 0.036 per image axis over
# the 119 cameras and clips of the 2cam-240 plan on both rigs (benchmarks/centre_bias.py;
# benchmarks/README.md, Round 10). The fits leave the frame-to-frame scatter (0.4-1.2 px
# RMS) to the covariance; no number of frames averages a bias out. (Shading scales with the
# ball's image, so the bias with its radius.)
CENTRE_BIAS_RADII = 0.036
# A blob that is a part of the ball (the rest shaded into grass of its colour, dark panels,
# the white line behind it, a block of compression attached) has its centre off by a share
# of the part it misses, the same way frame after frame (the light, the line and the view
# change slowly): on 9 clips of the stress looks, the 61 camera-segments whose blobs miss
# 0.1 of the radius or more are off by a median 0.51 of the blobs' median deficit
# (1 - radius / true radius), 10-90 %: 0.15-0.94. Per image axis, a share
# ``PART_BIAS_SHARE`` of the deficit below ``WHOLE_BLOB_RATIO`` of the ball's radius (what a
# whole ball's blob reads: the threshold eats its blurred rim, 0.89 median on the 2cam-240
# plan). The share is below the median offset: 0.4 already leaves the line rig's clearance
# from 3 cm short, its estimate right, `uncertain`, and 0.5 the stress stop 5 cm over; what
# 0.3 leaves uncovered is measured in benchmarks/README.md ("Partly seen balls").
PART_BIAS_SHARE = 0.3
WHOLE_BLOB_RATIO = 0.9
# A ball on the ground is darkest where it meets the grass (its own shadow below the
# terminator and the ground's occlusion of the sky), in every camera, so every camera's
# centres of a roll or a ball at rest sit low in the same way: the ball's centres read as if
# it were that much lower (26 mm, 0.24 of the radius, on the bright stop 4 cm over,
# benchmarks/README.md "A ball on the ground reads low"). Held at the radius the path would
# turn that into depth along the cameras' rays; the rolling fit solves for it where two
# cameras see the ball (one camera cannot tell it from depth), with a prior of 1 sigma a
# quarter of the radius: a ball whose lower half is lost altogether reads 4/(3 pi) = 0.42
# of the radius high (the half-disc's centroid), about 1.7 sigma.
APPARENT_HEIGHT_PRIOR_RADII = 0.25
# A ``height_prior_m`` at or under this holds the apparent height at the ball's.
HELD_HEIGHT_M = 1e-3
# The starting velocity's prior where none is given, m/s: none in effect (the position's, in
# the scaled unknowns, is as wide).
NO_SPEED_PRIOR_MPS = 1e4


def centre_bias_px(radius_px, expected_radius_px):
    """A blob centre's bias (1 sigma per image axis, px) from its radius and the ball's.

    :data:`CENTRE_BIAS_RADII` of its radius (shading), or for a part of the ball
    :data:`PART_BIAS_SHARE` of what it misses of a whole ball's blob, the larger."""
    r = np.asarray(radius_px, float)
    missing = WHOLE_BLOB_RATIO * np.asarray(expected_radius_px, float) - r
    return np.maximum(CENTRE_BIAS_RADII * r, PART_BIAS_SHARE * missing)


class CameraStack(NamedTuple):
    """Camera parameters stacked for the fit (one row per camera)."""

    rotation: Float[Array, "C 3 3"]
    tvec: Float[Array, "C 3"]
    K: Float[Array, "C 3 3"]
    dist: Float[Array, "C 8"]

    @classmethod
    def from_cameras(cls, cameras) -> CameraStack:
        """Stack calibrated cameras."""
        put = jax.device_put
        return cls(put(np.stack([c.R for c in cameras])), put(np.stack([c.tvec for c in cameras])),
                   put(np.stack([c.K for c in cameras])),
                   put(np.stack([padded_distortion(c) for c in cameras])))


class Observations(NamedTuple):
    """Image observations of one segment, padded to a fixed size (``mask`` marks real ones).

    Attributes:
        camera: camera index of each observation.
        t_s: time since the segment's reference time, s.
        uv_px: measured centre, px.
        sigma_px: its standard error, px.
        radius_px: measured radius, px.
        sigma_radius_px: its standard error, px (``inf``: not used).
        mask: real observations.
        spin_prior_radps: the spin prior's standard deviation, rad/s (scalar; small for one
            camera, whose scale comes from gravity alone, which a free Magnus force mimics).
        knot_t_s: ``(2,)`` times of the contacts that began and ended the segment (since the
            reference time), s.
        knot_m: ``(2, 3)`` where the ball was then, by the neighbouring segments' fits, m.
        knot_whiten: ``(2, 3, 3)`` the inverses of the Cholesky factors of their covariances
            (zero: no knot), 1/m.
        bias_px: each centre's bias, the same in every frame of its camera (1 sigma per
            image axis), px: :data:`CENTRE_BIAS_RADII` of its radius unless given.
        height_prior_m: rolling fits only: the prior's 1 sigma of the height the centres
            read above (or below) the ball's, m (scalar; small: held at the ball's).
        speed_prior_mps: the prior's 1 sigma of each component of the starting velocity
            (zero mean), m/s (scalar; the default, :data:`NO_SPEED_PRIOR_MPS`, none in
            effect): the fastest a ball can go where the images leave a direction free.
    """

    camera: Int[Array, " M"]
    t_s: Float[Array, " M"]
    uv_px: Float[Array, "M 2"]
    sigma_px: Float[Array, " M"]
    radius_px: Float[Array, " M"]
    sigma_radius_px: Float[Array, " M"]
    mask: Bool[Array, " M"]
    spin_prior_radps: Float[Array, ""]
    knot_t_s: Float[Array, " 2"]
    knot_m: Float[Array, "2 3"]
    knot_whiten: Float[Array, "2 3 3"]
    bias_px: Float[Array, " M"]
    height_prior_m: Float[Array, ""]
    speed_prior_mps: Float[Array, ""]


class FitResult(NamedTuple):
    """A fitted segment.

    Attributes:
        theta: the scaled unknowns (see :func:`initial_state`).
        covariance: their covariance.
        cost: final loss.
        chi2: sum of squared residuals of the real observations.
        dof: degrees of freedom (residuals minus unknowns).
        iterations: L-BFGS iterations used.
        grid_t_s: ``(N+1,)`` integration grid (from the reference time), s.
        grid_state: ``(N+1, 9)`` the fitted state on the grid.
        grid_rate: ``(N+1, 9)`` its time derivative.
        grid_jacobian: ``(N+1, 9, 9)`` d(state)/d(theta) on the grid.
        residuals: ``(M, 3)`` normalised residuals (u, v, radius) of each observation.
        bias_covariance: the unknowns' covariance from a constant offset of each camera's
            centres (``Observations.bias_px`` per image axis), which no number of frames
            averages out; not in ``covariance``.
    """

    theta: Float[Array, " 9"]
    covariance: Float[Array, "9 9"]
    cost: Float[Array, ""]
    chi2: Float[Array, ""]
    dof: Float[Array, ""]
    iterations: Int[Array, ""]
    grid_t_s: Float[Array, " N"]
    grid_state: Float[Array, "N 9"]
    grid_rate: Float[Array, "N 9"]
    grid_jacobian: Float[Array, "N 9 9"]
    residuals: Float[Array, "M 3"]
    bias_covariance: Float[Array, "9 9"]


def _hermite(s, h, y0, f0, y1, f1):
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * f0
            + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * h * f1)


class TrackFitter(eqx.Module):
    """Fits one motion model to a segment's observations.

    Attributes:
        rolling: fit the ball rolling on the ground (else flying with ``aero``).
        step_s: RK4 step, s.
        num_steps: steps of the grid (its span is ``num_steps * step_s``).
        max_iterations: L-BFGS iterations at most.
    """

    rolling: bool = eqx.field(static=True)
    step_s: float = eqx.field(static=True)
    num_steps: int = eqx.field(static=True)
    max_iterations: int = eqx.field(static=True, default=60)
    method: str = eqx.field(static=True, default="lm")

    @property
    def span_s(self) -> float:
        """The grid's span, s."""
        return self.num_steps * self.step_s

    def _state0(self, theta, aero: Aero):
        p = theta[0:3]
        v = theta[3:6] * VELOCITY_SCALE
        if self.rolling:
            r = aero.radius_m
            v = v * jnp.asarray([1.0, 1.0, 0.0])
            p = jnp.stack([p[0], p[1], jnp.asarray(r, p.dtype)])
            spin = jnp.stack([-v[1], v[0], jnp.zeros_like(v[0])]) / r
            return jnp.concatenate([p, v, spin])
        return jnp.concatenate([p, v, theta[6:9] * SPIN_SCALE])

    def _model(self, theta, aero: Aero):
        if self.rolling:
            mu = ROLLING_RESISTANCE + ROLLING_PRIOR * theta[6]
            return RollingBall.like(aero, rolling_resistance=mu)
        return aero

    def trajectory(self, theta, aero: Aero):
        """The fitted state and its rate on the grid ``k * step_s``, ``k = 0..num_steps``."""
        y0 = self._state0(theta, aero)
        model = self._model(theta, aero)
        integrator = RK4(step_s=self.step_s, t_max_s=self.span_s)
        events = Events(planes=jnp.asarray([[0.0, 1.0, 0.0, 0.0]], y0.dtype),
                        ground_z_m=jnp.asarray(-1e9, y0.dtype))
        sol = integrator.solve(model, y0, events, save_samples=True)
        grid = jnp.concatenate([y0[None], sol.samples[: self.num_steps]])
        rate = jax.vmap(lambda y: model.vector_field(0.0, y))(grid)
        return grid, rate

    def _residuals(self, theta, aero, cams: CameraStack, obs: Observations):
        return self._residuals_and_grid(theta, aero, cams, obs)[0]

    def _residuals_and_grid(self, theta, aero, cams: CameraStack, obs: Observations):
        grid, rate = self.trajectory(theta, aero)
        h = self.step_s
        k = jnp.clip(jnp.floor(obs.t_s / h).astype(jnp.int32), 0, self.num_steps - 1)
        s = (obs.t_s - k * h) / h
        state = jax.vmap(_hermite, in_axes=(0, None, 0, 0, 0, 0))(
            s, h, grid[k], rate[k], grid[k + 1], rate[k + 1])
        pos = state[:, :3]
        if self.rolling:
            # The centres' apparent height above the ball's (theta[2], unused by the roll).
            pos = pos.at[:, 2].add(jnp.where(obs.height_prior_m > HELD_HEIGHT_M, theta[2], 0.0))

        def one(p, c):
            uv = project_jax(p[None], cams.rotation[c], cams.tvec[c], cams.K[c],
                             cams.dist[c])[0]
            depth = jnp.dot(cams.rotation[c][2], p) + cams.tvec[c][2]
            focal = 0.5 * (cams.K[c][0, 0] + cams.K[c][1, 1])
            return uv, focal * aero.radius_m / jnp.maximum(depth, 1e-3)

        uv, radius = jax.vmap(one)(pos, obs.camera)
        r_uv = (obs.uv_px - uv) / obs.sigma_px[:, None]
        finite_r = jnp.isfinite(obs.sigma_radius_px)
        sig_r = jnp.where(finite_r, obs.sigma_radius_px, 1.0)
        # A blob's radius is biased by the same factor in every frame of a segment (shading,
        # blur and compression shrink it by 10-25 %: benchmarks/README.md), so the sizes give
        # the ratios of the depths well but their scale only loosely: the common factor is
        # solved for (least squares, shrunk towards its typical value) and only the scatter
        # about it is a residual. The scale along the rays is then gravity's (in the air) or
        # the ground's (rolling).
        w_r = jnp.where(finite_r & obs.mask, 1.0 / sig_r**2, 0.0)
        size_factor = ((jnp.sum(w_r * obs.radius_px * radius)
                        + RADIUS_FACTOR_PRIOR[0] / RADIUS_FACTOR_PRIOR[1] ** 2)
                       / (jnp.sum(w_r * radius * radius) + 1.0 / RADIUS_FACTOR_PRIOR[1] ** 2))
        r_rad = jnp.where(finite_r, (obs.radius_px - size_factor * radius) / sig_r, 0.0)
        res = jnp.concatenate([r_uv, r_rad[:, None]], axis=1)
        return jnp.where(obs.mask[:, None], res, 0.0), grid, rate

    def _knot(self, grid, rate, obs: Observations):
        # A contact moves the ball's velocity, not its position: the segment starts where
        # the previous one ended, and ends where the next one starts (whitened residuals;
        # zero without a knot).
        h = self.step_s

        def one(t, m, whiten):
            k = jnp.clip(jnp.floor(t / h).astype(jnp.int32), 0, self.num_steps - 1)
            s = (t - k * h) / h
            p = _hermite(s, h, grid[k], rate[k], grid[k + 1], rate[k + 1])[:3]
            return whiten @ (p - m)

        return jax.vmap(one)(obs.knot_t_s, obs.knot_m, obs.knot_whiten).ravel()

    def _prior(self, theta, obs: Observations):
        if self.rolling:
            # Unused unknowns pinned at zero; the rolling resistance as its prior says, and
            # the centres' apparent height as ``height_prior_m`` says.
            v = obs.speed_prior_mps / VELOCITY_SCALE
            sig = jnp.asarray([1e3, 1e3, 1.0, 1e3, 1e3, 1e-3, 1.0, 1e-3, 1e-3], theta.dtype)
            sig = sig.at[2].set(obs.height_prior_m).at[3].set(v).at[4].set(v)
        else:
            s = obs.spin_prior_radps / SPIN_SCALE
            v = obs.speed_prior_mps / VELOCITY_SCALE
            sig = jnp.concatenate([jnp.full(3, 1e3, theta.dtype), jnp.full(3, v, theta.dtype),
                                   jnp.full(3, s, theta.dtype)])
        return theta / sig

    def loss(self, theta, aero, cams, obs):
        """Huber loss of the residuals plus the priors' (and the knot's) squares."""
        res, grid, rate = self._residuals_and_grid(theta, aero, cams, obs)
        a = jnp.abs(res)
        huber = jnp.where(a <= HUBER_DELTA, 0.5 * res * res, HUBER_DELTA * (a - 0.5 * HUBER_DELTA))
        return (jnp.sum(huber) + 0.5 * jnp.sum(self._prior(theta, obs) ** 2)
                + 0.5 * jnp.sum(self._knot(grid, rate, obs) ** 2))

    def _levenberg_marquardt(self, theta0, aero, cams, obs):
        # Gauss-Newton on the IRLS-weighted residuals with Levenberg-Marquardt damping. Each
        # iteration's forward-mode derivatives also carry the grid's, so the solution's
        # sensitivities come from the loop (at its last evaluated point: converged, the step
        # after it changes the cost by less than a part in 10^7). The derivatives are taken
        # where a step was accepted: a rejected one is retried from the same point with more
        # damping (near a minimum, nearly half of the 60 iterations of a ball at rest fitted
        # in the air: its fit's CPU 0.4-0.6 of differentiating at every iteration, the same
        # numbers bit for bit; benchmarks/README.md).
        def evaluate(th):
            res, grid, rate = self._residuals_and_grid(th, aero, cams, obs)
            stacked = jnp.concatenate([res.ravel(), self._knot(grid, rate, obs),
                                       self._prior(th, obs)])
            return (stacked, grid), (stacked, res, grid, rate)

        def primal(th):
            res, grid, rate = self._residuals_and_grid(th, aero, cams, obs)
            return jnp.concatenate([res.ravel(), self._knot(grid, rate, obs),
                                    self._prior(th, obs)])

        def robust_cost(r):
            a = jnp.abs(r)
            return jnp.sum(jnp.where(a <= HUBER_DELTA, 0.5 * r * r,
                                     HUBER_DELTA * (a - 0.5 * HUBER_DELTA)))

        def cond(carry):
            it, progress = carry[2], carry[4]
            return (it < self.max_iterations) & (progress > 1e-7)

        def body(carry):
            theta, lam, it, cost, _, _ = carry
            (jac, j_grid), (r, res, grid, rate) = jax.jacfwd(evaluate, has_aux=True)(theta)
            a = jnp.abs(r)
            w = jnp.where(a <= HUBER_DELTA, 1.0, HUBER_DELTA / jnp.maximum(a, 1e-12))
            jw = jac * w[:, None]
            hess = jac.T @ jw
            grad = jw.T @ r
            current = robust_cost(r)

            # Steps from theta with the damping raised until one lowers the cost: a rejected
            # step leaves theta as it was, so its derivatives serve the next try (each try
            # one iteration, as one step an iteration would count it).
            def trying(inner):
                _, _, it, _, progress, better = inner
                return (it < self.max_iterations) & (progress > 1e-7) & ~better

            def attempt(inner):
                lam, _, it, cost, _, _ = inner
                damped = hess + lam * (jnp.diag(jnp.diag(hess)) + 1e-9 * jnp.eye(9))
                step = -jnp.linalg.solve(damped, grad)
                new_cost = robust_cost(primal(theta + step))
                better = new_cost < current
                new_theta = jnp.where(better, theta + step, theta)
                lam = jnp.where(better, lam * 0.3, lam * 5.0)
                gain = (current - new_cost) / jnp.maximum(new_cost, 1e-12)
                progress = jnp.where(better, gain, 1.0)
                progress = jnp.where(lam > 1e8, 0.0, progress)
                return lam, new_theta, it + 1, jnp.minimum(new_cost, current), progress, better

            # (The first try always runs: the outer loop only starts an iteration below
            # the cap, with progress.)
            lam, new_theta, it, cost, progress, _ = jax.lax.while_loop(
                trying, attempt, (lam, theta, it, cost, jnp.asarray(1.0, theta.dtype),
                                  jnp.asarray(False)))
            last = (theta, jac, w, res, grid, rate, j_grid)
            return new_theta, lam, it, cost, progress, last

        m = obs.mask.shape[0]
        n_grid = self.num_steps + 1
        blank = (theta0, jnp.zeros((3 * m + 15, 9), theta0.dtype),
                 jnp.zeros((3 * m + 15,), theta0.dtype), jnp.zeros((m, 3), theta0.dtype),
                 jnp.zeros((n_grid, 9), theta0.dtype), jnp.zeros((n_grid, 9), theta0.dtype),
                 jnp.zeros((n_grid, 9, 9), theta0.dtype))
        init = (theta0, jnp.asarray(1e-3, theta0.dtype), jnp.asarray(0),
                jnp.asarray(jnp.inf, theta0.dtype), jnp.asarray(1.0, theta0.dtype), blank)
        _, _, iterations, _, _, last = jax.lax.while_loop(cond, body, init)
        return last, iterations

    def fit(self, theta0, aero: Aero, cams: CameraStack, obs: Observations) -> FitResult:
        """Minimise :meth:`loss` from ``theta0`` (jit this) and report the covariance."""
        loss = lambda th: self.loss(th, aero, cams, obs)  # noqa: E731
        opt = optax.lbfgs(memory_size=10)
        value_and_grad = optax.value_and_grad_from_state(loss)

        def cond(carry):
            _, _, it, gnorm, _ = carry
            return (it < self.max_iterations) & (gnorm > 1e-6)

        def body(carry):
            theta, state, it, _, _ = carry
            value, grad = value_and_grad(theta, state=state)
            updates, state = opt.update(grad, state, theta, value=value, grad=grad,
                                        value_fn=loss)
            theta = optax.apply_updates(theta, updates)
            return theta, state, it + 1, jnp.linalg.norm(grad), value

        if self.method == "lbfgs":
            init = (theta0, opt.init(theta0), jnp.asarray(0),
                    jnp.asarray(jnp.inf, theta0.dtype), jnp.asarray(0.0, theta0.dtype))
            theta, _, iterations, _, _ = jax.lax.while_loop(cond, body, init)

            def outputs(th):
                res, grid, rate = self._residuals_and_grid(th, aero, cams, obs)
                extra = jnp.concatenate([self._knot(grid, rate, obs), self._prior(th, obs)])
                return (res, grid, extra), (res, grid, rate)

            (j_res, j_grid, j_prior), (res, grid, rate) = jax.jacfwd(
                outputs, has_aux=True)(theta)
            jac = jnp.concatenate([j_res.reshape(-1, 9), j_prior.reshape(-1, 9)])
        else:
            last, iterations = self._levenberg_marquardt(theta0, aero, cams, obs)
            theta, jac, _, res, grid, rate, j_grid = last
        # Iteratively reweighted least squares weights of the Huber loss at the solution.
        m = res.size
        a = jnp.abs(res)
        w = jnp.where(a <= HUBER_DELTA, 1.0, HUBER_DELTA / jnp.maximum(a, 1e-12))
        jr = jac[:m] * jnp.sqrt(w).reshape(-1, 1)
        jp = jac[m:]
        info = jr.T @ jr + jp.T @ jp
        n_res = 2.0 * jnp.sum(obs.mask) + jnp.sum(obs.mask & jnp.isfinite(obs.sigma_radius_px))
        chi2 = jnp.sum(w * res * res)
        n_free = 6.0 if not self.rolling else 5.0 + (obs.height_prior_m > HELD_HEIGHT_M)
        dof = jnp.maximum(n_res - n_free, 1.0)
        scale = jnp.maximum(chi2 / dof, 1.0)
        info_inv = jnp.linalg.inv(info + 1e-12 * jnp.eye(9))
        covariance = scale * info_inv
        bias_covariance = _bias_covariance(info_inv, jr, w, cams, obs)
        a_res = jnp.abs(res)
        cost = jnp.sum(jnp.where(a_res <= HUBER_DELTA, 0.5 * res * res,
                                 HUBER_DELTA * (a_res - 0.5 * HUBER_DELTA)))
        return FitResult(
            theta=theta, covariance=covariance, cost=cost, chi2=chi2, dof=dof,
            iterations=iterations, grid_t_s=jnp.arange(self.num_steps + 1) * self.step_s,
            grid_state=grid, grid_rate=rate, grid_jacobian=j_grid, residuals=res,
            bias_covariance=bias_covariance)


def _bias_covariance(info_inv, jr, w, cams: CameraStack, obs: Observations):
    """The unknowns' covariance from one constant offset per camera and image axis.

    An offset of camera ``c``'s centres along axis ``a`` by ``b`` standard deviations of
    their bias moves each of its whitened residuals by ``sqrt(w) b bias_px / sigma``; the
    least-squares solution moves by ``-(J^T J + P)^-1 J^T`` times that. The offsets (two
    per camera) are independent, each of one standard deviation.

    Arguments:
        info_inv: the inverse of the information ``J^T W J + P``.
        jr: the IRLS-weighted residual Jacobian, ``(3M, 9)``.
        w: the IRLS weights, ``(M, 3)``.
        cams: the cameras (their count sets the offsets').
        obs: the observations.
    """
    n_cams = cams.rotation.shape[0]
    m = obs.mask.shape[0]
    mine = (obs.camera[:, None] == jnp.arange(n_cams)[None, :]) & obs.mask[:, None]
    per = jnp.where(mine, (obs.bias_px / obs.sigma_px)[:, None], 0.0)  # (M, C)
    eye2 = jnp.eye(3)[:, :2]  # residual axis (u, v, radius) -> offset axis (u, v)
    shift = per[:, None, :, None] * eye2[None, :, None, :]  # (M, 3, C, 2)
    shift = shift.reshape(3 * m, 2 * n_cams) * jnp.sqrt(w).reshape(-1, 1)
    g = info_inv @ (jr.T @ shift)
    return g @ g.T


_fit_jit = eqx.filter_jit(lambda fitter, theta0, aero, cams, obs:
                          fitter.fit(theta0, aero, cams, obs))


def fit_segment(fitter: TrackFitter, theta0, aero: Aero, cams: CameraStack,
                obs: Observations) -> FitResult:
    """Jitted :meth:`TrackFitter.fit` (one compile per fitter and observation size)."""
    return _fit_jit(fitter, np.asarray(theta0, float), aero, cams, obs)


def initial_theta(rolling: bool, position_m, velocity_mps, spin_radps=(0.0, 0.0, 0.0)):
    """Scaled unknowns from a physical start: position, velocity and spin."""
    theta = np.zeros(9)
    theta[0:3] = position_m
    theta[3:6] = np.asarray(velocity_mps) / VELOCITY_SCALE
    if rolling:
        theta[2] = 0.0
        theta[5] = 0.0
    else:
        theta[6:9] = np.asarray(spin_radps) / SPIN_SCALE
    return theta


def pad_observations(camera, t_s, uv_px, sigma_px, radius_px, sigma_radius_px,
                     size: int, spin_prior_radps: float = SPIN_PRIOR_RADPS,
                     knot=None, end_knot=None, bias_px=None,
                     height_prior_m: float = HELD_HEIGHT_M,
                     speed_prior_mps: float = NO_SPEED_PRIOR_MPS) -> Observations:
    """Observations padded (or cut, keeping the latest) to ``size``.

    ``knot``, ``end_knot``: ``(t_s, position_m, covariance_m2)`` of the contacts that began
    and ended the segment (times from the reference time, as ``t_s``), or None.
    ``bias_px``: each centre's bias (see :class:`Observations`), or None.
    ``height_prior_m``: see :class:`Observations` (the default holds it at the ball's).
    ``speed_prior_mps``: see :class:`Observations` (the default: none)."""
    n = len(t_s)
    if bias_px is None:
        bias_px = CENTRE_BIAS_RADII * np.asarray(radius_px, float)
    if n > size:
        sl = slice(n - size, n)
        camera, t_s, uv_px, sigma_px = camera[sl], t_s[sl], uv_px[sl], sigma_px[sl]
        radius_px, sigma_radius_px = radius_px[sl], sigma_radius_px[sl]
        bias_px = np.asarray(bias_px)[sl]
        n = size
    pad = size - n

    def p(a, fill, shape=()):
        a = np.asarray(a, float if fill is not None and not isinstance(fill, int) else int)
        return np.concatenate([a, np.full((pad,) + shape, fill, a.dtype)])

    mask = np.concatenate([np.ones(n, bool), np.zeros(pad, bool)])
    knot_t, knot_p, whiten = np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3, 3))
    for i, k in enumerate((knot, end_knot)):
        if k is not None:
            knot_t[i], knot_p[i] = float(k[0]), np.asarray(k[1], float)
            whiten[i] = np.linalg.inv(np.linalg.cholesky(np.asarray(k[2]) + 1e-12 * np.eye(3)))
    # (NumPy arrays: the jitted fit takes them as they are, the same values and types; a
    # ``jax.device_put`` of each costs about 85 us, a millisecond a fit.)
    return Observations(p(camera, 0), p(t_s, 0.0), p(uv_px, 0.0, (2,)), p(sigma_px, 1.0),
                        p(radius_px, 0.0), p(sigma_radius_px, math.inf), mask,
                        np.asarray(spin_prior_radps, float), knot_t, knot_p, whiten,
                        p(bias_px, 0.0), np.asarray(height_prior_m, float),
                        np.asarray(speed_prior_mps, float))
