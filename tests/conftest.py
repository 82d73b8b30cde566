"""Test configuration: float64 everywhere, set once here (as the CLI does at start-up)."""

import jax

jax.config.update("jax_enable_x64", True)
