"""Sweeps: the model's scale factors, grid and Monte Carlo points against one-by-one
simulation, the step choice against scipy's DOP853, float32, shards, devices, processes and
the command line."""

import json
import math
import os
import socket
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import run_cli as run
from scipy.integrate import solve_ivp

import kickopt as ko
from kickopt import _studies, _sweep, _sweep_file
from kickopt._config import FAST_COMPILE_FLAGS
from kickopt._sweep import GridSampler, NormalSampler, sweep

# One scenario, integrator and chunk for most tests: one compiled program serves them.
SCENARIO = ko.penalty()
# kickopt.simulate's own RK4 (10 ms), which `kickopt sweep --step 0.01` runs: the programs of
# the comparisons with simulate are then the ones the other tests compile.
STEP = ko.RK4()
KICK = ko.Kick.from_cli_units(25.0, 8.0, 5.0, 3.0, 0.0)
CLI_GRID = ("--scenario", "penalty", "--grid", "speed=18:30:4", "--grid", "cd_scale=0.8:1.2:3",
            "--elevation", "8", "--azimuth", "5", "--sidespin", "3", "--step", "0.01",
            "--quiet")


def _grid():
    return GridSampler(("speed", "cd_scale"), (jax.device_put(np.linspace(18.0, 30.0, 4)),
                                               jax.device_put(np.linspace(0.8, 1.2, 3))))


@pytest.fixture(autouse=True)
def _no_user_cache(monkeypatch):
    monkeypatch.setenv("KICKOPT_NO_CACHE", "1")


def test_scale_factors_scale_the_coefficients():
    accel = jax.jit(lambda m, y: m.vector_field(0.0, y)[3:6] - jnp.asarray([0.0, 0.0, -9.81]))
    state = jnp.asarray([0.0, -20.0, 1.0, 3.0, 24.0, 6.0, 0.0, 0.0, 40.0])
    drag = accel(ko.Aero(cl_scale=0.0), state)
    np.testing.assert_allclose(accel(ko.Aero(cl_scale=0.0, cd_scale=1.3), state), 1.3 * drag,
                               rtol=1e-14)
    magnus = accel(ko.Aero(), state) - drag
    np.testing.assert_allclose(accel(ko.Aero(cl_scale=0.7), state) - drag, 0.7 * magnus,
                               rtol=1e-13)
    # The drag crisis moves with its speed: C_D(v + 1) with the crisis 1 m/s later is C_D(v).
    c_d = jax.jit(lambda law, v, s: law(v, s))
    v, s = jnp.asarray([9.0, 12.5, 15.0]), jnp.asarray([0.0, 0.03, 0.2])
    np.testing.assert_allclose(c_d(ko.GoffCarreDrag(crisis_speed_mps=13.19), v + 1.0, s),
                               c_d(ko.GoffCarreDrag(), v, s), rtol=1e-14)


def test_grid_points_are_the_simulated_kicks():
    grid = _grid()
    result = sweep(grid, grid.size, KICK, SCENARIO, integrator=STEP, chunk_size=128)
    speeds, scales = np.meshgrid(np.linspace(18.0, 30.0, 4), np.linspace(0.8, 1.2, 3),
                                 indexing="ij")
    one = eqx.filter_jit(ko.simulate_unjitted)
    for i, (speed, scale) in enumerate(zip(speeds.ravel(), scales.ravel(), strict=True)):
        kick = KICK._replace(speed_mps=jnp.asarray(speed))
        model = ko.Aero.for_ball(ko.FOOTBALL.ball, cd_scale=scale)
        # Outcomes are the whole flight's; the other outputs too where it was integrated,
        # else the contact-free flight's (README, "Whole and contact-free flights").
        whole = one(kick, SCENARIO, model, STEP, False, True)
        assert result.outputs["outcome"][i] == int(whole.outcome)
        again = bool(result.outputs["whole_flight"][i])
        flight = whole if again else one(kick, SCENARIO, model, STEP, False, False)
        assert result.outputs["crossing_x_m"][i] == pytest.approx(
            float(flight.crossing_position_m[0]), abs=1e-12, nan_ok=True)
        assert result.outputs["crossing_z_m"][i] == pytest.approx(
            float(flight.crossing_position_m[2]), abs=1e-12, nan_ok=True)
        assert result.outputs["margin_m"][i] == pytest.approx(float(flight.margin_m),
                                                              abs=1e-12)
        time = flight.crossing_t_s if bool(flight.crossed) else flight.end_t_s
        assert result.outputs["flight_time_s"][i] == pytest.approx(float(time), abs=1e-12)
    np.testing.assert_array_equal(result.values[:, 0], speeds.ravel())
    # The slowest kicks land short of the line and bounce in: the whole flight decides them.
    assert {int(c) for c in result.outputs["whole_flight"]} == {0, 1}


