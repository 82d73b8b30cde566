"""The sweep's lanes: the component-wise vector field against the model's own, the queue of
flights and the goal-plane judgement against one-by-one simulation, and the frame bound
against the woodwork search it skips."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import kickopt as ko
from kickopt import _decide, _outcome, _sweep
from kickopt._sweep import NormalSampler, sweep


def test_lanes_field_is_the_vector_field():
    rng = np.random.default_rng(0)
    states = rng.normal(size=(64, 9)) * [5, 5, 1, 12, 12, 6, 40, 40, 40]
    states[:5, 6:] = 0.0  # no spin
    states[5:8, 3:6] = 1e-3  # (nearly) at rest in the air
    lanes = tuple(jnp.asarray(states[:, i]) for i in range(9))
    wind = rng.normal(size=(64, 3))
    models = [ko.Aero(), ko.Aero(wind_mps=(2.0, -3.0, 0.5), cd_scale=1.2, cl_scale=0.7),
              ko.Aero(drag=ko.ConstantDrag(), lift=ko.ConstantLift()), ko.SeedCorner(),
              ko.Vacuum()]
    for model in models:
        want = jax.vmap(lambda y, m=model: m.vector_field(0.0, y))(jnp.asarray(states))
        got = jnp.stack(model.lanes_field(jnp.float64)(lanes), -1)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # One model per lane (a swept wind and C_D factor).
    batched = ko.Aero(wind_mps=jnp.asarray(wind), cd_scale=jnp.linspace(0.5, 1.5, 64))
    got = jnp.stack(batched.lanes_field(jnp.float64)(lanes), -1)
    want = jax.vmap(lambda w, c, y: ko.Aero(wind_mps=w, cd_scale=c).vector_field(0.0, y))(
        jnp.asarray(wind), jnp.linspace(0.5, 1.5, 64), jnp.asarray(states))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_free_kicks_through_the_queue_are_the_simulated_ones(monkeypatch):
    # A free kick (a wall and the goal frame) with spread enough for every outcome; lanes
    # far fewer than the flights, so that lanes take new flights many times over.
    scenario = ko.free_kick()
    mean = {"speed": 25.0, "elevation": 17.0, "azimuth": -17.0, "sidespin": -7.0,
            "topspin": 0.0}
    sigma = {"speed": 4.0, "elevation": 5.0, "azimuth": 4.0, "sidespin": 3.0, "topspin": 2.0}
    sampler = NormalSampler.build(mean, sigma, seed=3)
    kick = ko.Kick.from_cli_units(*mean.values())
    integrator = ko.RK4(step_s=0.04)
    n = 384
    monkeypatch.setattr(_sweep, "LANES", 32)
    counted = eqx.debug.assert_max_traces(_sweep._evaluate, max_traces=1)
    monkeypatch.setattr(_sweep, "_evaluate", counted)
    result = sweep(sampler, n, kick, scenario, integrator=integrator, chunk_size=n)
    # New values of the same shapes run the same program.
    other = NormalSampler.build({k: m + 1.0 for k, m in mean.items()}, sigma, seed=4)
    sweep(other, n, kick._replace(speed_mps=jnp.asarray(22.0)), scenario,
          integrator=integrator, chunk_size=n)
    assert eqx.debug.get_num_traces(counted) == 1
    v = result.values
    # Sweeps map the contact-free flight (a goal only as a clean entry).
    flights = ko.simulate_batch(ko.Kick.from_cli_units(*v.T), scenario, integrator=integrator,
                                whole_flight=False)
    outcome = np.asarray(flights.outcome)
    assert {int(o) for o in outcome} >= {int(o) for o in ko.Outcome} - {int(ko.Outcome.BLOCKED)}
    np.testing.assert_array_equal(result.outputs["outcome"], outcome)
    for key, want in (("crossing_x_m", flights.crossing_position_m[:, 0]),
                      ("crossing_z_m", flights.crossing_position_m[:, 2]),
                      ("margin_m", flights.margin_m),
                      ("wall_clearance_m", flights.wall_clearance_m),
                      ("flight_time_s", jnp.where(flights.crossed, flights.crossing_t_s,
                                                  flights.end_t_s))):
        np.testing.assert_allclose(result.outputs[key], np.asarray(want), rtol=0, atol=1e-11,
                                   err_msg=key)


def test_the_frame_bound_skips_only_flights_clear_of_the_frame():
    scenario = ko.penalty()
    rng = np.random.default_rng(1)
    n = 4096
    half, height = 0.5 * float(scenario.goal_width_m), float(scenario.goal_height_m)
    position = np.stack([rng.uniform(-half - 1, half + 1, n), np.zeros(n),
                         rng.uniform(0, height + 1, n)], -1)
    velocity = np.stack([rng.normal(0, 8, n), rng.uniform(0.3, 30, n), rng.normal(0, 5, n)], -1)
    accel = rng.normal(0, 10, (n, 3))
    p, v, a = (jnp.asarray(x) for x in (position, velocity, accel))
    near = np.asarray(_decide.may_touch_frame(p, v, a, scenario))
    r = float(scenario.ball_radius_m)
    distance = np.asarray(jax.vmap(
        lambda p, v, a: _outcome.woodwork_distance(p, v, scenario, a))(p, v, a))
    assert not np.any(~near & (distance < r))  # never skips a touch
    assert 0.1 < near.mean() < 0.9  # and does skip
    # Gathered (few near the frame) and searched everywhere (many) agree with the search.
    for searched in (near & (np.arange(n) < 300), near):
        got = np.asarray(_decide.touches_frame(p, v, a, scenario, jnp.asarray(searched)))
        np.testing.assert_array_equal(got, searched & (distance < r))
