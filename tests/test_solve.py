"""Inverse solver: round trips to 1 mm, closed forms, least effort, unreachable targets, robust."""

import json
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import kickopt as k
from kickopt import _solve
from kickopt._cli import main


@pytest.fixture(scope="module")
def penalty_vacuum():
    return k.futsal_penalty(), k.Vacuum()


def _crossing_miss(flight, target):
    x, _, z = (float(v) for v in flight.crossing_position_m)
    return math.hypot(x - target[0], z - target[1])


def test_vacuum_penalty_closed_form_and_round_trip(penalty_vacuum):
    scenario, model = penalty_vacuum
    speed = 15.0
    for tx, tz in [(-1.0, 1.5), (0.8, 1.2), (0.3, 0.6)]:
        res = k.solve(scenario, (tx, tz), model, free=("elevation", "azimuth"),
                      fixed=k.Kick(speed, 0.3, 0.0))
        flight = k.simulate(res.kick, scenario, model)
        assert _crossing_miss(flight, (tx, tz)) <= 1e-3
        # Closed form: z = z0 + d tan(a) - g d^2 / (2 v^2 cos^2 a), the low root.
        d, h, g = math.hypot(tx, 6.0), tz - 0.1, 9.81
        q = g * d * d / (2 * speed * speed)
        tan_a = (d - math.sqrt(d * d - 4 * q * (q + h))) / (2 * q)
        assert abs(float(res.kick.elevation_rad) - math.atan(tan_a)) < 1e-5
        assert abs(float(res.kick.azimuth_rad) - math.atan2(tx, 6.0)) < 1e-6


def test_least_effort_is_the_minimum_speed_kick(penalty_vacuum):
    # Without spin, least effort is least speed: in vacuum the slowest kick to a point at
    # distance d and height h has v^2 = g (h + sqrt(d^2 + h^2)), at tan(a) = v^2 / (g d).
    scenario, model = penalty_vacuum
    for tx, tz in [(0.9, 0.45), (-1.2, 0.8)]:
        res = k.solve(scenario, (tx, tz), model, free=("speed", "elevation", "azimuth"),
                      entry_clearance_m=None)
        d, h, g = math.hypot(tx, 6.0), tz - 0.1, 9.81
        v_min = math.sqrt(g * (h + math.hypot(d, h)))
        assert float(res.miss_m) < 1e-6
        assert abs(float(res.kick.speed_mps) - v_min) < 1e-4
        assert abs(float(res.kick.elevation_rad) - math.atan(v_min**2 / (g * d))) < 1e-3


def test_search_traces_once(monkeypatch, penalty_vacuum):
    scenario, model = penalty_vacuum
    counted = eqx.debug.assert_max_traces(_solve._search_unjitted, max_traces=1)
    monkeypatch.setattr(_solve, "_search", eqx.filter_jit(counted))
    # New numbers of every kind (target, fixed speed, bounds, clearances, spot): one trace.
    k.solve(scenario, (-0.5, 1.0), model, free=("elevation", "azimuth"),
            fixed=k.Kick(17.0, 0.3, 0.0))
    k.solve(scenario, (0.7, 0.4), model, free=("elevation", "azimuth"),
            fixed=k.Kick(21.0, 0.2, 0.0), bounds=k.default_bounds(30.0), clearance_m=0.1,
            entry_clearance_m=0.01)
    k.solve(k.futsal_second_penalty(), (0.2, 1.2), model, free=("elevation", "azimuth"),
            fixed=k.Kick(19.0, 0.3, 0.0))
    assert eqx.debug.get_num_traces(counted) == 1


@pytest.mark.parametrize("prefer", ["effort", "robust"])
def test_search_jacobians_match_finite_differences(prefer, monkeypatch):
    # The search's derivatives ride through the shooting loop as tangent columns (the
    # variational equations of RK4); central differences of the same discrete flight check
    # them, over the wall and goal planes, the entry geometry and the robust objective.
    captured = []
    monkeypatch.setattr(_solve, "_search", lambda *inputs: captured.append(inputs))
    k.solve(k.free_kick(), (-3.0, 2.0), prefer=prefer, free=_solve.PARAMETERS,
            num_noise_samples=4)
    (_, problem, robust), = captured

    @eqx.filter_jit
    def linearise(u, problem):
        return _solve._linearise(u, problem, robust)

    @eqx.filter_jit
    def values(u, problem):
        return (_solve._constraints(_solve._flight(u, problem).column(0), problem)[0],
                _solve._preference(u, problem, robust)[0])

    p = jnp.asarray([28.0, math.radians(16.0), math.radians(-4.0), 2 * math.pi * 4.0,
                     2 * math.pi * 1.5])
    u = _solve._unbounded(p, problem.bounds)
    terms, pref, jac, grad = linearise(u, problem)
    assert bool(terms.crossed)
    step = 1e-6
    for i in range(5):
        du = jnp.zeros(5).at[i].set(step)
        (c_hi, f_hi), (c_lo, f_lo) = values(u + du, problem), values(u - du, problem)
        np.testing.assert_allclose(np.asarray(jac[:, i]), np.asarray(c_hi - c_lo) / (2 * step),
                                   rtol=1e-5, atol=1e-6 * float(jnp.max(jnp.abs(jac))))
        assert abs(float(grad[i]) - float(f_hi - f_lo) / (2 * step)) <= 1e-5 * (
            1.0 + float(jnp.max(jnp.abs(grad))))


