"""Sensitivities: the Jacobian against central finite differences of kickopt.simulate, the
tolerances against the outcome itself, and the command line's --json contract."""

import json

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import kickopt as ko
from kickopt import _sensitivity
from kickopt._cli import main
from kickopt._world import GROUND

SCENARIO = ko.free_kick()
VALUES = {"speed": 25.0, "elevation": 17.0, "azimuth": -10.0, "sidespin": -4.0, "topspin": 0.0,
          "cd_scale": 1.0, "cl_scale": 1.0, "drag_crisis_speed": 12.19, "air_density": 1.2,
          "wind_x": 0.0, "wind_y": 0.0, "spin_decay": 8.0}
KICK_ARGS = ("--scenario", "free-kick", "--speed", "25", "--elevation", "17", "--azimuth", "-10",
             "--sidespin", "-4")


@pytest.fixture(autouse=True)
def _no_user_cache(monkeypatch):
    monkeypatch.setenv("KICKOPT_NO_CACHE", "1")


def _flight(values, integrator=None):
    """The whole flight (what sensitivities differentiate and judge: README, "Whole and
    contact-free flights") of the kick and model the values describe, built directly."""
    v = values
    kick = ko.Kick.from_cli_units(v["speed"], v["elevation"], v["azimuth"], v["sidespin"],
                                  v["topspin"])
    model = ko.Aero.for_ball(ko.FOOTBALL.ball, cd_scale=v["cd_scale"], cl_scale=v["cl_scale"],
                             drag=ko.GoffCarreDrag(crisis_speed_mps=v["drag_crisis_speed"]),
                             air_density_kgpm3=v["air_density"],
                             wind_mps=(v["wind_x"], v["wind_y"], 0.0),
                             spin_decay_s=v["spin_decay"])
    kick = ko.Kick(*(jnp.asarray(v, float) for v in kick))
    return _simulate(kick, SCENARIO, model, ko.RK4() if integrator is None else integrator)


_simulate = eqx.filter_jit(ko.simulate_unjitted)


def _outputs(flight):
    return np.array([float(flight.crossing_position_m[0]), float(flight.crossing_position_m[2]),
                     float(flight.crossing_t_s), float(flight.margin_m)])


# A free kick that bounces 2.2 m short of the line and goes in: a goal of the whole flight,
# `short` for a contact-free one.
BOUNCE_IN = {**VALUES, "speed": 26.92, "elevation": 8.57, "azimuth": -12.37, "sidespin": -11.82}


@pytest.mark.parametrize("values", [VALUES, BOUNCE_IN], ids=["clean", "bounce-in"])
def test_jacobian_matches_central_differences_and_tolerances_the_outcome(values):
    base = _flight(values)
    assert int(base.outcome) == ko.Outcome.GOAL
    bounces = int(np.sum(np.asarray(base.contact_surface) == GROUND))
    assert bounces == (values is BOUNCE_IN)
    if bounces:
        assert float(base.contact_t_s[0]) < float(base.crossing_t_s)
    kick = ko.Kick.from_cli_units(*(values[n] for n in ("speed", "elevation", "azimuth",
                                                         "sidespin", "topspin")))
    outputs, jac = _sensitivity.jacobian(kick, SCENARIO)
    np.testing.assert_allclose(outputs, _outputs(base), rtol=1e-12)
    names = _sensitivity.default_parameters(ko.default_model(SCENARIO))
    assert tuple(names) == tuple(VALUES)
    for j, name in enumerate(names):
        h = 1e-4 * max(1.0, abs(values[name]))
        up = _outputs(_flight({**values, name: values[name] + h}))
        down = _outputs(_flight({**values, name: values[name] - h}))
        fd = (up - down) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-5, atol=1e-9, err_msg=name)

    tolerances = _sensitivity.tolerances(kick, SCENARIO)
    search = _sensitivity.search_integrator(ko.RK4())
    assert search.step_s == 0.1
    for name in ("speed", "azimuth", "sidespin"):
        for side, sign in (("minus", -1.0), ("plus", 1.0)):
            tol = tolerances[name][side]
            if tol is None:
                continue
            # Just inside the tolerance the kick still scores; just outside it does not,
            # and becomes what the tolerance says: exactly for the flights the search judged
            # (100 ms steps), and within 0.005 of the parameter's unit for the Jacobian's
            # 10 ms steps (measured: up to 0.0023 deg on the bar).
            for integrator, delta in ((search, 1e-6), (ko.RK4(), 5e-3)):
                at = {"inside": tol - delta, "outside": tol + delta}
                flights = {k: _flight({**values, name: values[name] + sign * d}, integrator)
                           for k, d in at.items()}
                assert int(flights["inside"].outcome) == ko.Outcome.GOAL, (name, side)
                label = ko.Outcome(int(flights["outside"].outcome)).label
                assert label == tolerances[name][f"{side}_outcome"], (name, side)
    # 0.51 m/s faster the clean kick meets the bar (slower, it bounces in); the bounce-in
    # meets the post at 6.7 deg less azimuth.
    name, side = ("speed", "plus") if values is VALUES else ("azimuth", "minus")
    assert tolerances[name][f"{side}_outcome"] == "woodwork"


