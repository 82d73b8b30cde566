"""Batched simulation: many kicks in cache-sized chunks, sharded over the available devices."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._flight import Flight, default_model, simulate_unjitted
from ._integrate import RK4, AbstractIntegrator
from ._kick import Kick
from ._models import AbstractModel
from ._scenario import Scenario, program_key


@eqx.filter_jit
def _run(kicks, scenario, model, integrator, devices, save_samples=False, whole_flight=True):
    one = jax.vmap(lambda k: simulate_unjitted(k, scenario, model, integrator, save_samples,
                                               whole_flight))

    def per_device(block):  # (chunks, chunk): one chunk after another, each vectorised
        return jax.lax.map(one, block)

    if len(devices) > 1 and isinstance(integrator, RK4):
        # shard_map keeps each device's chunk loop local. diffrax's root finder cannot be
        # traced under shard_map (optimistix's closure conversion), so a diffrax batch is
        # left to the partitioner through the input's sharding instead.
        mesh = Mesh(np.asarray(devices), ("d",))
        return jax.shard_map(
            jax.vmap(per_device), mesh=mesh, in_specs=PartitionSpec("d"),
            out_specs=PartitionSpec("d"), check_vma=False,
        )(kicks)
    return jax.vmap(per_device)(kicks)


def simulate_batch(
    kicks: Kick,
    scenario: Scenario,
    model: AbstractModel | None = None,
    integrator: AbstractIntegrator | None = None,
    *,
    chunk_size: int = 256,
    save_samples: bool = False,
    whole_flight: bool = True,
) -> Flight:
    """Simulate a 1-D batch of kicks.

    Vectorised over chunks of ``chunk_size`` kicks, which keeps each step's working set in
    cache (a plain ``vmap`` over 10^5 kicks streams every intermediate through memory and is
    about twice as slow on a CPU), and sharded over all of ``jax.devices()`` (on a CPU, start
    the process with ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` to use N cores).

    Arguments:
        kicks: a :class:`Kick` whose fields have shape ``(n,)``.
        scenario, model, integrator: as for :func:`simulate`.
        chunk_size: kicks per vectorised chunk.
        save_samples: keep each flight's samples (``flight.solution.samples``: a state per
            integrator step and event, memory ``n`` times one flight's).
        whole_flight: the whole flight, contacts included, as :func:`simulate` judges it;
            ``False``: the contact-free flight to the first ground contact, clean entries
            only (several times cheaper: benchmarks/README.md, "Contacts").

    Returns:
        A :class:`Flight` whose fields have a leading axis of length ``n``.
    """
    fields = [jnp.asarray(v, dtype=float) for v in kicks]
    n = max(int(np.prod(v.shape)) for v in fields)
    kicks = Kick(*(jnp.broadcast_to(v, (n,)) for v in fields))  # scalars apply to every kick
    model = default_model(scenario) if model is None else model
    integrator = RK4() if integrator is None else integrator
    devices = tuple(jax.devices())
    chunk = max(1, min(chunk_size, math.ceil(n / len(devices))))
    per_device = math.ceil(n / (chunk * len(devices)))
    total = per_device * chunk * len(devices)
    # Pad with copies of the first kick; the padding is cut off again below.
    padded = jax.tree.map(
        lambda a: jnp.concatenate([a, jnp.broadcast_to(a[:1], (total - n,))]).reshape(
            len(devices), per_device, chunk
        ),
        kicks,
    )
    if len(devices) > 1:
        sharding = NamedSharding(Mesh(np.asarray(devices), ("d",)), PartitionSpec("d"))
        padded = jax.device_put(padded, sharding)
    out = _run(padded, program_key(scenario), model, integrator, devices, save_samples,
               whole_flight)
    return jax.tree.map(lambda a: a.reshape((total,) + a.shape[3:])[:n], out)
