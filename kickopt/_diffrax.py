"""The diffrax integrator: an adaptive solver with ``diffrax.Event`` root-finding.

Its own module so that ``import kickopt`` (and every CLI call that does not ask for it) does
not import diffrax and optimistix, most of a second on this project's machine.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from ._integrate import AbstractIntegrator, _split, event_values, solution_from_log
from ._world import (
    CONTACT_LIMIT,
    ENDED,
    MAX_CONTACTS,
    NUM_FIXED_AFFINE,
    act,
    event_active,
    initial_discrete,
    piece_value,
)
from ._world import event_values as world_event_values
from ._world import field as world_field

# Near the goal frame and the wall, steps are held to this, so that no step jumps over a
# post, the bar or the wall (the events are found by the sign of their function at the
# steps' ends), s.
NEAR_STEP_S = 0.002
# "Near": within this distance in front of the goal line or the wall's plane, m.
NEAR_M = 1.0


class Diffrax(AbstractIntegrator):
    """An adaptive diffrax solver (Tsit5 + PID controller by default) with ``diffrax.Event``.

    The flight is solved in stages inside one ``lax.scan``: each stage runs until the first
    event not yet seen (a plane, the apex, a bounce, the frame, the net, ...: see
    :mod:`kickopt._world`, located by Newton root-finding on the dense output), acts on it,
    and the next stage starts there. For ``jax.jacfwd`` pass
    ``adjoint=diffrax.ForwardMode()``.

    Attributes:
        solver: the diffrax solver.
        rtol, atol: the PID controller's tolerances.
        t_max_s: the longest flight, s.
        max_steps: step budget per stage.
        sample_step_s: spacing of the optional samples, s.
        adjoint: how to differentiate the solve.
        max_contacts: contacts a whole flight records (a static size); one more ends it.
    """

    solver: diffrax.AbstractSolver = diffrax.Tsit5()
    rtol: float = eqx.field(static=True, default=1e-8)
    atol: float = eqx.field(static=True, default=1e-8)
    t_max_s: float = eqx.field(static=True, default=5.0)
    max_steps: int = eqx.field(static=True, default=4096)
    sample_step_s: float = eqx.field(static=True, default=0.005)
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint()
    max_contacts: int = eqx.field(static=True, default=MAX_CONTACTS)

    name: ClassVar[str] = "diffrax"

    def _grid(self, dtype, save_samples):
        if save_samples:
            return jnp.arange(math.floor(self.t_max_s / self.sample_step_s) + 1,
                              dtype=dtype) * jnp.asarray(self.sample_step_s, dtype)
        return jnp.zeros((0,), dtype)

    def solve(self, model, y0, events, save_samples=False):
        if events.world is not None:
            return self._solve_world(model, y0, events, save_samples)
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
        grid = self._grid(y0.dtype, save_samples)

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

    def _solve_world(self, model, y0, events, save_samples):
        """The whole flight, one stage per event (see :mod:`kickopt._world`)."""
        world = dataclasses.replace(events.world, deepest_events=True)
        dtype = y0.dtype
        planes = events.planes.astype(dtype)
        num_planes = planes.shape[0]
        # Approach planes NEAR_M in front of the goal line and of the wall (when there is
        # one, the second plane): past them the steps are held to NEAR_STEP_S.
        approach = jnp.concatenate([jnp.asarray([[0.0, 1.0, 0.0, -NEAR_M]], dtype),
                                    planes[1:2] - jnp.asarray([0.0, 0.0, 0.0, NEAR_M], dtype)])
        all_planes = jnp.concatenate([planes, approach])
        num_all = all_planes.shape[0]
        num_affine = NUM_FIXED_AFFINE + num_all
        term = diffrax.ODETerm(
            lambda t, y, args: world_field(model, world, y, args[0].mode, args[0].direction))
        t_max = jnp.asarray(self.t_max_s, dtype)

        def cond(t, y, args, **kwargs):
            # The earliest event is where the largest event function rises through zero.
            # Inactive ones are held at -1 (activity is decided where the stage starts),
            # and so are those already above zero there (e.g. an approach plane behind a
            # ball kicked from near the line): they cannot rise through it, and would hide
            # every other event.
            d, armed = args
            return jnp.max(jnp.where(armed, world_event_values(world, all_planes, d, y), -1.0))

        # Bisection, not Newton: the maximum of the event functions has kinks where the
        # largest changes, and Newton from the step's end then lands on a later event's
        # root (a graze of the goal plane followed by the apex in one step was lost so).
        # Its derivative is still the implicit one, from the active function's slope.
        # (flip=False: the function rises, and no runtime check, a host callback, is made.)
        event = diffrax.Event(cond, root_finder=optx.Bisection(rtol=1e-12, atol=1e-12,
                                                               flip=False), direction=True)
        grid = self._grid(dtype, save_samples)
        stages = 2 * world.max_contacts + num_all + 16

        def stage(carry, _):
            t, y, d, done, sample_t, samples = carry
            near = d.found[num_planes]
            if num_planes > 1:  # approaching the wall, until its plane is passed
                near = near | (d.found[num_planes + 1] & ~d.found[1])
            controller = diffrax.PIDController(
                rtol=self.rtol, atol=self.atol, dtmax=jnp.where(near, NEAR_STEP_S, self.t_max_s))
            t1 = jnp.where(done, t, t_max)
            saveat = diffrax.SaveAt(ts=jnp.clip(grid, t, t1), t1=True)
            armed = event_active(world, all_planes, d, y) & (
                world_event_values(world, all_planes, d, y) <= 1e-9)
            sol = diffrax.diffeqsolve(
                term, self.solver, t0=t, t1=t1, dt0=None, y0=y, args=(d, armed), saveat=saveat,
                stepsize_controller=controller, event=event, max_steps=self.max_steps,
                adjoint=self.adjoint, throw=False,
            )
            t_end, y_end = sol.ts[-1], sol.ys[-1]
            values = jnp.where(armed, world_event_values(world, all_planes, d, y_end), -1.0)
            which = jnp.argmax(values)
            fired = sol.event_mask & ~done & (values[which] > -1e-6)
            rate = world_field(model, world, y_end, d.mode, d.direction)
            normal = piece_value(world, jnp.clip(which - num_affine, 0, world.num_pieces - 1),
                                 y_end[:3])[1]
            y_new, d_new, logged = act(world, all_planes, d, which, t_end, y_end, rate, normal)
            if save_samples:
                in_stage = (grid >= t) & (grid <= t_end) & ~done
                sample_t = jnp.where(in_stage, grid, sample_t)
                samples = jnp.where(in_stage[:, None], sol.ys[:-1], samples)
            y_next = jnp.where(fired, y_new, jnp.where(done, y, y_end))
            d_next = jax.tree.map(lambda new, old: jnp.where(fired, new, old), d_new, d)
            d_next = d_next._replace(max_y=jnp.where(done, d.max_y,
                                                     jnp.maximum(d_next.max_y, y_end[1])))
            done_next = done | ~fired | (d_next.mode == ENDED)
            t_next = jnp.where(done, t, t_end)
            return (t_next, y_next, d_next, done_next, sample_t, samples), logged._replace(
                acted=fired)

        init = (jnp.zeros((), dtype), y0, initial_discrete(world, y0, num_all),
                jnp.asarray(False), jnp.full(grid.shape, jnp.nan, dtype),
                jnp.full(grid.shape + (9,), jnp.nan, dtype))
        (t_end, y_end, d, _, sample_t, samples), log = jax.lax.scan(stage, init, None,
                                                                     length=stages)
        # Report the caller's planes only (not the approach planes).
        d = d._replace(found=d.found[:num_planes])
        sol = solution_from_log(d, log, y0, t_end, y_end, sample_t, samples, num_planes,
                                world.max_contacts)
        # Out of stages before t_max: more events than the static budget.
        short = (d.mode != ENDED) & (t_end < t_max - 1e-9)
        return sol._replace(end_reason=jnp.where(short, CONTACT_LIMIT, sol.end_reason))
