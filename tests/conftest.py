"""Test configuration: float64 everywhere, set once here (as the CLI does at start-up)."""

import os

import jax
import pytest

from kickopt._config import FAST_COMPILE_FLAGS

jax.config.update("jax_enable_x64", True)
# The CLI's fast-compiling XLA flags (read when JAX creates its CPU client, at the first
# computation): what users run, and a third less compile time in the suite.
os.environ["XLA_FLAGS"] = " ".join([os.environ.get("XLA_FLAGS", ""), *FAST_COMPILE_FLAGS]).strip()


@pytest.fixture(scope="session")
def _cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("kickopt-cache")


@pytest.fixture(autouse=True)
def _private_cache(monkeypatch, _cache_dir):
    # Tests that run the CLI's main() in-process turn its on-disk caches on: in a directory
    # of the test session's own, never the user's.
    monkeypatch.setenv("KICKOPT_CACHE_DIR", str(_cache_dir))


@pytest.fixture(scope="session")
def vision_goal_clip(tmp_path_factory):
    """A short two-camera 120 fps clip of a 22 m/s shot into the goal, rendered once for the
    session (the end-to-end tests of ``kickopt judge`` and of the wristband share it)."""
    from vision import make_scene, render_scene

    scene = make_scene("shot", seed=11, speed_mps=22.0, target_xz=(1.2, 0.9), cams=2,
                       fps=120.0, image_size=(480, 270))
    root = tmp_path_factory.mktemp("vision-goal") / "clip"
    render_scene(scene, root, supersample=1)
    return scene, root
