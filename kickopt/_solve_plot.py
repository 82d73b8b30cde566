"""Picture of a solved kick: top and side views, and the goal mouth seen from the pitch."""

from __future__ import annotations

import numpy as np

from ._files import atomic_savefig
from ._flight import Flight
from ._plot import draw_views
from ._scenario import Scenario
from ._targets import Target, opening


def plot_solution(flight: Flight, scenario: Scenario, target: Target, path: str,
                  title: str = "") -> None:
    """Save a PNG: top view, side view (with the wall) and the goal mouth with the target.

    Arguments:
        flight: the verified flight, simulated with ``save_samples=True``.
        scenario: its scenario.
        target: the target (a region is drawn as its box, a point as a cross).
        path: output PNG (written atomically).
        title: figure title (e.g. the kick and its outcome).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    half, height = float(scenario.goal_width_m) / 2, float(scenario.goal_height_m)
    d, r = float(scenario.line_width_m), float(scenario.ball_radius_m)
    fig, (top, side, mouth) = plt.subplots(1, 3, figsize=(17, 5.5))
    draw_views(top, side, flight, scenario)
    # The frame: posts and bar of their real width, outside the mouth's inner faces.
    mouth.add_patch(plt.Rectangle((-half - d, 0), d, height + d, color="k"))
    mouth.add_patch(plt.Rectangle((half, 0), d, height + d, color="k"))
    mouth.add_patch(plt.Rectangle((-half - d, height), 2 * (half + d), d, color="k"))
    x_lo, x_hi, z_lo, z_hi = opening(scenario)
    mouth.add_patch(plt.Rectangle((x_lo, 0), x_hi - x_lo, z_hi, fill=False, ls="--",
                                  color="gray", label="clean-entry opening (ball centre)"))
    if target.region is not None:
        rx_lo, rx_hi, rz_lo, rz_hi = target.region
        mouth.add_patch(plt.Rectangle((rx_lo, rz_lo), rx_hi - rx_lo, rz_hi - rz_lo,
                                      color="tab:green", alpha=0.2,
                                      label=f"target region: {target.name}"))
    mouth.plot([target.x_m], [target.z_m], "x", color="tab:red", ms=12,
               label="exact point" if target.region is not None else "target")
    if bool(flight.crossed):
        x, _, z = np.asarray(flight.crossing_position_m)
        mouth.add_patch(plt.Circle((x, z), r, fill=False, color="tab:orange", lw=2,
                                   label="ball at the line"))
    mouth.set_xlim(-half - d - 0.3, half + d + 0.3)
    mouth.set_ylim(-0.05, height + d + 0.3)
    mouth.set_xlabel("x (m)")
    mouth.set_ylabel("z (m)")
    mouth.set_title("goal mouth, seen from the pitch")
    mouth.set_aspect("equal")
    # Below the axes, where it covers no post.
    mouth.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)
