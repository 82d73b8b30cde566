"""Ball-flight models: pure vector fields of the state (position, velocity, spin vector).

Every model is an ``equinox.Module`` whose numeric fields are JAX arrays, so that new values
do not recompile a jitted caller, and whose ``vector_field`` is jittable, differentiable and
vmappable.
"""

from __future__ import annotations

import abc
import math
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._arrays import as_array
from ._presets import AIR_DENSITY_KGPM3, FOOTBALL, GRAVITY_MPS2, Ball


def _safe_norm(v: Float[Array, 3], eps: float) -> Float[Array, ""]:
    # The plain norm has a NaN gradient at zero (zero spin is common); eps keeps it finite.
    return jnp.sqrt(jnp.sum(v * v) + eps * eps)


def _cross(a: Float[Array, 3], b: Float[Array, 3]) -> Float[Array, 3]:
    # jnp.cross is general (any axes, broadcasting): 28 operations where these take 15, in
    # every trace and compile of the integrators that call the model at each stage.
    a1, a2 = jnp.roll(a, -1), jnp.roll(a, -2)
    b1, b2 = jnp.roll(b, -1), jnp.roll(b, -2)
    return a1 * b2 - a2 * b1


_UP = (0.0, 0.0, 1.0)


class AbstractModel(eqx.Module):
    """A ball-flight model: d(state)/dt for state ``[position(3), velocity(3), spin(3)]``."""

    @abc.abstractmethod
    def vector_field(self, t: Float[Array, ""], state: Float[Array, 9]) -> Float[Array, 9]:
        """Time derivative of the state.

        Arguments:
            t: time since launch, s.
            state: position (m), velocity (m/s), spin vector (rad/s).

        Returns:
            d(state)/dt.
        """

    def lanes_field(self, dtype):
        """The vector field on a structure of arrays, for many flights side by side.

        Arguments:
            dtype: the floating dtype of the states.

        Returns:
            A function of a tuple of nine equally shaped arrays (the state's components)
            that returns their time derivatives, likewise. The model's fields may carry the
            same leading shape (one model per flight) or none. This default evaluates
            :meth:`vector_field` flight by flight; a model may write it component-wise
            (:class:`Aero`), which is what a sweep spends its time in.
        """
        def field(state):
            stacked = jnp.stack(state, axis=-1)
            out = jnp.vectorize(lambda y: self.vector_field(0.0, y), signature="(9)->(9)")(
                stacked)
            return tuple(out[..., i] for i in range(9))

        return field

    name: ClassVar[str] = "abstract"


class Vacuum(AbstractModel):
    """Gravity only; has closed forms (used for testing and for seed 001).

    Attributes:
        gravity_mps2: gravitational acceleration, m/s^2.
    """

    gravity_mps2: Float[Array, ""] = eqx.field(converter=as_array, default=GRAVITY_MPS2)

    name: ClassVar[str] = "vacuum"

    def vector_field(self, t, state):
        velocity = state[3:6]
        accel = -self.gravity_mps2 * jnp.asarray(_UP, velocity.dtype)
        return jnp.concatenate([velocity, accel, jnp.zeros(3, velocity.dtype)])


# Seed 000 (Aprinaldi & Rosha, UNPjoMath 2(3) 2019, pp. 80-85): K = rho A / (2 m) as printed.
SEED_CORNER_K_FACTOR = 0.20281904
# The paper's K with rho = 1.2 kg/m^3 and m = 0.45 kg implies this radius (its diameter, 2 × 0.11).
SEED_CORNER_IMPLIED_RADIUS_M = math.sqrt(SEED_CORNER_K_FACTOR * 2 * 0.45 / (1.2 * math.pi))


