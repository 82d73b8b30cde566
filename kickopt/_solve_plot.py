"""Picture of a solved kick: top and side views, and the goal mouth seen from the pitch."""

from __future__ import annotations

import numpy as np

from ._flight import Flight
from ._plot import _atomic_savefig
from ._scenario import Scenario


def plot_solution(flight: Flight, scenario: Scenario, target_xz_m, path: str,
                  title: str = "") -> None:
    """Save a PNG: top view, side view (with the wall) and the goal mouth with the target.

    Arguments:
        flight: the verified flight, simulated with ``save_samples=True``.
        scenario: its scenario.
        target_xz_m: the target (x, z), m.
        path: output PNG (written atomically).
        title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sol = flight.solution
    t = np.asarray(sol.sample_t_s)
    keep = np.isfinite(t) & (t < float(flight.end_t_s))
    pts = np.concatenate([np.asarray(scenario.ball_position_m)[None],
                          np.asarray(sol.samples)[keep][:, :3]])
    half, height = float(scenario.goal_width_m) / 2, float(scenario.goal_height_m)
    r = float(scenario.ball_radius_m)
    fig, (top, side, mouth) = plt.subplots(1, 3, figsize=(16, 5))
    top.plot(pts[:, 0], pts[:, 1], color="tab:blue", label="ball centre")
    top.plot([-half, half], [0, 0], "k-", lw=3, label="goal")
    side.plot(pts[:, 1], pts[:, 2], color="tab:blue")
    side.plot([0, 0], [0, height], "k-", lw=2)
    if scenario.wall is not None:
        w = scenario.wall
        c, n = np.asarray(w.centre_m), np.asarray(w.normal)
        tan = np.array([-n[1], n[0]]) * float(w.half_width_m)
        top.plot([c[0] - tan[0], c[0] + tan[0]], [c[1] - tan[1], c[1] + tan[1]], "r-", lw=4,
                 label="wall")
        side.plot([c[1], c[1]], [0, float(w.height_m)], "r-", lw=4)
    mouth.plot([-half, -half, half, half], [0, height, height, 0], "k-", lw=3)
    mouth.add_patch(plt.Rectangle((-half + r, 0), 2 * (half - r), height - r, fill=False,
                                  ls="--", color="gray", label="clean-entry opening"))
    mouth.plot([target_xz_m[0]], [target_xz_m[1]], "x", color="tab:red", ms=12, label="target")
    if bool(flight.crossed):
        x, _, z = np.asarray(flight.crossing_position_m)
        mouth.add_patch(plt.Circle((x, z), r, fill=False, color="tab:orange", label="ball"))
        side.plot([0.0], [z], "o", color="tab:orange")
    labels = (("x (m)", "y (m)", "top view"), ("y (m)", "z (m)", "side view"),
              ("x (m)", "z (m)", "goal mouth"))
    for ax, (xl, yl, name) in zip((top, side, mouth), labels, strict=True):
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(name)
    top.set_aspect("equal", adjustable="datalim")
    mouth.set_aspect("equal")
    top.legend(fontsize=8)
    mouth.legend(fontsize=8, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    _atomic_savefig(fig, path)
    plt.close(fig)