@pytest.mark.parametrize("seed", [0, 1])
def test_random_round_trips(seed):
    """Random reachable targets from several spots, aero: solve then simulate within 1 mm."""
    rng = np.random.default_rng(seed)
    cases = [
        (k.penalty(), 0.5),
        (k.free_kick(position_m=(float(rng.uniform(-8, 8)), float(rng.uniform(-26, -20)))),
         0.4),
        (k.futsal_penalty(), 0.3),
        (k.corner(side="right" if seed else "left"), 1.2),
    ]
    for scenario, inset in cases:
        model = k.default_model(scenario)
        half = 0.5 * float(scenario.goal_width_m) - float(scenario.ball_radius_m) - inset
        top = float(scenario.goal_height_m) - float(scenario.ball_radius_m) - 0.3
        target = (float(rng.uniform(-half, half)), float(rng.uniform(0.4, top)))
        res = k.solve(scenario, target, model)
        flight = k.simulate(res.kick, scenario, model)
        assert bool(flight.crossed), (scenario.name, target)
        assert _crossing_miss(flight, target) <= 1e-3, (scenario.name, target)
        assert int(flight.outcome) == k.Outcome.GOAL, (scenario.name, target)
        if scenario.wall is not None:
            assert float(flight.wall_clearance_m) >= 0.05 - 1e-4


def test_round_trip_on_diffrax_and_seed_model():
    scenario = k.penalty()
    integrator = k.Diffrax()
    model = k.Aero.for_ball(k.FOOTBALL.ball)
    res = k.solve(scenario, (2.5, 1.9), model, integrator)
    flight = k.simulate(res.kick, scenario, model, integrator)
    assert _crossing_miss(flight, (2.5, 1.9)) <= 1e-3
    # The seed's own model (fixed spin axis, its K): the solver inverts it too.
    seed = k.SeedCorner()
    res = k.solve(scenario, (-1.0, 1.0), seed, free=("speed", "elevation", "azimuth"))
    flight = k.simulate(res.kick, scenario, seed)
    assert _crossing_miss(flight, (-1.0, 1.0)) <= 1e-3


def test_free_kick_clears_the_wall_and_dips_under_the_bar():
    scenario = k.free_kick(position_m=(-3.0, -21.0), wall_players=5, wall_height_m=2.0)
    model = k.default_model(scenario)
    for target in [(3.4, 2.2), (-3.3, 0.5)]:
        res = k.solve(scenario, target, model, clearance_m=0.1)
        flight = k.simulate(res.kick, scenario, model)
        assert int(flight.outcome) == k.Outcome.GOAL
        assert _crossing_miss(flight, target) <= 1e-3
        assert float(flight.wall_clearance_m) >= 0.1 - 1e-4
        assert float(res.entry_margin_m) >= 0.0


def test_corner_top_corner_is_not_a_clean_goal(capsys):
    scenario = k.corner()
    model = k.Aero.for_ball(k.FOOTBALL.ball)
    # Target alone (no clean-entry constraint): the far top corner is hit, but not cleanly.
    res = k.solve(scenario, (3.5, 2.28), model, entry_clearance_m=None)
    flight = k.simulate(res.kick, scenario, model)
    assert _crossing_miss(flight, (3.5, 2.28)) <= 1e-3
    assert int(flight.outcome) == k.Outcome.WOODWORK
    code = main(["solve", "--target", "top-corner"])
    out, err = capsys.readouterr()
    assert code == 3 and out == ""
    assert "puts a corner into top-corner as a clean goal" in err and "clips" in err
    assert err.count("\n") == 1


