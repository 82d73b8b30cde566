"""Model fitting: tracks simulated with known values are recovered within the reported
uncertainty, a track from another model is called out, model files round-trip through
``--model-file``, and bad tracks are one-line errors."""

import json

import numpy as np
import pytest
from helpers import run_cli as run

import kickopt as ko
from kickopt import _fit
from kickopt._cli._fit import verdict
from kickopt._model_file import model_to_dict

SCENARIO = ko.free_kick(position_m=(-5.0, -24.0))


@pytest.fixture(autouse=True)
def _no_user_cache(monkeypatch):
    monkeypatch.setenv("KICKOPT_NO_CACHE", "1")


def _track(model, kick, rng, noise_m, duration_s=1.0, every=1, name="track"):
    """A measured track: kickopt.simulate's own RK4 samples (10 ms) plus Gaussian noise."""
    flight = ko.simulate(kick, SCENARIO, model, save_samples=True)
    t = np.asarray(flight.solution.sample_t_s)
    states = np.asarray(flight.solution.samples)
    keep = np.flatnonzero(np.isfinite(t) & (t <= min(duration_s, float(flight.end_t_s))))
    keep = keep[::every]
    t = np.concatenate([[0.0], t[keep]])
    p = np.concatenate([np.asarray(SCENARIO.ball_position_m)[None], states[keep, :3]])
    return _fit.Track(t, p + rng.normal(0.0, noise_m, p.shape), None, name)


# Spins far apart: flights that share cd_scale and cl_scale but not their spin ratio are
# what separates the two factors from the spin (one flight cannot: see kickopt._fit).
KICKS = (ko.Kick.from_cli_units(26.0, 16.0, 6.0, -10.0, 1.0),
         ko.Kick.from_cli_units(22.0, 21.0, -3.0, 4.0, -2.0),
         ko.Kick.from_cli_units(30.0, 12.0, 2.0, 1.0, 8.0))


def _expected(kick):
    position = np.asarray(SCENARIO.ball_position_m)
    cli = kick.to_cli_units()
    return {"x0_m": position[0], "y0_m": position[1], "z0_m": position[2],
            **{k: cli[k] for k in ("speed_mps", "elevation_deg", "azimuth_deg", "sidespin_rps",
                                   "topspin_rps")}}


def test_refit_of_known_values_with_noise_is_within_the_reported_uncertainty():
    truth = ko.Aero(cd_scale=1.12, cl_scale=0.9)
    rng = np.random.default_rng(11)
    tracks = [_track(truth, k, rng, 0.015, name=f"kick {i}") for i, k in enumerate(KICKS)]
    result = _fit.fit(tracks, ko.Aero())
    assert result.converged and set(result.free) >= {"cd_scale", "cl_scale"}
    for name, value in (("cd_scale", 1.12), ("cl_scale", 0.9)):
        q = result.shared[name]
        assert 0 < q["sigma"] < 0.1 and abs(q["value"] - value) <= 3 * q["sigma"], (name, q)
    # 24 per-flight quantities: errors in units of their sigma should look like N(0, 1):
    # none beyond 4, at least 80 % within 2 (95 % expected).
    z = np.asarray([(row[name]["value"] - value) / row[name]["sigma"]
                    for row, kick in zip(result.tracks, KICKS, strict=True)
                    for name, value in _expected(kick).items()])
    assert np.all(np.abs(z) < 4.0) and np.mean(np.abs(z) < 2.0) >= 0.8, np.round(z, 2)
    # 1.5 cm per coordinate: the residuals are the noise, and the fit says so.
    assert result.noise_estimate_m == pytest.approx(0.015, rel=0.1)
    assert "noise" in verdict(result, False)