class SeedCorner(AbstractModel):
    """Seed 000's banana-kick model, exactly as written.

    ``a = -K_d |v| v + K_l |v| (v × σ) - g ẑ`` with a fixed unit spin axis
    ``σ = cos γ x̂ - sin γ ẑ`` (the paper's Fig. 4), ``K = 0.20281904 C``. The kick's spin
    parameters are ignored: the paper's spin is this fixed axis and ``C_l``.

    Attributes:
        drag_coefficient: the paper's C_d = 0.2.
        lift_coefficient: the paper's C_l = 0.05.
        gamma_rad: the paper's γ = 83°.
        gravity_mps2: the paper's g = 9.8.
    """

    drag_coefficient: Float[Array, ""] = eqx.field(converter=as_array, default=0.2)
    lift_coefficient: Float[Array, ""] = eqx.field(converter=as_array, default=0.05)
    gamma_rad: Float[Array, ""] = eqx.field(converter=as_array, default=math.radians(83.0))
    gravity_mps2: Float[Array, ""] = eqx.field(converter=as_array, default=9.8)

    name: ClassVar[str] = "seed-corner"

    @property
    def spin_axis(self) -> Float[Array, 3]:
        """The fixed unit spin axis σ."""
        return jnp.stack(
            [jnp.cos(self.gamma_rad), jnp.zeros_like(self.gamma_rad), -jnp.sin(self.gamma_rad)]
        )

    def vector_field(self, t, state):
        velocity = state[3:6]
        speed = _safe_norm(velocity, 1e-12)
        k_d = SEED_CORNER_K_FACTOR * self.drag_coefficient
        k_l = SEED_CORNER_K_FACTOR * self.lift_coefficient
        accel = (
            -k_d * speed * velocity
            + k_l * speed * _cross(velocity, self.spin_axis.astype(velocity.dtype))
            - self.gravity_mps2 * jnp.asarray(_UP, velocity.dtype)
        )
        return jnp.concatenate([velocity, accel, jnp.zeros(3, velocity.dtype)])


class AbstractDragLaw(eqx.Module):
    """Drag coefficient C_D as a function of air speed (m/s) and spin ratio S = r|ω⊥|/v."""

    @abc.abstractmethod
    def __call__(self, speed_mps: Float[Array, ""], spin_ratio: Float[Array, ""]):
        """Returns C_D (dimensionless)."""


# Goff & Carré (2010), eq. 3: the midpoint of the drag crisis of a non-spinning ball, m/s.
GOFF_CARRE_CRISIS_SPEED_MPS = 12.19


class GoffCarreDrag(AbstractDragLaw):
    """Goff & Carré (2010), Am. J. Phys. 78, 1223 ("Soccer ball lift coefficients via trajectory
    analysis"), with their drag fits: eq. 3 for a non-spinning ball,
    ``C_D = 0.155 + 0.346 / (1 + exp((v - 12.19) / 1.309))``, and eq. 4 for a spinning ball
    above the drag crisis (S > 0.05, v > 12.19 m/s), ``C_D = 0.4127 S^0.3056``.

    The paper switches between the two at S = 0.05 and v = 12.19 m/s; here the switch is a
    product of two logistic steps of widths ``spin_ratio_width`` and ``speed_width_mps`` so
    that C_D and its gradients exist everywhere (DESIGN.md: no hard switch).

    Attributes:
        crisis_speed_mps: the drag-crisis speed, the midpoint of eq. 3's step and the speed
            above which eq. 4 applies: 12.19 m/s in the paper; a parameter so that it can be
            fitted to measured flights (``kickopt fit``) or swept.
        spin_ratio_width, speed_width_mps: widths of the smooth switch.
    """

    crisis_speed_mps: Float[Array, ""] = eqx.field(
        converter=as_array, default=GOFF_CARRE_CRISIS_SPEED_MPS
    )
    spin_ratio_width: float = eqx.field(static=True, default=0.01)
    speed_width_mps: float = eqx.field(static=True, default=0.5)

    def __call__(self, speed_mps, spin_ratio):
        above_crisis = speed_mps - self.crisis_speed_mps.astype(jnp.result_type(speed_mps))
        # Divisions by the (static) widths as multiplications: a division costs a sweep
        # several times a multiplication.
        no_spin = 0.155 + 0.346 / (1.0 + jnp.exp(above_crisis * (1.0 / 1.309)))
        # Below S = 1e-3 the spinning branch is weighted by < 1e-2 and its S^0.3 slope is
        # unbounded, so clamp it there. S^0.3056 as exp(0.3056 log S), and the product of the
        # two logistic steps as one quotient: the same numbers (to rounding) in two thirds of
        # the transcendental work of ``**`` and two sigmoids, which is most of the model's
        # cost in a sweep (benchmarks/README.md, "Sweeps").
        spinning = 0.4127 * jnp.exp(0.3056 * jnp.log(jnp.maximum(spin_ratio, 1e-3)))
        weight = 1.0 / (
            (1.0 + jnp.exp((0.05 - spin_ratio) * (1.0 / self.spin_ratio_width)))
            * (1.0 + jnp.exp(above_crisis * (-1.0 / self.speed_width_mps)))
        )
        return no_spin + weight * (spinning - no_spin)


