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
        return (_solve._constraints(_solve.flight_with_tangents(u, problem).column(0), problem)[0],
                _solve._preference(u, problem, robust)[0])

    p = jnp.asarray([28.0, math.radians(16.0), math.radians(-4.0), 2 * math.pi * 4.0,
                     2 * math.pi * 1.5])
    u = _solve.unbounded(p, problem.bounds)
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


def _simulate_report(capsys, scenario_flags, kick):
    code = main(["simulate", *scenario_flags, "--json",
                 "--speed", repr(kick["speed_mps"]), "--elevation", repr(kick["elevation_deg"]),
                 "--azimuth", repr(kick["azimuth_deg"]), "--sidespin", repr(kick["sidespin_rps"]),
                 "--topspin", repr(kick["topspin_rps"])])
    assert code == 0
    return json.loads(capsys.readouterr().out)


def _in_region(report, x, z):
    box = report["target"]["region"]
    return box["x_lo"] <= x <= box["x_hi"] and box["z_lo"] <= z <= box["z_hi"]


def test_corner_top_corner_is_a_region_and_its_exact_point_is_not_a_clean_goal(capsys):
    scenario = k.corner()
    model = k.Aero.for_ball(k.FOOTBALL.ball)
    # The exact point 0.16 m inside the far post and bar, target alone (no clean-entry
    # constraint): it is hit, but the ball clips the frame on the way in.
    res = k.solve(scenario, (3.5, 2.28), model, entry_clearance_m=None)
    # On the contact-free path the search plans on, it is hit ...
    checked = k.verify(res.kick, scenario, model, k.RK4())
    assert _crossing_miss(checked.planned, (3.5, 2.28)) <= 1e-3
    # ... but the whole flight meets a post or the bar on the way in and is no goal.
    flight = checked.flight
    frame = np.asarray(flight.contact_surface)
    assert np.any((frame >= 1) & (frame <= 3))
    assert int(flight.outcome) != k.Outcome.GOAL
    # As a point it is exit 3, with the reason and the nearest clean goal as a ready flag.
    code = main(["solve", "--target=3.5,2.28"])
    out, err = capsys.readouterr()
    assert code == 3 and out == ""
    assert "as a clean goal" in err and "clips the far post" in err and err.count("\n") == 1
    flag = err.split("--target=")[-1].split()[0]
    nx, nz = (float(v) for v in flag.split(","))
    assert 0.05 < math.hypot(nx - 3.5, nz - 2.28) < 1.0
    # The named target is the corner region: the first command a user types scores there,
    # and simulate reproduces it.
    code = main(["solve", "--target", "top-corner", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["status"] == "successful" and report["outcome"] == "goal"
    c = report["crossing"]
    assert _in_region(report, c["x"], c["z"])
    assert report["target"]["x"] == pytest.approx(3.66 - 0.11 - 0.05)
    sim = _simulate_report(capsys, [], report["kick"])
    assert sim["outcome"] == "goal"
    assert math.hypot(sim["crossing"]["x"] - c["x"], sim["crossing"]["z"] - c["z"]) < 1e-6


def test_nearest_clean_goal_is_near_the_exact_point_and_the_named_flag_scores(capsys):
    # --prefer effort: the clean goal nearest the exact point, with what keeps it away.
    code = main(["solve", "--target", "top-corner", "--prefer", "effort", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["outcome"] == "goal"
    distance = report["distance_m"]
    assert 0.05 < distance <= 0.75 * math.sqrt(2)
    assert "clip" in report["limit"]
    # No clean goal lies much nearer: 5 cm closer to the exact point along the same line,
    # as a point, is no clean goal.
    c, t = report["crossing"], report["target"]
    f = 1.0 - 0.05 / distance
    closer = (t["x"] + f * (c["x"] - t["x"]), t["z"] + f * (c["z"] - t["z"]))
    assert main(["solve", f"--target={closer[0]:.4f},{closer[1]:.4f}"]) == 3
    capsys.readouterr()


def test_regions_and_exit_codes(capsys):
    # Seed 001's band is a region: the clean goal nearest its exact point (1.40 m out, where
    # the futsal ball touches the post) lies in it, and it scores.
    code = main(["solve", "--scenario", "futsal-penalty", "--target", "band", "--speed", "20",
                 "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["outcome"] == "goal"
    assert 1.70 <= report["crossing"]["z"] <= 1.85
    # A point that is no goal is exit 3, never exit 0 with woodwork or wide.
    for argv in (["--scenario", "penalty", "--target=6,1"],
                 ["--scenario", "futsal-penalty", "--target=-1.45,1.775", "--speed", "20"]):
        code = main(["solve", *argv, "--json"])
        out, err = capsys.readouterr()
        assert code == 3 and json.loads(out)["status"] != "successful", argv
        assert err.count("\n") == 1
    # Beyond the speed bound: no 12 m/s kick gets a corner to the goal.
    code = main(["solve", "--target", "centre", "--max-speed", "12"])
    out, err = capsys.readouterr()
    assert code == 3 and out == ""
    assert "no kick up to 12 m/s reaches centre" in err and "raise --max-speed" in err
    assert err.count("\n") == 1
    # Under a too-high wall: a flat kick (13 deg) into the top corner scores with no wall,
    # but not over (or around) a 10-player wall 2.2 m high.
    flat = ["solve", "--scenario", "free-kick", "--elevation", "13", "--target", "top-left",
            "--prefer", "effort"]
    assert main(flat + ["--wall-players", "0"]) == 0
    capsys.readouterr()
    code = main(flat + ["--wall-players", "10", "--wall-height", "2.2"])
    err = capsys.readouterr().err
    assert code == 3
    assert "over a 2.20 m wall" in err and "free topspin" in err and err.count("\n") == 1


def test_cli_never_reports_a_goal_it_did_not_simulate(monkeypatch, capsys):
    import kickopt._find as find

    real = find.solve

    def lying(*args, **kwargs):
        res = real(*args, **kwargs)
        # The search claims success for a kick that misses by a metre.
        wrong = res.kick._replace(azimuth_rad=res.kick.azimuth_rad + 0.1)
        return res._replace(kick=wrong, miss_m=jnp.asarray(0.0))

    monkeypatch.setattr(find, "solve", lying)
    code = main(["solve", "--scenario", "penalty", "--target=0.5,1.2"])
    assert code == 3
    assert "reaches" in capsys.readouterr().err


def test_robust_region_search_on_the_free_kick(capsys):
    # The default answer on the free kick into the top corner is one a player can use: its
    # aim free inside the region, P(goal) under the default noise at least 0.75 (the
    # least-effort kick into the exact corner has about 0.22), and it says what it trades.
    code = main(["solve", "--scenario", "free-kick", "--target", "top-corner", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["prefer"] == "robust" and report["outcome"] == "goal"
    c = report["crossing"]
    assert _in_region(report, c["x"], c["z"])
    assert report["p_goal"] >= 0.75
    trade = report["trade"]
    assert report["p_goal"] > trade["p_goal"] + 0.3
    assert trade["change"]["speed_mps"] == pytest.approx(
        report["kick"]["speed_mps"] - trade["kick"]["speed_mps"])
    # P(goal) counted independently: the same noise, simulated kick by kick through the API.
    rng = np.random.default_rng(123)
    kick = k.Kick.from_cli_units(*(report["kick"][key] for key in (
        "speed_mps", "elevation_deg", "azimuth_deg", "sidespin_rps", "topspin_rps")))
    sigma = np.asarray(k.Noise().sigma())
    p = np.asarray([float(v) for v in tuple(kick)[:5]])
    draws = p + rng.standard_normal((2000, 5)) * sigma
    batch = k.simulate_batch(k.Kick(*draws.T, np.zeros(2000)), k.free_kick())
    goals = (np.asarray(batch.outcome) == k.Outcome.GOAL) & (
        np.asarray(batch.wall_clearance_m) >= 0.05)
    assert abs(goals.mean() - report["p_goal"]) < 4 * math.sqrt(0.25 / 2000) + 0.01
    for window in report["tolerances"].values():
        assert window["scores"]
        assert window["minus"] is None or window["minus"] <= 0.0
        assert window["plus"] is None or window["plus"] >= 0.0


def test_cli_json_reproduces_with_simulate(capsys):
    code = main(["solve", "--scenario", "free-kick", "--target=-3.0,1.9", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(report) >= {"status", "kick", "target", "crossing", "distance_m", "outcome",
                           "p_goal", "tolerances", "iterations", "wall_time_s", "model",
                           "scenario"}
    assert report["outcome"] == "goal" and report["distance_m"] <= 1e-3
    assert 0.0 < report["p_goal"] <= 1.0
    sim = _simulate_report(capsys, ["--scenario", "free-kick"], report["kick"])
    crossing = sim["crossing"]
    assert math.hypot(crossing["x"] + 3.0, crossing["z"] - 1.9) <= 1e-3
    # One signed convention: minus <= 0 <= plus, "below resolution" as its own field.
    for name, window in report["tolerances"].items():
        assert window["minus"] is None or window["minus"] <= 0.0, name
        assert window["plus"] is None or window["plus"] >= 0.0, name
        assert (window["minus"] is None) == window["minus_below_resolution"], name


def test_tolerance_edges_against_a_direct_scan():
    # The window's edges are where the outcome changes: just inside scores, just outside not,
    # each checked with the evaluation integrator kick by kick.
    from kickopt._evaluate import TOLERANCE_UNITS, evaluation_integrator

    scenario = k.penalty()
    model = k.default_model(scenario)
    kick = k.Kick.from_cli_units(24.0, 6.0, 7.0, 2.0, 0.0)
    windows = k.tolerances(kick, scenario, model, ("elevation", "azimuth"))
    integrator = evaluation_integrator(k.RK4())
    contact_free = eqx.filter_jit(k.simulate_unjitted)
    for name, w in windows.items():
        i = {"elevation": 1, "azimuth": 2}[name]
        scale = TOLERANCE_UNITS[name][1]
        for edge in ("minus", "plus"):
            if w[edge] is None or w[f"{edge}_open"]:
                continue
            for offset, scores in ((w[edge], True), (w[edge] + math.copysign(
                    2 * w["resolution"], w[edge]), False)):
                p = list(tuple(kick)[:6])
                p[i] = float(p[i]) + offset * scale
                # The windows are of clean goals, on the contact-free flight.
                flight = contact_free(k.Kick(*(jnp.asarray(v, float) for v in p)), scenario,
                                      model, integrator, False, False)
                assert (int(flight.outcome) == k.Outcome.GOAL) is scores, (name, edge, offset)


def test_robust_beats_effort_on_a_point(penalty_vacuum):
    # Vacuum penalty: P(goal) of both answers counted by a closed form written here (the
    # parabola's crossing of y = r, judged against the opening), not by the code under test.
    scenario, model = penalty_vacuum
    noise = k.Noise(0.5, math.radians(1.0), math.radians(1.0), 0.0)
    target = (-1.1, 1.6)
    kw = dict(free=("speed", "elevation", "azimuth"), fixed=k.Kick(20.0, 0.3, 0.0),
              noise=noise)
    effort = k.solve(scenario, target, model, prefer="effort", **kw)
    robust = k.solve(scenario, target, model, prefer="robust", **kw)
    assert float(robust.miss_m) <= 1e-3

    def closed_form_p(kick, n=20000):
        rng = np.random.default_rng(5)
        v = float(kick.speed_mps) + 0.5 * rng.standard_normal(n)
        el = float(kick.elevation_rad) + math.radians(1.0) * rng.standard_normal(n)
        az = float(kick.azimuth_rad) + math.radians(1.0) * rng.standard_normal(n)
        vy, vx, vz = v * np.cos(el) * np.cos(az), v * np.cos(el) * np.sin(az), v * np.sin(el)
        t = (6.0 + 0.10) / vy  # the ball centre at y = r, the whole ball over the line
        x, z = vx * t, 0.10 + vz * t - 0.5 * 9.81 * t * t
        return np.mean((np.abs(x) <= 1.5 - 0.1) & (z <= 2.0 - 0.1) & (z >= 0.1))

    pe, pr = closed_form_p(effort.kick), closed_form_p(robust.kick)
    assert pr > pe + 0.05, (pe, pr)
    assert float(robust.kick.speed_mps) > float(effort.kick.speed_mps)
    # The code's own Monte Carlo agrees with the closed form.
    assert k.p_goal(robust.kick, scenario, model, noise, seed=1) == pytest.approx(pr, abs=0.03)


def test_cli_table_plot_and_bad_flags(capsys, tmp_path):
    png = tmp_path / "solve.png"
    code = main(["solve", "--scenario", "penalty", "--target", "top-right", "--plot", str(png)])
    out = capsys.readouterr().out
    assert code == 0
    for row in ("kick", "crossing", "distance", "outcome", "frame clearance",
                "speed at goal line", "P(goal)", "P(goal in region)", "tolerance elevation",
                "tolerance azimuth", "wall time"):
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
        (["--target=1e300,1"], "--target"),
        (["--target=1,0"], "--target"),
        (["--plot", "out.jpg"], "--plot"),
    ]:
        try:
            code = main(["solve", "--scenario", "penalty", *argv])
        except SystemExit as exit_:  # argparse's own errors
            code = exit_.code
        err = capsys.readouterr().err
        assert code == 2, argv
        assert flag in err and err.count("\n") == 1 and "Traceback" not in err, (argv, err)


@pytest.mark.parametrize("scenario_name, cli_kick", [
    # The default answers of `solve --scenario free-kick` and `solve` (corner), rounded.
    ("free-kick", (29.08, 12.54, -16.55, -8.19, 0.0)),
    ("corner", (37.64, 13.22, 14.76, 10.66, 0.0)),
])
def test_evaluation_step_judges_noisy_kicks_like_a_fine_step(scenario_name, cli_kick):
    # P(goal) and the tolerance windows run at the evaluation step: on noisy copies of the
    # solved kicks it must give the outcomes, crossings and wall gaps of 20x finer steps.
    from kickopt._evaluate import _outcomes, evaluation_integrator

    scenario = {"free-kick": k.free_kick, "corner": k.corner}[scenario_name]()
    model = k.default_model(scenario)
    kick = k.Kick.from_cli_units(*cli_kick)
    p = np.asarray([float(v) for v in tuple(kick)[:5]])
    sigma = np.asarray(k.Noise().sigma())[:5]
    noisy = p + np.random.default_rng(3).normal(size=(512, 5)) * sigma
    coarse = evaluation_integrator(k.RK4())
    fine = k.RK4(step_s=coarse.step_s / 20, t_max_s=coarse.t_max_s)
    codes, gaps, crossings = _outcomes(noisy, scenario, model, coarse)
    codes_ref, gaps_ref, crossings_ref = _outcomes(noisy, scenario, model, fine)
    np.testing.assert_array_equal(codes, codes_ref)
    assert len(set(codes_ref.tolist())) >= 2  # goals and misses both judged
    np.testing.assert_allclose(crossings, crossings_ref, rtol=0, atol=1e-4)
    has_gap = gaps_ref < 5.0
    np.testing.assert_allclose(gaps[has_gap], gaps_ref[has_gap], rtol=0, atol=1e-4)