def test_shards_and_merge_rebuild_the_whole_sweep():
    grid = _grid()
    full = sweep(grid, grid.size, KICK, SCENARIO, integrator=STEP, chunk_size=128)
    meta = {"mode": "grid", "names": list(grid.names), "axes": [list(map(float, a))
                                                                for a in grid.axes],
            "shape": list(grid.shape), "size": grid.size}
    whole = _sweep_file.sweep_arrays(full, meta, grid.shape)
    parts = []
    for lo, hi in ((0, 5), (5, 6), (6, 12)):
        part = sweep(grid, grid.size, KICK, SCENARIO, integrator=STEP, chunk_size=128,
                     index_range=(lo, hi))
        parts.append(_sweep_file.sweep_arrays(part, meta, grid.shape))
    for k in _sweep.OUTPUTS:
        np.testing.assert_array_equal(np.concatenate([p[k] for p in parts]), whole[k].ravel())
    with pytest.raises(ValueError, match="missing"):
        _merge_arrays([parts[0], parts[2]])
    merged = _merge_arrays(parts[::-1])
    assert set(merged) == set(whole)
    for k in whole:
        np.testing.assert_array_equal(merged[k], whole[k])


def _merge_arrays(parts, tmp=[]):  # noqa: B006 (one temporary directory per session)
    import tempfile

    if not tmp:
        tmp.append(tempfile.mkdtemp())
    paths = []
    for i, arrays in enumerate(parts):
        path = os.path.join(tmp[0], f"part{i}.npz")
        _sweep_file.save(path, arrays)
        paths.append(path)
    return _sweep_file.merge(paths)


def _dop853_crossing(model, scenario, kick):
    """Goal-plane crossing by scipy's DOP853 at rtol 1e-12 (an independent integrator)."""
    field = jax.jit(lambda y: model.vector_field(0.0, y))
    y0 = np.asarray(ko.launch_state(kick, scenario.ball_position_m))
    plane = lambda t, y: y[1]  # noqa: E731
    plane.terminal, plane.direction = True, 1
    ground = lambda t, y: y[2] - float(scenario.ball_radius_m)  # noqa: E731
    ground.terminal, ground.direction = True, -1
    sol = solve_ivp(lambda t, y: np.asarray(field(jnp.asarray(y))), (0.0, 5.0), y0,
                    method="DOP853", rtol=1e-11, atol=1e-11, events=(plane, ground))
    if not sol.t_events[0].size:
        return None
    return sol.y_events[0][0][[0, 2]]


def test_chosen_step_meets_the_tolerance_against_dop853():
    model = ko.default_model(SCENARIO)
    sampler = NormalSampler.build({"speed": 25.0, "elevation": 8.0, "azimuth": 5.0,
                                   "sidespin": 3.0}, {"speed": 4.0, "elevation": 4.0,
                                                      "azimuth": 4.0, "sidespin": 4.0}, seed=1)
    n = 256
    integrator, estimate = _sweep.choose_integrator(sampler, n, KICK, SCENARIO, model, 1e-3)
    assert 0.05 <= integrator.step_s <= _sweep.MAX_STEP_S and estimate <= 0.5e-3
    # The pilot's own program at the chosen step.
    idx = jax.device_put(_sweep._pilot_indices(n))
    chosen = ko.RK4(step_s=integrator.step_s, t_max_s=integrator.t_max_s)
    out = _sweep._pilot(idx, sampler, _sweep.cast(KICK, "float64"), model, SCENARIO, chosen)
    values = np.asarray(jax.vmap(sampler)(idx))
    errors = []
    for i in range(0, n, 40):
        k = ko.Kick.from_cli_units(*values[i], 0.0)
        reference = _dop853_crossing(model, SCENARIO, k)
        got = np.array([float(out["crossing_x_m"][i]), float(out["crossing_z_m"][i])])
        if reference is not None and np.isfinite(got).all():
            errors.append(float(np.hypot(*(got - reference))))
    assert len(errors) >= 5
    assert max(errors) <= 1e-3