class ConstantDrag(AbstractDragLaw):
    """A constant drag coefficient (e.g. Goff & Carré 2009's C_D = 0.2 comparison)."""

    drag_coefficient: Float[Array, ""] = eqx.field(converter=as_array, default=0.2)

    def __call__(self, speed_mps, spin_ratio):
        return self.drag_coefficient + jnp.zeros_like(speed_mps)


class AbstractLiftLaw(eqx.Module):
    """Lift (Magnus) coefficient C_L as a function of the spin ratio S = r|ω⊥|/v."""

    @abc.abstractmethod
    def __call__(self, spin_ratio: Float[Array, ""]):
        """Returns C_L (dimensionless)."""


class SaturatingLift(AbstractLiftLaw):
    """``C_L = c_max S / (s_half + S)``: a saturating fit to the soccer-ball lift data of
    Asai, Seo, Kobayashi & Sakashita (2007), Sports Eng. 10, 101, and Goff & Carré (2010),
    with the coefficients of DESIGN.md (c_max = 0.375, s_half = 0.102). At S = 0.2 it gives
    0.25, inside the 0.23-0.29 that Bray & Kerwin (2003), J. Sports Sci. 21, 75, measured on
    real free kicks.
    """

    c_max: Float[Array, ""] = eqx.field(converter=as_array, default=0.375)
    s_half: Float[Array, ""] = eqx.field(converter=as_array, default=0.102)

    def __call__(self, spin_ratio):
        return self.c_max * spin_ratio / (self.s_half + spin_ratio)


class ConstantLift(AbstractLiftLaw):
    """A constant lift coefficient, applied whenever the ball spins."""

    lift_coefficient: Float[Array, ""] = eqx.field(converter=as_array, default=0.25)

    def __call__(self, spin_ratio):
        # Smoothly zero at S = 0, so that a non-spinning ball has no Magnus force.
        return self.lift_coefficient * jnp.tanh(spin_ratio / 1e-3)


# Tsukada & Sakurai (2008), "Spin decay of a soccer ball", measured 8 rev/s falling to
# 6.8-7.6 rev/s over 18 m at 25 m/s (0.72 s): exp(-0.72 / tau) = 0.85-0.95 gives tau of
# 4.4-14 s; DESIGN.md takes tau = 8 s as the default.
SPIN_DECAY_TIME_S = 8.0


