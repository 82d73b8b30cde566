"""Inverse solver: round trips to 1 mm, the vacuum closed form, unreachable targets, robust."""

import math

import jax.numpy as jnp
import pytest

import kickopt as k
from kickopt import _solve
from kickopt._cli import main


@pytest.fixture(scope="module")
def penalty_vacuum():
    return k.futsal_penalty(), k.Vacuum()


def test_vacuum_penalty_closed_form_and_round_trip(penalty_vacuum):
    scenario, model = penalty_vacuum
    speed = 15.0
    targets = [(-1.0, 1.5), (0.8, 1.2), (0.3, 0.6)]
    for tx, tz in targets:
        res = k.solve(scenario, (tx, tz), model, free=("elevation", "azimuth"),
                      fixed=k.Kick(speed, 0.3, 0.0))
        flight = k.simulate(res.kick, scenario, model)
        x, _, z = (float(v) for v in flight.crossing_position_m)
        assert math.hypot(x - tx, z - tz) <= 1e-3
        # Closed form: z = z0 + d tan(a) - g d^2 / (2 v^2 cos^2 a), the low root.
        d, h, g = math.hypot(tx, 6.0), tz - 0.1, 9.81
        q = g * d * d / (2 * speed * speed)
        tan_a = (d - math.sqrt(d * d - 4 * q * (q + h))) / (2 * q)
        assert abs(float(res.kick.elevation_rad) - math.atan(tan_a)) < 1e-5


def test_solve_compiles_once(penalty_vacuum):
    scenario, model = penalty_vacuum
    # Same shapes and structures, new numbers: no retrace (the jit cache size stays put).
    before = _solve._solve._cached._cache_size()
    k.solve(scenario, (-0.5, 1.0), model, free=("elevation", "azimuth"),
            fixed=k.Kick(17.0, 0.3, 0.0))
    assert _solve._solve._cached._cache_size() == before


def test_corner_aero_round_trip_and_cli(capsys):
    scenario = k.corner()
    model = k.Aero.for_ball(k.FOOTBALL.ball)
    # Target alone (no clean-entry constraint): the far top corner is hit, but not cleanly.
    res = k.solve(scenario, (3.5, 2.28), model, entry_clearance_m=None)
    flight = k.simulate(res.kick, scenario, model)
    x, _, z = (float(v) for v in flight.crossing_position_m)
    assert math.hypot(x - 3.5, z - 2.28) <= 1e-3
    assert int(flight.outcome) == k.Outcome.WOODWORK
    # With it (the default), a reachable target is a clean goal with room to spare.
    res = k.solve(scenario, (0.0, 1.5), model)
    flight = k.simulate(res.kick, scenario, model)
    x, _, z = (float(v) for v in flight.crossing_position_m)
    assert math.hypot(x, z - 1.5) <= 1e-3
    assert int(flight.outcome) == k.Outcome.GOAL
    assert float(_solve.entry_margin(flight.crossing_position_m, flight.crossing_velocity_mps,
                                     scenario)) >= 0.025 - 1e-4
    # The far top corner from a corner is not a clean goal: exit 3, one line, why.
    code = main(["solve", "--target", "top-corner"])
    out, err = capsys.readouterr()
    assert code == 3 and out == ""
    assert "puts a corner into top-corner as a clean goal" in err and "clips" in err
    assert err.count("\n") == 1
    # A target that is not itself a clean goal is refused before any search.
    assert main(["solve", "--scenario", "futsal-penalty", "--target", "band"]) == 3
    assert "is not a clean goal" in capsys.readouterr().err
    # Unreachable: no 12 m/s kick gets a corner to the goal.
    code = main(["solve", "--target", "centre", "--max-speed", "12", "--json"])
    err = capsys.readouterr().err
    assert code == 3
    assert "no kick up to 12 m/s reaches centre" in err and "raise --max-speed" in err
    assert err.count("\n") == 1


def test_robust_beats_effort(penalty_vacuum):
    scenario, model = penalty_vacuum
    noise = k.Noise(0.5, math.radians(1.0), math.radians(1.0), 0.0)
    target = (-1.1, 1.6)
    kw = dict(free=("speed", "elevation", "azimuth"), fixed=k.Kick(20.0, 0.3, 0.0),
              noise=noise)
    effort = k.solve(scenario, target, model, prefer="effort", **kw)
    robust = k.solve(scenario, target, model, prefer="robust", **kw)
    pe = k.p_goal(effort.kick, scenario, model, noise, seed=1)
    pr = k.p_goal(robust.kick, scenario, model, noise, seed=1)
    assert float(robust.miss_m) <= 1e-3
    assert pr >= pe - 0.01
    assert jnp.isfinite(robust.kick.speed_mps)