def test_tracks_from_another_model_are_called_out():
    # Spin that dies in half a second curls the ball early and then not at all: no spin of
    # the fitted model (which decays over 8 s) reproduces it. (The same three kicks as the
    # refit above, which the fitted model does explain: the residuals there are noise.)
    rng = np.random.default_rng(3)
    other = [_track(ko.Aero(spin_decay_s=0.5), k, rng, 0.005) for k in KICKS]
    bad = _fit.fit(other, ko.Aero(), noise_m=0.005)
    # New tracks, noise and starting model of the same shapes: the minimiser's one compiled
    # program serves them (no second trace).
    programs = _fit._minimise_lm._cached._cache_size()
    _fit.fit(other[::-1], ko.Aero(cd_scale=1.1), noise_m=0.01)
    assert _fit._minimise_lm._cached._cache_size() == programs
    assert bad.chi2_per_dof > 2.0 and bad.runs_z < -3.1
    assert "does not describe" in verdict(bad, True)


def _write(path, track, header="t,x,y,z"):
    rows = [header] + [f"{t:.6f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f}"
                       for t, p in zip(track.t_s, track.position_m, strict=True)]
    path.write_text("\n".join(rows) + "\n")


def _strict(name):
    raise AssertionError(f"{name} in --json output: not JSON (null is)")


def _roll(rng, n=40, t0_s=1.2, noise_m=0.01, radius_m=0.11):
    """A ball rolling at 4 m/s on the ground (its centre at the radius), as measured."""
    t = t0_s + 0.01 * np.arange(n)
    p = np.stack([np.full(n, 2.0), 4.0 * (t - t0_s), np.full(n, radius_m)], axis=1)
    return _fit.Track(t, p + rng.normal(0.0, noise_m, p.shape), None, "roll")


def test_cli_fit_writes_a_model_file_that_simulate_uses(capsys, tmp_path):
    rng = np.random.default_rng(5)
    csv = tmp_path / "track.csv"
    flight = _track(ko.Aero(cd_scale=1.15), KICKS[0], rng, 0.01)
    # A judge track's segments: the flight, then the ball rolling on after it landed, which
    # is no flight: left out, and said so (fitted as one, it gave spins of 10^5 rev/s).
    roll = _roll(rng)
    rows = ["t,x,y,z,segment"] + [
        f"{t:.6f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},{seg}"
        for seg, track in enumerate((flight, roll))
        for t, p in zip(track.t_s, track.position_m, strict=True)]
    csv.write_text("\n".join(rows) + "\n")
    model_file = tmp_path / "model.json"
    code, out, err = run(capsys, "fit", str(csv), "--noise", "0.01", "--out", str(model_file),
                         "--json")
    assert code == 0, err
    report = json.loads(out, parse_constant=_strict)
    assert [t["name"] for t in report["tracks"]] == [f"{csv} segment 0"]
    assert report["skipped"] == [{"name": f"{csv} segment 1", "reason": (
        "on the ground throughout (a roll or a ball at rest, which the flight model does "
        "not describe)")}]
    for key in ("cd_scale", "cl_scale", "speed_mps", "sidespin_rps", "residual_rms_m",
                "tracks", "fit_quality"):
        assert key in report, key
    assert set(report["cd_scale"]) == {"value", "sigma"}
    assert abs(report["cd_scale"]["value"] - 1.15) <= 3 * report["cd_scale"]["sigma"]
    for name, value in _expected(KICKS[0]).items():
        assert abs(report[name]["value"] - value) <= 4 * report[name]["sigma"], name
    assert report["cl_scale"]["sigma"] == 0.0  # one flight: cl_scale held, and said so
    saved = json.loads(model_file.read_text())
    assert saved["format"] == "kickopt-model" and saved["cd_scale"] == report["cd_scale"]["value"]
    code, out, err = run(capsys, "simulate", "--scenario", "penalty", "--speed", "25",
                         "--elevation", "8", "--azimuth", "5", "--model-file", str(model_file),
                         "--json")
    assert code == 0, err
    fitted = ko.Aero(cd_scale=saved["cd_scale"])
    expected = ko.simulate(ko.Kick.from_cli_units(25.0, 8.0, 5.0), ko.penalty(), fitted)
    assert json.loads(out)["crossing"]["z"] == pytest.approx(
        float(expected.crossing_position_m[2]), abs=1e-12)


