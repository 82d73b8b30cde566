"""Shooting: integrate a kick only as far as the goal plane, for the inverse solver.

:class:`kickopt.RK4` integrates a whole flight (apex, landing, ``t_max``) in a ``lax.scan`` of
fixed length, which is what vmapped sweeps and reverse-mode gradients want. The solver asks
something narrower thousands of times: where does this kick cross the goal plane (and the
wall's), and how does that move with the kick? This integrator stops as soon as the goal plane
is crossed (a ``lax.while_loop``: forward-mode differentiable, the only mode the solver uses),
ignores the ground (a kick that falls short then crosses the plane below the ground, so its
crossing point moves smoothly instead of vanishing), and carries each step's vector field so
that locating the crossing costs no further model evaluations.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ._integrate import locate_on_steps
from ._models import AbstractModel

NEWTON_ITERATIONS = 5


class Crossings(NamedTuple):
    """Where a flight first crosses each plane; shapes gain a batch axis under ``vmap``.

    Attributes:
        crossed: whether each plane was crossed (rising) before the goal plane or ``t_max``.
        state: state at each crossing (the last state where not crossed).
        rate: d(state)/dt there (zero where not crossed).
        end_state: the state where integration stopped.
    """

    crossed: Bool[Array, " P"]
    state: Float[Array, "P 9"]
    rate: Float[Array, "P 9"]
    end_state: Float[Array, " 9"]


def shoot(
    model: AbstractModel,
    y0: Float[Array, " 9"],
    planes: Float[Array, "P 4"],
    step_s: float,
    max_steps: int,
) -> Crossings:
    """RK4 from ``y0`` until the first plane (the goal plane) is crossed.

    Arguments:
        model: the ball-flight model.
        y0: launch state.
        planes: rows ``(nx, ny, nz, c)``; a plane is crossed where ``n · p - c`` rises
            through zero. The first row ends the integration.
        step_s: RK4 step, s.
        max_steps: most steps (``t_max / step``).

    Returns:
        The :class:`Crossings`; crossings located on each step's cubic Hermite interpolant.
    """
    h = jnp.asarray(step_s, y0.dtype)
    planes = planes.astype(y0.dtype)
    normals, offsets = planes[:, :3], planes[:, 3]
    num = planes.shape[0]

    def field(y):
        return model.vector_field(0.0, y)

    def plane_values(y):
        return normals @ y[:3] - offsets

    def body(carry):
        i, y, f, found, brackets = carry
        k2 = field(y + 0.5 * h * f)
        k3 = field(y + 0.5 * h * k2)
        k4 = field(y + h * k3)
        y1 = y + (h / 6.0) * (f + 2.0 * k2 + 2.0 * k3 + k4)
        f1 = field(y1)
        crossing = (plane_values(y) <= 0.0) & (plane_values(y1) > 0.0) & ~found
        brackets = jax.tree.map(
            lambda old, new: jnp.where(crossing.reshape((-1,) + (1,) * (old.ndim - 1)),
                                       new, old),
            brackets,
            tuple(jnp.broadcast_to(v, (num,) + v.shape) for v in (y, f, y1, f1)),
        )
        return i + 1, y1, f1, found | crossing, brackets

    def cond(carry):
        i, _, _, found, _ = carry
        return (i < max_steps) & ~found[0]

    zeros = jnp.zeros((num, 9), y0.dtype)
    f0 = field(y0)
    init = (jnp.asarray(0), y0, f0, jnp.zeros(num, bool), (zeros, zeros, zeros, zeros))
    _, y_end, _, found, (b0, c0, b1, c1) = jax.lax.while_loop(cond, body, init)

    a_mat = jnp.concatenate([normals, jnp.zeros((num, 6), y0.dtype)], axis=1)
    _, state, rate = locate_on_steps(b0, c0, b1, c1, a_mat, -offsets, h, NEWTON_ITERATIONS)
    return Crossings(
        crossed=found,
        state=jnp.where(found[:, None], state, y_end),
        rate=jnp.where(found[:, None], rate, 0.0),
        end_state=y_end,
    )