def test_unreachable_targets_exit_3(capsys):
    # A target that is not itself a clean goal is solved for, and the output says so: seed
    # 001's band, 1.40 m out, has the futsal ball touching the post (inner face 1.50 m).
    code = main(["solve", "--scenario", "futsal-penalty", "--target", "band", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["miss_m"] <= 1e-3
    assert report["outcome"] != "goal"
    assert any("is not a clean goal" in note for note in report["notes"])
    # Beyond the speed bound: no 12 m/s kick gets a corner to the goal.
    code = main(["solve", "--target", "centre", "--max-speed", "12", "--json"])
    out, err = capsys.readouterr()
    assert code == 3 and out == ""
    assert "no kick up to 12 m/s reaches centre" in err and "raise --max-speed" in err
    assert err.count("\n") == 1
    # Under a too-high wall: a flat kick (13 deg) into the top corner scores with no wall,
    # but not over (or around) a 10-player wall 2.2 m high.
    flat = ["solve", "--scenario", "free-kick", "--elevation", "13", "--target", "top-left"]
    assert main(flat + ["--wall-players", "0"]) == 0
    capsys.readouterr()
    code = main(flat + ["--wall-players", "10", "--wall-height", "2.2"])
    err = capsys.readouterr().err
    assert code == 3
    assert "over a 2.20 m wall" in err and "free topspin" in err and err.count("\n") == 1


def test_cli_never_reports_a_goal_it_did_not_simulate(monkeypatch, capsys):
    real = _solve.solve

    def lying(*args, **kwargs):
        res = real(*args, **kwargs)
        if res is None:  # the CLI's prefetch: nothing ran, nothing to lie about
            return res
        # The search claims success for a kick that misses by a metre.
        wrong = res.kick._replace(azimuth_rad=res.kick.azimuth_rad + 0.1)
        return res._replace(kick=wrong, miss_m=jnp.asarray(0.0))

    monkeypatch.setattr(_solve, "solve", lying)
    code = main(["solve", "--scenario", "penalty", "--target", "centre"])
    assert code == 3
    assert "reaches centre" in capsys.readouterr().err


def test_cli_json_reproduces_with_simulate(capsys):
    code = main(["solve", "--scenario", "free-kick", "--target", "top-corner", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(report) >= {"kick", "target", "crossing", "miss_m", "outcome", "p_goal",
                           "tolerances", "iterations", "wall_time_s", "model", "scenario"}
    assert report["outcome"] == "goal" and report["miss_m"] <= 1e-3
    assert 0.0 < report["p_goal"] <= 1.0
    kick = report["kick"]
    code = main(["simulate", "--scenario", "free-kick", "--json",
                 "--speed", str(kick["speed_mps"]), "--elevation", str(kick["elevation_deg"]),
                 "--azimuth", str(kick["azimuth_deg"]), "--sidespin", str(kick["sidespin_rps"]),
                 "--topspin", str(kick["topspin_rps"])])
    sim = json.loads(capsys.readouterr().out)
    assert code == 0
    crossing = sim["crossing"]
    assert math.hypot(crossing["x"] - report["target"]["x"],
                      crossing["z"] - report["target"]["z"]) <= 1e-3
    for name, window in report["tolerances"].items():
        assert window["minus"] is not None and window["minus"] >= 0.0, name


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
    assert float(robust.kick.speed_mps) > float(effort.kick.speed_mps)


def test_cli_table_plot_and_bad_flags(capsys, tmp_path):
    png = tmp_path / "solve.png"
    code = main(["solve", "--scenario", "penalty", "--target", "top-right", "--plot", str(png)])
    out = capsys.readouterr().out
    assert code == 0
    for row in ("kick", "crossing", "miss", "outcome", "frame clearance", "speed at goal line",
                "P(goal)", "tolerance elevation", "tolerance azimuth", "iterations",
                "wall time"):
        assert f"\n{row} " in out, row
    assert "km/h" in out and "GOAL" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for argv, flag in [
        (["--free", "speed,bogus"], "--free"),
        (["--speed", "27", "--free", "speed,elevation"], "--speed"),
        (["--noise", "speed=x"], "--noise"),
        (["--max-speed", "100"], "--max-speed"),
        (["--clearance", "-1"], "--clearance"),
        (["--target", "nowhere"], "--target"),
        (["--plot", "out.jpg"], "--plot"),
    ]:
        try:
            code = main(["solve", "--scenario", "penalty", *argv])
        except SystemExit as exit_:  # argparse's own errors
            code = exit_.code
        err = capsys.readouterr().err
        assert code == 2, argv
        assert flag in err and err.count("\n") == 1 and "Traceback" not in err, (argv, err)