def test_float32_stays_within_a_tenth_of_a_millimetre_of_float64():
    grid = _grid()
    f64 = sweep(grid, grid.size, KICK, SCENARIO, integrator=STEP, chunk_size=128)
    f32 = sweep(grid, grid.size, KICK, SCENARIO, integrator=STEP, chunk_size=128,
                dtype="float32")
    assert _sweep.crossing_error(f64.outputs, f32.outputs) <= 1e-4
    np.testing.assert_array_equal(f32.outputs["outcome"], f64.outputs["outcome"])


def test_monte_carlo_samples_follow_the_requested_normal_law():
    sampler = NormalSampler.build({"speed": 25.0, "azimuth": -3.0},
                                  {"speed": 1.5, "azimuth": 0.5}, seed=7)
    draw = jax.jit(jax.vmap(sampler))
    values = np.asarray(draw(jnp.arange(20_000)))
    # Means within 4 standard errors, standard deviations within 4 %.
    error = np.abs(values.mean(axis=0) - [25.0, -3.0])
    assert np.all(error <= 4 * np.array([1.5, 0.5]) / math.sqrt(20_000)), error
    np.testing.assert_allclose(values.std(axis=0), [1.5, 0.5], rtol=0.04)
    assert abs(np.corrcoef(values.T)[0, 1]) < 0.03
    # Sample i is a function of i alone.
    again = np.asarray(draw(jnp.arange(19_990, 20_010))[:10])
    np.testing.assert_array_equal(again, values[-10:])


def test_wilson_interval_and_summary():
    # Agresti & Coull (1998), Am. Stat. 52, 119: the Wilson interval for 0 of 10 is 0-0.2775,
    # for 4 of 10 it is 0.1682-0.6873.
    np.testing.assert_allclose(_sweep.wilson_interval(0, 10), (0.0, 0.2775), atol=1e-4)
    np.testing.assert_allclose(_sweep.wilson_interval(4, 10), (0.1682, 0.6873), atol=1e-4)
    codes = np.array([0] * 30 + [1] * 10 + [4] * 60, np.int8)
    x = np.where(codes == 4, np.nan, np.linspace(-1, 1, 100))
    summary = _sweep.monte_carlo_summary({"outcome": codes, "crossing_x_m": x,
                                          "crossing_z_m": np.where(np.isnan(x), np.nan, 1.0)})
    assert summary["p_goal"] == 0.3 and summary["outcomes"]["short"] == 0.6
    assert summary["crossing"]["fraction"] == 0.4


def test_penalty_window_without_drag_is_the_closed_form():
    study = _studies.penalty_window(np.array([10.0, 20.0, 30.0]), elevation_step_deg=0.1,
                                    models=("vacuum",), integrator=STEP)
    g, r, d = 9.81, 0.1, math.hypot(6.0, 1.4)
    for row in study["windows"]["vacuum"]:
        v = row["speed_mps"]
        edges = []
        for height in (1.70, 1.85):  # z(T) = r + d T - g d^2 (1 + T^2) / (2 v^2), T = tan(e)
            a = -g * d * d / (2 * v * v)
            disc = d * d - 4 * a * (r + a - height)
            edges += [math.degrees(math.atan((-d + s * math.sqrt(disc)) / (2 * a)))
                      for s in (1, -1)]
        edges = sorted(e for e in edges if e <= 70.0)
        got = sorted(e for w in row["elevation_deg"] for e in w)
        np.testing.assert_allclose(got, edges, atol=2e-3)


