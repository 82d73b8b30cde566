"""Shooting: integrate a kick only as far as the goal plane, for the inverse solver.

:class:`kickopt.RK4` integrates a whole flight (apex, landing, ``t_max``) in a ``lax.scan`` of
fixed length, which is what vmapped sweeps and reverse-mode gradients want. The solver asks
something narrower thousands of times: where does this kick cross the goal plane (and the
wall's), and how does that move with the kick? This integrator stops as soon as the goal plane
is crossed (a ``lax.while_loop``), ignores the ground (a kick that falls short then crosses
the plane below the ground, so its crossing point moves smoothly instead of vanishing), and
carries each step's vector field so that locating the crossing costs no further model
evaluations.

Derivatives are carried forward through the loop as extra columns of the state, the
variational equations of RK4 (exact forward-mode differentiation of the discrete steps, the
model's Jacobian-vector products from ``jax.jvp``): transforming the loop with ``jacfwd``
gives the same numbers (to 1e-13), but JAX then re-traces the loop body for the tangents and
again to batch them; the solver's trace took 1.5-1.7 times as long.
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


class Steps(NamedTuple):
    """The RK4 step that crossed each plane, in columns: the state, then its tangents.

    Attributes:
        found: whether each plane was crossed.
        start, start_rate: state and vector field where that step began, ``(P, 9, C)``.
        end, end_rate: the same where it ended.
        last: the state where integration stopped, ``(9, C)``.
    """

    found: Bool[Array, " P"]
    start: Float[Array, "P 9 C"]
    start_rate: Float[Array, "P 9 C"]
    end: Float[Array, "P 9 C"]
    end_rate: Float[Array, "P 9 C"]
    last: Float[Array, "9 C"]

    def column(self, i: int) -> Steps:
        """Column ``i`` alone (0: the flight itself), as ``(..., 9)`` arrays."""
        return Steps(self.found, *(a[..., i] for a in self[1:]))

    def tangents(self) -> tuple[Array, ...]:
        """The tangent columns of the float fields, ``(..., 9, C - 1)``."""
        return tuple(a[..., 1:] for a in self[1:])


def integrate_to_plane(
    model: AbstractModel,
    y0: Float[Array, "9 C"],
    planes: Float[Array, "P 4"],
    step_s: float,
    max_steps: int,
) -> Steps:
    """RK4 from ``y0`` until the first plane (the goal plane) is crossed, with tangents.

    Arguments:
        model: the ball-flight model.
        y0: launch state in column 0 and its derivatives along ``C - 1`` directions in the
            others.
        planes: rows ``(nx, ny, nz, c)``; a plane is crossed where ``n · p - c`` rises
            through zero. The first row ends the integration.
        step_s: RK4 step, s.
        max_steps: most steps (``t_max / step``).

    Returns:
        The :class:`Steps` that crossed each plane, the tangents carried alongside.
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

    def field(y):
        def at(state):
            return model.vector_field(0.0, state)

        if y.shape[1] == 1:
            return at(y[:, 0])[:, None]
        rate, tangents = jax.vmap(lambda t: jax.jvp(at, (y[:, 0],), (t,)), in_axes=1,
                                  out_axes=(None, 1))(y[:, 1:])
        return jnp.concatenate([rate[:, None], tangents], axis=1)

    def plane_values(y):
        return normals @ y[:3, 0] - offsets

    def body(carry):
        i, j, y, f, acc, y_end, y_in, found, brackets = carry
        k = field(y_in)
        acc = acc + acc_weight[j] * k
        y_end = jnp.where(j == 2, y + (h / 6.0) * acc, y_end)
        done = j == 3
        crossing = (plane_values(y) <= 0.0) & (plane_values(y_end) > 0.0) & ~found & done
        brackets = tuple(jnp.where(crossing[:, None, None], new[None], old)
                         for old, new in zip(brackets, (y, f, y_end, k), strict=True))
        y, f, acc = (jnp.where(done, y_end, y), jnp.where(done, k, f), jnp.where(done, k, acc))
        # The next stage's input: from the step's start, or (j = 2) its end.
        base = jnp.where(j == 2, y_end, y)
        y_in = base + next_weight[j] * h * k
        return (i + done, (j + 1) % 4, y, f, acc, y_end, y_in, found | crossing, brackets)

    def cond(carry):
        i, _, _, _, _, _, _, found, _ = carry
        return (i < max_steps) & ~found[0]

    zero = jnp.zeros_like(y0)
    brackets = (jnp.zeros((num,) + y0.shape, y0.dtype),) * 4
    # The first iteration is a step's last stage at the launch state (step -1 ends at y0):
    # it evaluates the field there, so that the program needs no second copy of the model.
    init = (jnp.asarray(-1), jnp.asarray(3), y0, zero, zero, y0, y0, jnp.zeros(num, bool),
            brackets)
    _, _, y_last, _, _, _, _, found, brackets = jax.lax.while_loop(cond, body, init)
    return Steps(found, *brackets, y_last)


def crossings_on_steps(steps: Steps, planes: Float[Array, "P 4"], step_s: float) -> Crossings:
    """Locate each plane's crossing on its step (column 0 of :func:`integrate_to_plane`).

    Arguments:
        steps: one column of the :class:`Steps` (``Steps.column``), ``(..., 9)`` arrays.
        planes: as for :func:`integrate_to_plane`.
        step_s: the RK4 step, s.

    Returns:
        The :class:`Crossings`, located on each step's cubic Hermite interpolant.
    """
    y_end = steps.last
    h = jnp.asarray(step_s, y_end.dtype)
    planes = planes.astype(y_end.dtype)
    num = planes.shape[0]
    a_mat = jnp.concatenate([planes[:, :3], jnp.zeros((num, 6), y_end.dtype)], axis=1)
    _, state, rate = locate_on_steps(steps.start, steps.start_rate, steps.end, steps.end_rate,
                                     a_mat, -planes[:, 3], h, NEWTON_ITERATIONS)
    found = steps.found
    return Crossings(
        crossed=found,
        state=jnp.where(found[:, None], state, y_end),
        rate=jnp.where(found[:, None], rate, 0.0),
        end_state=y_end,
    )