@pytest.mark.parametrize("content,message", [
    ("t,x,y\n0,1,2\n", "lacks column"),
    ("", "empty"),
    ("t,x,y,z\n" + "".join(f"{0.1 * (5 - i)},0,-20,{0.2 + i}\n" for i in range(8)),
     "increase"),
    ("t,x,y,z\n0,0,-20,0.2\n0.1,0,-19,0.5\n", "at least 6"),
    ("t,x,y,z\n0,0,-20,abc\n", "line 2"),
    ("t,x,y,z\n" + "".join(f"{0.1 * i},0,-20000,{0.2 + i}\n" for i in range(8)), "metres"),
])
def test_bad_tracks_are_one_line_errors(capsys, tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    code, _, err = run(capsys, "fit", str(path))
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_bad_model_files_are_one_line_errors(capsys, tmp_path):
    path = tmp_path / "m.json"
    for content, message in (("{", "not JSON"), ('{"format": "x"}', "not a kickopt model"),
                             (json.dumps({"format": "kickopt-model", "version": 1,
                                          "model": "aero", "cd_scale": -1}), "drag law"),):
        path.write_text(content)
        code, _, err = run(capsys, "simulate", "--model-file", str(path))
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    good = model_to_dict(ko.Aero(cd_scale=9.0))
    path.write_text(json.dumps(good))
    code, _, err = run(capsys, "simulate", "--model-file", str(path))
    assert code == 2 and "cd_scale 9 is outside" in err


def test_judge_tracks_are_read_segment_by_segment(tmp_path):
    # kickopt judge --track's columns; segment 1 (three frames after a bounce) is too short.
    rows = ["t,x,y,z,track,segment,uncertainty_m,cameras"]
    rows += [f"{0.01 * i:.2f},0.0,{-20 + 0.25 * i:.3f},{0.2 + 0.05 * i:.3f},0,0,0.004,2"
             for i in range(10)]
    rows += [f"{0.1 + 0.01 * i:.2f},0.0,{-17.5 + 0.2 * i:.3f},0.11,0,1,0.004,2" for i in range(3)]
    path = tmp_path / "judge.csv"
    path.write_text("\n".join(rows) + "\n")
    skipped = []
    (track,) = _fit.read_tracks(str(path), skipped=skipped)
    assert track.t_s.size == 10 and skipped == [f"{path} segment 1"]
    np.testing.assert_allclose(track.sigma_m, 0.004)
    with pytest.raises(ValueError, match="segment 1: 3 samples"):
        _fit.read_tracks(str(path))


def test_a_roll_or_a_ball_at_rest_is_not_a_flight(capsys, tmp_path):
    rng = np.random.default_rng(8)
    radius = float(ko.Aero().radius_m)
    roll = _roll(rng, radius_m=radius)
    assert _fit.on_the_ground(roll, radius, noise_m=0.01)
    # A hop of 5 cm off the ground in its middle (0.2 s of flight) is a flight ...
    hop = roll.position_m.copy()
    hop[15:25, 2] += 0.05
    assert not _fit.on_the_ground(roll._replace(position_m=hop), radius, noise_m=0.01)
    # ... but not where the samples are too uncertain to tell; a stray sample is noise.
    assert _fit.on_the_ground(roll._replace(position_m=hop, sigma_m=np.full(40, 0.03)), radius)
    stray = roll.position_m.copy()
    stray[[5, 30], 2] += 0.2
    assert _fit.on_the_ground(roll._replace(position_m=stray), radius, noise_m=0.01)
    vague = np.full(40, 0.5)
    assert not _fit.on_the_ground(roll._replace(sigma_m=vague), radius)
    # A futsal ball's centre rolls lower than a football's: the radius decides, not a height.
    assert not _fit.on_the_ground(roll, radius - 0.05, noise_m=0.01)
    path = tmp_path / "judge.csv"
    path.write_text("t,x,y,z,segment,uncertainty_m\n" + "".join(
        f"{t:.3f},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f},{seg},0.01\n"
        for seg in (0, 1) for t, p in zip(roll.t_s + 2 * seg, roll.position_m, strict=True)))
    code, out, err = run(capsys, "fit", str(path), "--json")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f"no flight in the air to fit: {path} segment 0, {path} segment 1 stay on the " \
        "ground" in err
