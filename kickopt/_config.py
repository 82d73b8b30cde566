"""Process-wide JAX settings, applied once where the CLI starts (tests do it in conftest)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """The persistent compilation cache: $KICKOPT_CACHE_DIR, else $XDG_CACHE_HOME/kickopt/jax."""
    if os.environ.get("KICKOPT_CACHE_DIR"):
        return Path(os.environ["KICKOPT_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "kickopt" / "jax"


# XLA:CPU's fusion emitters compile each fused kernel through MLIR, at about 10 ms a kernel
# here; the older elemental emitters take about 60 % of that for the same programs and run
# them as fast (benchmarks/README.md, "Start-up": the solver compiles in 2.0 s instead of
# 3.3 s and runs in the same 40-46 ms). A flag the user sets in XLA_FLAGS wins.
FAST_COMPILE_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)


def _fast_compile_flags() -> None:
    # Read when JAX creates its CPU client, at the first computation: set before that.
    flags = os.environ.get("XLA_FLAGS", "")
    for flag in FAST_COMPILE_FLAGS:
        if flag.split("=")[0] not in flags:
            flags = f"{flags} {flag}".strip()
    os.environ["XLA_FLAGS"] = flags


def configure_jax() -> None:
    """float64 everywhere, fast-compiling XLA flags, a persistent compilation cache and the
    exported-program cache of :mod:`kickopt._programs` (both off with KICKOPT_NO_CACHE=1).

    Compile time is user-facing in a CLI, so every compiled program is cached on disk. Host
    callbacks would keep a program out of that cache; the diffrax solves run with
    ``throw=False`` so that they have none (tests/test_cli.py checks the lowered programs).
    """
    _fast_compile_flags()
    import jax

    jax.config.update("jax_enable_x64", True)
    if os.environ.get("KICKOPT_NO_CACHE") != "1":
        path = cache_dir()
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            return  # a read-only home still runs, just without the cache
        jax.config.update("jax_compilation_cache_dir", str(path))
        from . import _programs

        _programs.enable(path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
