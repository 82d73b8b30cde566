"""Write the example tracks of the README's `kickopt fit` commands: three free kicks from
(-5, -24) m (no wall) simulated with a known model (aero with cd_scale 1.12, cl_scale 0.90),
sampled at 100 Hz for the first second (or to the first bounce), with 1.5 cm of Gaussian
noise on every coordinate (seed 0).

    .venv/bin/python examples/make_tracks.py      # rewrites examples/tracks/kick{1,2,3}.csv

`kickopt fit` should recover cd_scale and cl_scale within its reported sigmas.
"""

import os

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import kickopt as ko  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
NOISE_M = 0.015
# speed m/s, elevation deg, azimuth deg, sidespin rev/s, topspin rev/s
KICKS = ((26.0, 16.0, 6.0, -10.0, 1.0), (22.0, 21.0, -3.0, 4.0, -2.0),
         (30.0, 12.0, 2.0, 1.0, 8.0))


def main():
    scenario = ko.free_kick(position_m=(-5.0, -24.0), wall_players=0)
    truth = ko.Aero(cd_scale=1.12, cl_scale=0.9)
    rng = np.random.default_rng(0)
    os.makedirs(os.path.join(HERE, "tracks"), exist_ok=True)
    for i, values in enumerate(KICKS, start=1):
        flight = ko.simulate(ko.Kick.from_cli_units(*values), scenario, truth,
                             ko.RK4(step_s=0.001), save_samples=True)
        # The 1 ms samples (and the events' states) interpolated onto 100 Hz: within 1 um.
        t = np.concatenate([[0.0], np.asarray(flight.solution.sample_t_s)])
        p = np.concatenate([np.asarray(scenario.ball_position_m)[None],
                            np.asarray(flight.solution.samples)[:, :3]])
        keep = np.isfinite(t)
        t, first = np.unique(t[keep], return_index=True)
        p = p[keep][first]
        # Up to the first contact (a bounce is not part of a flight the fit describes).
        end = float(flight.contact_t_s[0]) if int(flight.contact_count) else float(flight.end_t_s)
        grid = np.arange(0.0, min(1.0, end) + 1e-9, 0.01)
        p = np.stack([np.interp(grid, t, p[:, j]) for j in range(3)], -1)
        t = grid
        p = p + rng.normal(0.0, NOISE_M, p.shape)
        path = os.path.join(HERE, "tracks", f"kick{i}.csv")
        with open(path, "w") as f:
            f.write("t,x,y,z\n")
            for ti, (x, y, z) in zip(t, p, strict=True):
                f.write(f"{ti:.4f},{x:.4f},{y:.4f},{z:.4f}\n")
        print(f"{path}: {len(t)} samples")


if __name__ == "__main__":
    main()
