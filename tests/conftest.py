"""Test configuration: float64 everywhere, set once here (as the CLI does at start-up)."""

import jax
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(scope="session")
def _cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("kickopt-cache")


@pytest.fixture(autouse=True)
def _private_cache(monkeypatch, _cache_dir):
    # Tests that run the CLI's main() in-process turn its on-disk caches on: in a directory
    # of the test session's own, never the user's.
    monkeypatch.setenv("KICKOPT_CACHE_DIR", str(_cache_dir))
