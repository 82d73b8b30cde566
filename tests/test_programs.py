"""The exported-program cache: same results as jit, loaded from disk, keyed on what it traced."""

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
