"""The exported-program cache: same results as jit, loaded from disk, keyed on what it traced;
and the other start-up measures (background compiles, host arrays, XLA flags)."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kickopt as k
from kickopt import _programs


def _crossing(kick, scenario, model, integrator):
    return k.simulate_unjitted(kick, scenario, model, integrator).crossing_position_m


@pytest.fixture
def cache(tmp_path):
    _programs.enable(tmp_path)
    yield tmp_path
    _programs.enable(None)


def test_exported_program_round_trip(cache, monkeypatch):
    kick = k.Kick.from_cli_units(25.0, 8.0, 4.0, 3.0)
    scenario, model = k.penalty(), k.Aero.for_ball(k.FOOTBALL.ball)
    direct = np.asarray(k.simulate(kick, scenario, model).crossing_position_m)
    first = _programs.call("crossing", _crossing, kick, scenario, model, k.RK4())
    np.testing.assert_allclose(np.asarray(first), direct, rtol=0, atol=1e-12)
    files = list((cache / "exported").glob("crossing-*.bin"))
    assert len(files) == 1
    # A new process: nothing in memory, the program comes from disk and is not traced again.
    _programs.enable(cache)

    def no_export(*args):
        raise AssertionError("traced again")

    monkeypatch.setattr(_programs, "_export", no_export)
    other = k.Kick.from_cli_units(22.0, 10.0, -3.0, -2.0)
    again = _programs.call("crossing", _crossing, other, scenario, model, k.RK4())
    expected = np.asarray(k.simulate(other, scenario, model).crossing_position_m)
    np.testing.assert_allclose(np.asarray(again), expected, rtol=0, atol=1e-12)


def test_key_follows_static_arguments_and_bad_files_are_replaced(cache):
    kick = k.Kick.from_cli_units(25.0, 8.0, 4.0, 3.0)
    scenario, model = k.penalty(), k.Aero.for_ball(k.FOOTBALL.ball)
    _programs.call("crossing", _crossing, kick, scenario, model, k.RK4())
    # Another step is another program (a static field), so another file.
    coarse = _programs.call("crossing", _crossing, kick, scenario, model, k.RK4(step_s=0.05))
    files = sorted((cache / "exported").glob("crossing-*.bin"))
    assert len(files) == 2
    expected = np.asarray(k.simulate(kick, scenario, model, k.RK4(step_s=0.05))
                          .crossing_position_m)
    np.testing.assert_allclose(np.asarray(coarse), expected, rtol=0, atol=1e-12)
    # A truncated file (a crash mid-write elsewhere) is exported afresh, not fatal.
    for path in files:
        path.write_bytes(path.read_bytes()[:100])
    _programs.enable(cache)
    out = _programs.call("crossing", _crossing, kick, scenario, model, k.RK4(step_s=0.05))
    np.testing.assert_allclose(np.asarray(out), expected, rtol=0, atol=1e-12)


def test_prefetch_compiles_in_the_background_and_the_call_uses_it(cache, monkeypatch):
    kick = k.Kick.from_cli_units(24.0, 9.0, 2.0, 4.0)
    scenario, model = k.penalty(), k.Aero.for_ball(k.FOOTBALL.ball)
    _programs.prefetch("crossing", _crossing, kick, scenario, model, k.RK4())
    _programs.prefetch("crossing", _crossing, kick, scenario, model, k.RK4())  # a no-op
    assert len(_programs._pending) == 1
    _programs.wait()

    def no_prepare(*args):
        raise AssertionError("prepared again")

    monkeypatch.setattr(_programs, "_prepare", no_prepare)
    other = k.Kick.from_cli_units(21.0, 12.0, -4.0, -1.0)
    out = _programs.call("crossing", _crossing, other, scenario, model, k.RK4())
    expected = np.asarray(k.simulate(other, scenario, model).crossing_position_m)
    np.testing.assert_allclose(np.asarray(out), expected, rtol=0, atol=1e-12)
    assert not _programs._pending
    assert len(list((cache / "exported").glob("crossing-*.bin"))) == 1


def test_a_warm_prefetch_loads_in_the_background_and_a_bad_file_falls_back(cache, monkeypatch):
    kick = k.Kick.from_cli_units(24.0, 9.0, 2.0, 4.0)
    scenario, model = k.penalty(), k.Aero.for_ball(k.FOOTBALL.ball)
    _programs.call("crossing", _crossing, kick, scenario, model, k.RK4())  # exported
    other = k.Kick.from_cli_units(21.0, 12.0, -4.0, -1.0)
    expected = np.asarray(k.simulate(other, scenario, model).crossing_position_m)
    prepared, real = [], _programs._prepare
    monkeypatch.setattr(_programs, "_prepare", lambda *a: prepared.append(1) or real(*a))
    for corrupt in (False, True):
        _programs.enable(cache)  # a new process
        prepared.clear()
        if corrupt:  # a file cut short: the call exports it afresh
            (path,) = (cache / "exported").glob("crossing-*.bin")
            path.write_bytes(path.read_bytes()[:100])
        _programs.prefetch("crossing", _crossing, kick, scenario, model, k.RK4())
        assert len(_programs._pending) == 1 and not prepared  # nothing done in this thread
        out = _programs.call("crossing", _crossing, other, scenario, model, k.RK4())
        np.testing.assert_allclose(np.asarray(out), expected, rtol=0, atol=1e-12)
        assert prepared == ([1] if corrupt else [])
    assert len(list((cache / "exported").glob("crossing-*.bin"))) == 1


def test_calls_inside_prefetching_only_prefetch(cache):
    kick = k.Kick.from_cli_units(23.0, 11.0, 1.0, 2.0)
    scenario, model = k.penalty(), k.Aero.for_ball(k.FOOTBALL.ball)
    reached = []
    with _programs.prefetching():
        _programs.call("crossing", _crossing, kick, scenario, model, k.RK4())
        reached.append(True)  # never: the block ends at the call, which returns nothing
    assert not reached
    assert len(_programs._pending) == 1
    out = _programs.call("crossing", _crossing, kick, scenario, model, k.RK4())
    expected = np.asarray(k.simulate(kick, scenario, model).crossing_position_m)
    np.testing.assert_allclose(np.asarray(out), expected, rtol=0, atol=1e-12)
    assert not _programs._pending


def test_prefetch_is_a_no_op_without_the_cache():
    kick = k.Kick.from_cli_units(24.0, 9.0, 2.0, 4.0)
    _programs.prefetch("crossing", _crossing, kick, k.penalty(),
                       k.Aero.for_ball(k.FOOTBALL.ball), k.RK4())
    assert not _programs._pending


def test_host_values_reach_the_device_without_compiling(caplog):
    from kickopt._arrays import as_array

    values = [np.arange(7.0).reshape(7, 1) * 0.5, [0.25, 1.5, 2.75, 3.0, 4.0], 2.5, True]
    with jax.log_compiles(), caplog.at_level("DEBUG"):
        arrays = [as_array(v) for v in values] + [as_array([1, 2, 3], float)]
    assert not [r for r in caplog.records if "Compiling" in r.getMessage()]
    # The control: jnp.asarray of a host array of a new shape does compile a program.
    with jax.log_compiles(), caplog.at_level("DEBUG"):
        jnp.asarray(np.full((11, 2), 0.5))
    assert [r for r in caplog.records if "Compiling" in r.getMessage()]
    for v, a in zip(values, arrays[:-1], strict=True):
        assert isinstance(a, jax.Array)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(v))
    assert arrays[-1].dtype == jnp.float64
    # Tracers pass through, so models and scenarios can still be built under jit.
    assert float(jax.jit(lambda x: as_array(x) * 2.0)(jnp.asarray(1.5))) == 3.0


def test_fast_compile_flags_do_not_override_the_user(monkeypatch):
    from kickopt import _config

    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    _config._fast_compile_flags()
    flags = os.environ["XLA_FLAGS"].split()
    assert flags == ["--xla_force_host_platform_device_count=2",
                     "--xla_cpu_use_fusion_emitters=false"]
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    _config._fast_compile_flags()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
