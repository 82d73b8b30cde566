"""Contacts: the impulse map of a ball meeting a surface, and the ball on the ground.

Impacts follow the rigid-body bounce model with Coulomb friction that Cross analyses and
measures (Am. J. Phys. 70 (2002) 482, "Grip-slip behavior of a bouncing ball"; Am. J. Phys.
73 (2005) 914, "Bounce of a spinning ball near normal incidence"): the normal velocity is
reversed and scaled by the restitution ``e``; along the surface, friction acts against the
slip of the contact point. If the friction needed to bring the contact point to
``-e_x`` times its slip (grip) exceeds ``mu`` times the normal impulse, the ball slides
throughout the bounce and receives exactly that limit. Backspin raises the slip, so friction
takes more speed off the ball (a shorter, steeper bounce); topspin lowers it (a longer one).

On the ground the ball skids (kinetic friction ``mu g`` against the slip, which also spins
it up) until its contact point comes to rest, and then rolls (the surface's rolling
deceleration) until it stops; air drag acts throughout. The state keeps its nine components;
which of the three regimes holds (flight, skid, roll) travels beside it.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

# A football is a thin spherical shell: I = (2/3) m r^2. (It reproduces the FIFA rolling
# ramp: a shell rolling off a 1 m drop leaves at sqrt(2 g h / (1 + 2/3)) = 3.43 m/s, the
# 3.4 m/s of the Football Turf handbook.)
INERTIA_RATIO = 2.0 / 3.0
# A rebound slower than this (normal speed, m/s) leaves the ball on the ground: it would
# rise less than 5 mm, inside the grass blades or the turf's pile (a modelling choice).
LANDING_SPEED_MPS = (2.0 * 9.81 * 0.005) ** 0.5

FLIGHT, SKID, ROLL, ENDED = 0, 1, 2, 3


def dot3(a, b):
    """``a . b`` of 3-vectors written out: a small ``jnp.dot`` is a separate (batched, under
    ``vmap``) matrix product on a CPU, where this fuses with its neighbours."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _cross(a, b):
    a1, a2 = jnp.roll(a, -1), jnp.roll(a, -2)
    b1, b2 = jnp.roll(b, -1), jnp.roll(b, -2)
    return a1 * b2 - a2 * b1


def contact_slip(velocity, spin, normal, radius_m):
    """Velocity of the ball's contact point along the surface (normal ``normal``)."""
    point = velocity - radius_m * _cross(spin, normal)
    return point - dot3(point, normal) * normal


def bounce(
    velocity: Float[Array, "3"],
    spin: Float[Array, "3"],
    normal: Float[Array, "3"],
    radius_m,
    restitution,
    friction,
    grip_restitution,
    inertia_ratio=INERTIA_RATIO,
) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """The impulse map of a ball meeting a fixed surface.

    Arguments:
        velocity, spin: the ball's velocity (m/s) and spin vector (rad/s) at contact.
        normal: unit normal of the surface at the contact, pointing towards the ball centre.
        radius_m: ball radius.
        restitution: normal coefficient of restitution ``e``.
        friction: sliding friction coefficient ``mu``.
        grip_restitution: tangential restitution of the contact point at grip ``e_x``
            (0: it leaves at rest; 1: its slip is reversed, as for a superball).
        inertia_ratio: ``I / (m r^2)``.

    Returns:
        ``(velocity, spin)`` after the bounce. Neither kinetic nor rotational energy is
        created: the normal speed is scaled by ``e <= 1`` and the contact point's slip by a
        factor in ``[-e_x, 1]``.
    """
    vn = dot3(velocity, normal)
    approach = jnp.minimum(vn, 0.0)  # a receding ball receives no impulse
    normal_impulse = -(1.0 + restitution) * approach
    slip = contact_slip(velocity, spin, normal, radius_m)
    slip_speed = jnp.sqrt(dot3(slip, slip) + 1e-24)
    # Tangential impulse (per unit mass) that brings the slip to -e_x times itself: the
    # contact point's velocity changes by (1 + 1/alpha) times the impulse.
    grip = (1.0 + grip_restitution) * inertia_ratio / (1.0 + inertia_ratio) * slip_speed
    tangential = jnp.minimum(grip, friction * normal_impulse)
    impulse = normal_impulse * normal - tangential * slip / slip_speed
    new_velocity = velocity + impulse
    # The friction force acts at the contact point -r n: torque r (-n) x J per unit mass.
    new_spin = spin + _cross(-normal, impulse) / (inertia_ratio * radius_m)
    return new_velocity, new_spin


def ground_field(
    rate: Float[Array, "9"],
    state: Float[Array, "9"],
    mode,
    direction: Float[Array, "2"],
    radius_m,
    friction,
    rolling_deceleration_mps2,
    gravity_mps2,
    inertia_ratio=INERTIA_RATIO,
) -> Float[Array, "9"]:
    """d(state)/dt of a ball on the ground, from the flight model's ``rate``.

    The ground holds the ball up: no vertical motion, the model's horizontal acceleration
    (air drag, wind) stays. Skidding (``mode == SKID``), kinetic friction ``mu g`` acts
    against the slip direction the skid began with (``direction``) and spins the ball up;
    rolling (``mode == ROLL``), the rolling deceleration acts against the direction of
    travel the roll began with (``direction``), and the horizontal spin follows the
    velocity (rolling without slip: ``omega_x = -v_y / r``, ``omega_y = v_x / r``). Both
    directions are held for the regime, so that its end (slip or speed through zero along
    them) is a plain root of the state.

    Arguments:
        rate: the flight model's d(state)/dt.
        state: the state.
        mode: ``FLIGHT`` (``rate`` is returned), ``SKID`` or ``ROLL``.
        direction: unit horizontal direction of the regime (x, y).
        radius_m, friction, rolling_deceleration_mps2, gravity_mps2: ball and surface.
        inertia_ratio: ``I / (m r^2)``.

    Returns:
        d(state)/dt.
    """
    d3 = jnp.concatenate([direction, jnp.zeros((1,), direction.dtype)])
    skidding = mode == SKID
    decel = jnp.where(skidding, friction * gravity_mps2, rolling_deceleration_mps2)
    accel = rate[3:6] * jnp.asarray([1.0, 1.0, 0.0], rate.dtype) - decel * d3
    # Skid: the friction torque r x F spins the ball, (mu g / (alpha r)) z x direction.
    z_cross_d = jnp.stack([-direction[1], direction[0], jnp.zeros_like(direction[0])])
    skid_spin = (friction * gravity_mps2 / (inertia_ratio * radius_m)) * z_cross_d
    # Roll: omega_h = (-v_y, v_x) / r, so d omega_h / dt = (-a_y, a_x) / r.
    roll_spin = jnp.stack([-accel[1], accel[0], jnp.zeros_like(accel[0])]) / radius_m
    spin_rate = jnp.where(skidding, skid_spin, roll_spin)
    spin_rate = spin_rate.at[2].set(rate[8])  # spin about the vertical decays as in flight
    velocity = state[3:6] * jnp.asarray([1.0, 1.0, 0.0], state.dtype)
    on_ground = jnp.concatenate([velocity, accel, spin_rate])
    return jnp.where(mode == FLIGHT, rate, on_ground)