class Aero(AbstractModel):
    """Realistic flight: gravity, quadratic drag, Magnus lift, spin decay and wind.

    ``a = -g ẑ - (ρA/2m) C_D |v_rel| v_rel + (ρA/2m) C_L |v_rel| (ω̂⊥ × v_rel)``,
    ``v_rel = v - wind``, ``dω/dt = -ω / τ``, ``S = r |ω⊥| / |v_rel|`` where ω⊥ is the spin
    component perpendicular to ``v_rel`` (rifle spin gives no Magnus force).

    Attributes:
        radius_m, mass_kg: the ball.
        air_density_kgpm3: air density (see ``isa_air_density``).
        gravity_mps2: gravitational acceleration.
        wind_mps: wind velocity in the pitch frame, m/s (3,).
        spin_decay_s: spin e-folding time τ, s.
        drag: the drag law.
        lift: the lift law.
        cd_scale, cl_scale: factors on the drag law's C_D and the lift law's C_L (1 by
            default): the model's scale factors that ``kickopt fit`` fits to measured flights
            and ``kickopt sweep`` can sweep.
    """

    radius_m: Float[Array, ""] = eqx.field(converter=as_array, default=FOOTBALL.ball.radius_m)
    mass_kg: Float[Array, ""] = eqx.field(converter=as_array, default=FOOTBALL.ball.mass_kg)
    air_density_kgpm3: Float[Array, ""] = eqx.field(
        converter=as_array, default=AIR_DENSITY_KGPM3
    )
    gravity_mps2: Float[Array, ""] = eqx.field(converter=as_array, default=GRAVITY_MPS2)
    wind_mps: Float[Array, 3] = eqx.field(
        converter=as_array, default=(0.0, 0.0, 0.0)
    )
    spin_decay_s: Float[Array, ""] = eqx.field(converter=as_array, default=SPIN_DECAY_TIME_S)
    # Factories, not instances: no arrays may be made at import, before x64 is enabled.
    drag: AbstractDragLaw = eqx.field(default_factory=GoffCarreDrag)
    lift: AbstractLiftLaw = eqx.field(default_factory=SaturatingLift)
    cd_scale: Float[Array, ""] = eqx.field(converter=as_array, default=1.0)
    cl_scale: Float[Array, ""] = eqx.field(converter=as_array, default=1.0)

    name: ClassVar[str] = "aero"

    @classmethod
    def for_ball(cls, ball: Ball, **kwargs) -> Aero:
        """The model for a given ball (e.g. ``FUTSAL.ball``); other fields as keywords."""
        return cls(radius_m=ball.radius_m, mass_kg=ball.mass_kg, **kwargs)

    @property
    def drag_factor_per_m(self) -> Float[Array, ""]:
        """ρA/(2m) in 1/m (0.0530 for the football at 1.20 kg/m^3)."""
        return self.air_density_kgpm3 * jnp.pi * self.radius_m**2 / (2.0 * self.mass_kg)

    def vector_field(self, t, state):
        velocity, spin = state[3:6], state[6:9]
        dtype = velocity.dtype
        v_rel = velocity - self.wind_mps.astype(dtype)
        speed = _safe_norm(v_rel, 1e-9)
        v_hat = v_rel / speed
        spin_perp = spin - jnp.dot(spin, v_hat) * v_hat
        spin_perp_norm = _safe_norm(spin_perp, 1e-9)
        spin_ratio = self.radius_m * spin_perp_norm / speed
        k = self.drag_factor_per_m
        c_d = self.cd_scale.astype(dtype) * self.drag(speed, spin_ratio)
        c_l = self.cl_scale.astype(dtype) * self.lift(spin_ratio)
        drag = -k * c_d * speed * v_rel
        magnus = k * c_l * speed * _cross(spin_perp / spin_perp_norm, v_rel)
        gravity = -self.gravity_mps2 * jnp.asarray(_UP, dtype)
        return jnp.concatenate([velocity, drag + magnus + gravity, -spin / self.spin_decay_s])

    def lanes_field(self, dtype):
        """:meth:`vector_field` written component by component on arrays of flights (the
        same equations; equal to rounding, a test checks it): every operation is then
        elementwise over the flights, so XLA fuses and vectorises it, and the constants are
        computed once, outside the integrator's loop."""
        cast = lambda x: jnp.asarray(x).astype(dtype)  # noqa: E731
        wind = cast(self.wind_mps)
        wind_x, wind_y, wind_z = wind[..., 0], wind[..., 1], wind[..., 2]
        radius, k = cast(self.radius_m), cast(self.drag_factor_per_m)
        cd_scale, cl_scale = cast(self.cd_scale), cast(self.cl_scale)
        gravity, decay_rate = cast(self.gravity_mps2), 1.0 / cast(self.spin_decay_s)
        drag, lift = self.drag, self.lift
        eps2 = 1e-18  # the squared eps of _safe_norm (1e-9), as in vector_field

        def field(state):
            _, _, _, vx, vy, vz, wx, wy, wz = state
            ux, uy, uz = vx - wind_x, vy - wind_y, vz - wind_z
            speed = jnp.sqrt(ux * ux + uy * uy + uz * uz + eps2)
            inverse_speed = 1.0 / speed
            # The spin perpendicular to the air velocity: ω - (ω·v̂) v̂.
            along = (wx * ux + wy * uy + wz * uz) * (inverse_speed * inverse_speed)
            px, py, pz = wx - along * ux, wy - along * uy, wz - along * uz
            perp = jnp.sqrt(px * px + py * py + pz * pz + eps2)
            spin_ratio = radius * perp * inverse_speed
            a = -k * cd_scale * drag(speed, spin_ratio) * speed
            b = k * cl_scale * lift(spin_ratio) * speed / perp
            return (vx, vy, vz,
                    a * ux + b * (py * uz - pz * uy),
                    a * uy + b * (pz * ux - px * uz),
                    a * uz + b * (px * uy - py * ux) - gravity,
                    -wx * decay_rate, -wy * decay_rate, -wz * decay_rate)

        return field

