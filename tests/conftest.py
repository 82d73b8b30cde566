"""Test configuration: float64 everywhere, set once here (as the CLI does at start-up)."""

import os

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