def _free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def test_two_processes_of_two_devices_give_the_one_device_numbers(tmp_path, capsys):
    # jax.distributed on localhost: two processes, two simulated CPU devices each, the batch
    # sharded over the four devices of the global mesh.
    fast = " ".join(FAST_COMPILE_FLAGS)  # the same XLA code as in this process
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count=2 {fast}",
               KICKOPT_NO_CACHE="1")
    cli = [sys.executable, "-m", "kickopt", "sweep", *CLI_GRID, "--coordinator",
           f"localhost:{_free_port()}", "--num-processes", "2", "--json"]
    procs = [subprocess.Popen(cli + ["--process-id", str(i)]
                              + (["--out", str(tmp_path / "four.npz")] if i == 0 else []),
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    grid = _grid()
    one = sweep(grid, grid.size, KICK, SCENARIO, integrator=STEP, chunk_size=128)
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=240)
        assert p.returncode == 0, err[-3000:]
        outs.append(out)
    # (gloo's own messages may share stdout.)
    report = json.loads([line for line in outs[0].splitlines() if line.startswith("{")][-1])
    assert report["processes"] == 2 and report["devices"] == 4
    assert not [line for line in outs[1].splitlines() if line.startswith("{")]  # only process 0
    four = np.load(tmp_path / "four.npz")
    for k in _sweep.OUTPUTS:
        np.testing.assert_array_equal(four[k].ravel(), one.outputs[k])


def test_cli_grid_writes_npz_csv_and_png(capsys, tmp_path):
    out, csv, png = (str(tmp_path / n) for n in ("g.npz", "g.csv", "g.png"))
    code, stdout, err = run(capsys, "sweep", *CLI_GRID, "--out", out, "--csv", csv,
                            "--plot", png, "--json")
    assert code == 0, err
    report = json.loads(stdout)
    assert report["points"] == 12 and report["integrator"]["step_s"] == 0.01
    assert set(report["outcomes"]) == set(_sweep.OUTCOME_LABELS)
    arrays = np.load(out)
    np.testing.assert_allclose(arrays["speed"], [18, 22, 26, 30])
    np.testing.assert_allclose(arrays["cd_scale"], [0.8, 1.0, 1.2])
    for k in _sweep.OUTPUTS:
        assert arrays[k].shape == (4, 3), k
    labels = list(arrays["outcome_labels"])
    assert labels == list(_sweep.OUTCOME_LABELS)
    rows = open(csv).read().splitlines()
    assert rows[0].startswith("speed,cd_scale,outcome,margin_m") and len(rows) == 13
    # Row 4 is grid point (1, 0): speed 22, cd_scale 0.8, outcome label by its code.
    cells = rows[4].split(",")
    assert float(cells[0]) == 22 and float(cells[1]) == 0.8
    assert cells[2] == labels[int(arrays["outcome"][1, 0])]
    assert open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_cli_monte_carlo_json_contract(capsys):
    # The sampler and the size of the step-choice test: its pilot programs serve here.
    code, stdout, err = run(capsys, "sweep", "--scenario", "penalty", "--speed", "25",
                            "--elevation", "8", "--azimuth", "5", "--sidespin", "3", "--noise",
                            "speed=4,elevation=4,azimuth=4,sidespin=4", "--samples", "256",
                            "--json", "--quiet")
    assert code == 0, err
    report = json.loads(stdout)
    for key in ("samples", "p_goal", "p_goal_ci95", "outcomes", "wall_time_s", "crossing"):
        assert key in report, key
    assert report["samples"] == 256 and report["integrator"]["chosen"]
    lo, hi = report["p_goal_ci95"]
    assert 0 < lo <= report["p_goal"] <= hi < 1
    assert report["outcomes"]["goal"] == pytest.approx(report["p_goal"])
    assert sum(report["outcomes"].values()) == pytest.approx(1.0)
    assert report["flight"]["outcomes"] == "whole"
    assert 0 < report["flight"]["whole_flight_share"] < 1


def test_cli_shards_merge_into_the_full_sweep(capsys, tmp_path):
    full = str(tmp_path / "full.npz")
    assert run(capsys, "sweep", *CLI_GRID, "--out", full)[0] == 0
    parts = []
    for i in range(3):
        parts.append(str(tmp_path / f"part{i}.npz"))
        code, _, err = run(capsys, "sweep", *CLI_GRID, "--shard", f"{i}/3", "--out", parts[-1])
        assert code == 0, err
    merged = str(tmp_path / "merged.npz")
    code, _, err = run(capsys, "sweep", "merge", parts[2], parts[0], parts[1], "--out", merged)
    assert code == 0, err
    a, b = np.load(full), np.load(merged)
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k])
    code, _, err = run(capsys, "sweep", "merge", parts[0], parts[2], "--out", merged)
    assert code == 2 and "missing" in err and len(err.strip().splitlines()) == 1


