"""Host values onto the device without compiling anything."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array


def as_array(value, dtype=None) -> Array:
    """``jnp.asarray`` that puts host values (numbers, lists, numpy arrays) on the device
    with ``jax.device_put``.

    ``jnp.asarray`` of a host value runs a small jitted program, and each new signature
    compiles one: a dozen of them cost a quarter of a second of a cold ``kickopt`` start.
    JAX arrays and tracers pass through ``jnp.asarray``, so this also works under ``jit``.

    Arguments:
        value: the value.
        dtype: optional dtype.

    Returns:
        A JAX array.
    """
    if isinstance(value, jax.Array):
        return jnp.asarray(value, dtype=dtype)
    return jax.device_put(np.asarray(value, dtype=dtype))
