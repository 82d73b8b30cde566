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
    # One vector-field evaluation per loop iteration, the RK4 stage in the carry: the
    # program holds one copy of the model (and of its tangents) instead of four, which is
    # what XLA's compile time scales with; the stages run one after another either way.
    # Stage j evaluates k_{j+2} (j = 0, 1, 2) or, at j = 3, the field at the step's end,
    # which is also the next step's first stage (FSAL).
    acc_weight = jnp.asarray([2.0, 2.0, 1.0, 0.0], y0.dtype)
    next_weight = jnp.asarray([0.5, 1.0, 0.0, 0.5], y0.dtype)

    def plane_values(y):
        return normals @ y[:3] - offsets

    def body(carry):
        i, j, y, f, acc, y_end, y_in, found, brackets = carry
        k = model.vector_field(0.0, y_in)
        acc = acc + acc_weight[j] * k
        y_end = jnp.where(j == 2, y + (h / 6.0) * acc, y_end)
        done = j == 3
        crossing = (plane_values(y) <= 0.0) & (plane_values(y_end) > 0.0) & ~found & done
        brackets = jax.tree.map(
            lambda old, new: jnp.where(crossing.reshape((-1,) + (1,) * (old.ndim - 1)),
                                       new, old),
            brackets,
            tuple(jnp.broadcast_to(v, (num,) + v.shape) for v in (y, f, y_end, k)),
        )
        y, f, acc = (jnp.where(done, y_end, y), jnp.where(done, k, f), jnp.where(done, k, acc))
        # The next stage's input: from the step's start, or (j = 2) its end.
        base = jnp.where(j == 2, y_end, y)
        y_in = base + next_weight[j] * h * k
        return (i + done, (j + 1) % 4, y, f, acc, y_end, y_in, found | crossing, brackets)

    def cond(carry):
        i, _, _, _, _, _, _, found, _ = carry
        return (i < max_steps) & ~found[0]

    zeros = jnp.zeros((num, 9), y0.dtype)
    # The first iteration is a step's last stage at the launch state (step -1 ends at y0):
    # it evaluates the field there, so that the program needs no second copy of the model.
    init = (jnp.asarray(-1), jnp.asarray(3), y0, zeros[0], zeros[0], y0, y0,
            jnp.zeros(num, bool), (zeros, zeros, zeros, zeros))
    _, _, y_end, _, _, _, _, found, (b0, c0, b1, c1) = jax.lax.while_loop(cond, body, init)

    a_mat = jnp.concatenate([normals, jnp.zeros((num, 6), y0.dtype)], axis=1)
    _, state, rate = locate_on_steps(b0, c0, b1, c1, a_mat, -offsets, h, NEWTON_ITERATIONS)
    return Crossings(
        crossed=found,
        state=jnp.where(found[:, None], state, y_end),
        rate=jnp.where(found[:, None], rate, 0.0),
        end_state=y_end,
    )