def test_cli_sweep_through_the_on_disk_program_cache(capsys, tmp_path, monkeypatch):
    # The CLI's exported-program cache on (kickopt._programs): the first run exports the
    # sweep's program, the second loads it without tracing; both give the library's numbers.
    monkeypatch.setenv("KICKOPT_NO_CACHE", "0")
    monkeypatch.setenv("KICKOPT_CACHE_DIR", str(tmp_path / "cache"))
    grid = _grid()
    expected = sweep(grid, grid.size, KICK, SCENARIO, integrator=STEP, chunk_size=128)
    try:
        for run_index in range(2):
            out = tmp_path / f"s{run_index}.npz"
            code, _, err = run(capsys, "sweep", *CLI_GRID, "--out", str(out))
            assert code == 0, err
            arrays = np.load(out)
            for k in _sweep.OUTPUTS:
                np.testing.assert_array_equal(arrays[k].ravel(), expected.outputs[k])
        assert list((tmp_path / "cache" / "exported").glob("sweep-chunk-*.bin"))
    finally:
        from kickopt import _programs

        _programs.enable(None)


def test_interrupted_sweep_leaves_no_file(capsys, tmp_path, monkeypatch):
    def interrupted(*args, **kwargs):
        kwargs["progress"] = None
        raise KeyboardInterrupt

    monkeypatch.setattr(_sweep, "sweep", interrupted)
    out = tmp_path / "s.npz"
    code, _, err = run(capsys, "sweep", *CLI_GRID, "--out", str(out), "--plot",
                       str(tmp_path / "s.png"))
    assert code == 130 and "interrupted" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv,flag", [
    (("--grid", "spede=1:2:3"), "--grid"),
    (("--grid", "speed=30:20:5"), "--grid speed"),
    (("--grid", "speed=20:30:x"), "--grid"),
    (("--grid", "speed=-5:30:4"), "--grid speed"),
    (("--grid", "elevation=1:2:3", "--grid", "elevation=4:5:3"), "--grid"),
    (("--grid", "speed=20:30:4", "--noise", "speed=1"), "--grid"),
    (("--noise", "speed=-1"), "--noise speed"),
    (("--noise", "speed=1", "--samples", "0"), "--samples"),
    (("--grid", "speed=20:30:4", "--tolerance", "0"), "--tolerance"),
    (("--grid", "speed=20:30:4", "--devices", "99"), "--devices 99"),
    (("--grid", "speed=20:30:4", "--devices", "0"), "--devices 0: use all or a whole number"),
    (("--grid", "speed=20:30:4", "--shard", "3/2"), "--shard"),
    (("--grid", "speed=20:30:4", "--shard", "0/2"), "--shard needs --out"),
    (("--grid", "cd_scale=1:2:3", "--model", "vacuum"), "aero model"),
    (("--grid", "speed=20:30:4", "--out", "/nonexistent/x.npz"), "--out"),
    (("--grid", "speed=20:30:4", "--out", "x.txt"), "--out"),
    (("--grid", "speed=20:30:4", "--coordinator", "localhost:1"), "--coordinator"),
    (("--grid", "speed=20:30:4", "--integrator", "diffrax"), "--integrator"),
])
def test_bad_input_is_one_line_with_exit_2(capsys, argv, flag):
    code, _, err = run(capsys, "sweep", "--scenario", "penalty", *argv)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and flag in err, err