def test_cli_json_contract(capsys):
    code = main(["sensitivity", *KICK_ARGS, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    keys = ("speed_mps", "elevation_deg", "azimuth_deg", "sidespin_rps", "topspin_rps",
            "cd_scale", "cl_scale", "drag_crisis_speed_mps", "air_density_kgpm3", "wind_x_mps",
            "wind_y_mps", "spin_decay_s")
    assert set(report["jacobian"]) == {"crossing_x_m", "crossing_z_m", "flight_time_s",
                                       "margin_m"}
    for row in report["jacobian"].values():
        assert tuple(row) == keys
    assert report["outcome"] == "goal" and set(report["tolerances"]) == set(keys)
    # Ranked by the crossing point's shift under the noise, largest first.
    shifts = [r["crossing_shift_m"] for r in report["ranking"]]
    assert shifts == sorted(shifts, reverse=True)
    kick = ko.Kick.from_cli_units(25.0, 17.0, -10.0, -4.0, 0.0)
    _, jac = _sensitivity.jacobian(kick, SCENARIO)
    assert report["jacobian"]["crossing_z_m"]["elevation_deg"] == pytest.approx(jac[1, 1])
    code = main(["sensitivity", *KICK_ARGS, "--parameters", "speed,bogus"])
    _, err = capsys.readouterr()
    assert code == 2 and "bogus" in err and len(err.strip().splitlines()) == 1
    code = main(["sensitivity", "--scenario", "free-kick", "--solve", "bogus"])
    _, err = capsys.readouterr()
    assert code == 2 and "--solve 'bogus'" in err and len(err.strip().splitlines()) == 1


def test_a_kick_that_stops_short_moves_its_margin_and_has_no_crossing_derivatives():
    # A 3 m/s roll from the penalty spot stops 8.68 m short: its margin (how far short) moves
    # with the speed (central differences: 1.46 m per m/s), and it has no crossing, so the
    # crossing's and time's derivatives are NaN, not zeros that read as "no effect".
    scenario = ko.penalty()
    base = ko.Kick.from_cli_units(3.0, 0.0, 0.0, 0.0, 0.0)
    kick = ko.Kick(*(jnp.asarray(v, float) for v in base))
    outputs, jac = _sensitivity.jacobian(kick, scenario, names=("speed", "azimuth"))
    assert np.all(np.isnan(outputs[:3])) and outputs[3] == pytest.approx(-8.68, abs=0.01)
    assert np.all(np.isnan(jac[:3]))
    h = 1e-4 * 3.0
    margins = [float(_simulate(kick._replace(speed_mps=kick.speed_mps + s * h), scenario,
                               ko.default_model(scenario), ko.RK4()).margin_m) for s in (1, -1)]
    np.testing.assert_allclose(jac[3, 0], (margins[0] - margins[1]) / (2 * h), rtol=1e-5)
    assert jac[3, 0] > 1.0
    assert abs(jac[3, 1]) < 1e-9  # straight ahead: the roll's length does not depend on aim
