"""Picture of a solved kick: top and side views, and the goal mouth seen from the pitch."""

from __future__ import annotations

import numpy as np

from ._flight import Flight
from ._plot import atomic_savefig, draw_views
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

    half, height = float(scenario.goal_width_m) / 2, float(scenario.goal_height_m)
    r = float(scenario.ball_radius_m)
    fig, (top, side, mouth) = plt.subplots(1, 3, figsize=(16, 5))
    draw_views(top, side, flight, scenario)
    mouth.plot([-half, -half, half, half], [0, height, height, 0], "k-", lw=3)
    mouth.add_patch(plt.Rectangle((-half + r, 0), 2 * (half - r), height - r, fill=False,
                                  ls="--", color="gray", label="clean-entry opening"))
    mouth.plot([target_xz_m[0]], [target_xz_m[1]], "x", color="tab:red", ms=12, label="target")
    if bool(flight.crossed):
        x, _, z = np.asarray(flight.crossing_position_m)
        mouth.add_patch(plt.Circle((x, z), r, fill=False, color="tab:orange", label="ball"))
    mouth.set_xlabel("x (m)")
    mouth.set_ylabel("z (m)")
    mouth.set_title("goal mouth")
    mouth.set_aspect("equal")
    mouth.legend(fontsize=8, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)
