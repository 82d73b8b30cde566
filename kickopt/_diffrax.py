"""The diffrax integrator: an adaptive solver with ``diffrax.Event`` root-finding.

Its own module so that ``import kickopt`` (and every CLI call that does not ask for it) does
not import diffrax and optimistix, most of a second on this project's machine.
"""

from __future__ import annotations

import math
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from ._integrate import AbstractIntegrator, _split, event_values


class Diffrax(AbstractIntegrator):
    """An adaptive diffrax solver (Tsit5 + PID controller by default) with ``diffrax.Event``.

    The flight is solved in stages inside one ``lax.scan``: each stage runs until the first
    event not yet seen (a plane, the apex or the ground, located by Newton root-finding on the
    dense output), so every event is found exactly and the ground ends the flight. For
    ``jax.jacfwd`` pass ``adjoint=diffrax.ForwardMode()``.

    Attributes:
        solver: the diffrax solver.
        rtol, atol: the PID controller's tolerances.
        t_max_s: the longest flight, s.
        max_steps: step budget per stage.
        sample_step_s: spacing of the optional samples, s.
        adjoint: how to differentiate the solve.
    """

    solver: diffrax.AbstractSolver = diffrax.Tsit5()
    rtol: float = eqx.field(static=True, default=1e-8)
    atol: float = eqx.field(static=True, default=1e-8)
    t_max_s: float = eqx.field(static=True, default=5.0)
    max_steps: int = eqx.field(static=True, default=4096)
    sample_step_s: float = eqx.field(static=True, default=0.005)
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint()

    name: ClassVar[str] = "diffrax"

    def solve(self, model, y0, events, save_samples=False):
        num_events = events.planes.shape[0] + 2
        term = diffrax.ODETerm(lambda t, y, args: model.vector_field(t, y))
        controller = diffrax.PIDController(rtol=self.rtol, atol=self.atol)
        t_max = jnp.asarray(self.t_max_s, y0.dtype)

        def cond(t, y, args, **kwargs):
            # One condition for all events not yet seen: every one is <= 0 at the stage's
            # start, so their maximum rises through zero at the earliest of them. (Separate
            # conditions would be resolved in list order, not time order, when two fall in
            # one step.) Events already seen are masked to a constant below zero.
            return jnp.max(jnp.where(args, -1.0, event_values(y, events)))

        event = diffrax.Event(
            cond, root_finder=optx.Newton(rtol=1e-12, atol=1e-12), direction=True
        )
        if save_samples:
            grid = jnp.arange(
                math.floor(self.t_max_s / self.sample_step_s) + 1, dtype=y0.dtype
            ) * jnp.asarray(self.sample_step_s, y0.dtype)
        else:
            grid = jnp.zeros((0,), y0.dtype)

        def stage(carry, _):
            t, y, fired, event_t, event_state, done, sample_t, samples = carry
            t1 = jnp.where(done, t, t_max)
            saveat = diffrax.SaveAt(ts=jnp.clip(grid, t, t1), t1=True)
            sol = diffrax.diffeqsolve(
                term,
                self.solver,
                t0=t,
                t1=t1,
                dt0=None,
                y0=y,
                args=fired,
                saveat=saveat,
                stepsize_controller=controller,
                event=event,
                max_steps=self.max_steps,
                adjoint=self.adjoint,
                throw=False,
            )
            t_end, y_end = sol.ts[-1], sol.ys[-1]
            # The event(s) that ended the stage are those now at zero (to round-off).
            at_zero = ~fired & (event_values(y_end, events) >= -1e-9)
            mask = at_zero & sol.event_mask & ~done
            event_t = jnp.where(mask, t_end, event_t)
            event_state = jnp.where(mask[:, None], y_end, event_state)
            if save_samples:
                in_stage = (grid >= t) & (grid <= t_end) & ~done
                sample_t = jnp.where(in_stage, grid, sample_t)
                samples = jnp.where(in_stage[:, None], sol.ys[:-1], samples)
            y_next = jnp.where(done, y, y_end)
            t_next = jnp.where(done, t, t_end)
            done_next = done | mask[-1] | ~jnp.any(mask)
            carry = (t_next, y_next, fired | mask, event_t, event_state, done_next, sample_t,
                     samples)
            return carry, None

        init = (
            jnp.zeros((), y0.dtype),
            y0,
            jnp.zeros(num_events, bool),
            jnp.full(num_events, jnp.nan, y0.dtype),
            jnp.zeros((num_events, 9), y0.dtype),
            jnp.array(False),
            jnp.full(grid.shape, jnp.nan, y0.dtype),
            jnp.full(grid.shape + (9,), jnp.nan, y0.dtype),
        )
        (t_end, y_end, fired, event_t, event_state, _, sample_t, samples), _ = jax.lax.scan(
            stage, init, None, length=num_events
        )
        event_rate = jax.vmap(lambda y: model.vector_field(0.0, y))(event_state)
        return _split(event_t, event_state, event_rate, num_events - 2, y0, t_end, y_end,
                      fired[-1], sample_t, samples)
