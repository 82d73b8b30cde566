"""The sweep's lanes: the component-wise vector field against the model's own, the queue of
flights and its outcomes against the whole flights one by one, and the frame bound against
the woodwork search."""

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
    # Jitted: op by op, every small operation is compiled on its own (twice as long).
    fields = eqx.filter_jit(lambda m, y: jax.vmap(lambda y: m.vector_field(0.0, y))(y))
    lanes_fields = eqx.filter_jit(lambda m, y: jnp.stack(m.lanes_field(jnp.float64)(y), -1))
    for model in models:
        want = fields(model, jnp.asarray(states))
        got = lanes_fields(model, lanes)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # One model per lane (a swept wind and C_D factor).
    batched = ko.Aero(wind_mps=jnp.asarray(wind), cd_scale=jnp.linspace(0.5, 1.5, 64))
    got = lanes_fields(batched, lanes)
    want = jax.jit(jax.vmap(
        lambda w, c, y: ko.Aero(wind_mps=w, cd_scale=c).vector_field(0.0, y)))(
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
    counted = eqx.debug.assert_max_traces(_sweep._evaluate, max_traces=2)
    monkeypatch.setattr(_sweep, "_evaluate", counted)
    result = sweep(sampler, n, kick, scenario, integrator=integrator, chunk_size=n)
    # New values of the same shapes run the same program.
    other = NormalSampler.build({k: m + 1.0 for k, m in mean.items()}, sigma, seed=4)
    sweep(other, n, kick._replace(speed_mps=jnp.asarray(22.0)), scenario,
          integrator=integrator, chunk_size=n)
    assert eqx.debug.get_num_traces(counted) == 1
    v = result.values
    kicks = ko.Kick.from_cli_units(*v.T)
    # The outcomes are the whole flight's, every one of them.
    whole = ko.simulate_batch(kicks, scenario, integrator=integrator)
    np.testing.assert_array_equal(result.outputs["outcome"], np.asarray(whole.outcome))
    # A sample with every outcome, bounce-ins among the goals, and many that the contact-free
    # flight judges otherwise (the rule sweeps followed before: it fails this test).
    clean = ko.simulate_batch(kicks, scenario, integrator=integrator, whole_flight=False)
    got, free = np.asarray(whole.outcome), np.asarray(clean.outcome)
    assert {int(o) for o in got} >= {int(o) for o in ko.Outcome} - {int(ko.Outcome.SHORT)}
    short, goal = int(ko.Outcome.SHORT), int(ko.Outcome.GOAL)
    assert np.sum((free == short) & (got == goal)) >= 20  # in off a bounce
    assert np.sum(np.asarray(whole.landed) & (got == goal)) >= 20
    assert np.sum(got == int(ko.Outcome.WOODWORK)) >= 10
    assert np.mean(free != got) > 0.2
    # Where the whole flight was integrated every output is its; elsewhere the contact-free
    # flight's crossing (the same crossing, located on its own steps).
    again = result.outputs["whole_flight"] == 1
    assert 0.1 < again.mean() < 0.9
    for key, want_whole, want_free in (
            ("crossing_x_m", whole.crossing_position_m[:, 0], clean.crossing_position_m[:, 0]),
            ("crossing_z_m", whole.crossing_position_m[:, 2], clean.crossing_position_m[:, 2]),
            ("margin_m", whole.margin_m, clean.margin_m),
            ("wall_clearance_m", whole.wall_clearance_m, clean.wall_clearance_m),
            ("flight_time_s", jnp.where(whole.crossed, whole.crossing_t_s, whole.end_t_s),
             jnp.where(clean.crossed, clean.crossing_t_s, clean.end_t_s))):
        np.testing.assert_allclose(result.outputs[key][again], np.asarray(want_whole)[again],
                                   rtol=0, atol=1e-11, err_msg=key)
        np.testing.assert_allclose(result.outputs[key][~again], np.asarray(want_free)[~again],
                                   rtol=0, atol=1e-11, err_msg=key)
        np.testing.assert_allclose(result.outputs[key], np.asarray(want_whole), rtol=0,
                                   atol=1e-5, err_msg=key)
    # The contact-free flight's sweep (kickopt sweep --flight contact-free) is its own, all of
    # it: clean entries only.
    free_sweep = sweep(sampler, n, kick, scenario, integrator=integrator, chunk_size=n,
                       whole_flight=False)
    np.testing.assert_array_equal(free_sweep.outputs["outcome"], free)
    assert not free_sweep.outputs["whole_flight"].any()
    np.testing.assert_allclose(free_sweep.outputs["margin_m"], np.asarray(clean.margin_m),
                               rtol=0, atol=1e-11)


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
    # Each jitted (one program each: op by op, every small operation compiled on its own,
    # this took three times as long).
    near = np.asarray(jax.jit(lambda p, v, a: _decide.may_touch_frame(p, v, a, scenario))(
        p, v, a))
    r = float(scenario.ball_radius_m)
    distance = np.asarray(jax.jit(jax.vmap(
        lambda p, v, a: _outcome.woodwork_distance(p, v, scenario, a)))(p, v, a))
    assert not np.any(~near & (distance < r))  # never skips a touch
    assert 0.1 < near.mean() < 0.9  # and does skip
