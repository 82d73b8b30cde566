"""Pictures of flights: top and side views of pitch, goal, wall and trajectory."""

from __future__ import annotations

import os
import tempfile

import numpy as np

from ._flight import Flight
from ._scenario import Scenario


def atomic_savefig(fig, path: str) -> None:
    """Save a figure as PNG beside ``path`` and rename it there, so that an interrupted run
    never leaves half a file."""
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".kickopt-", suffix=".png", dir=directory)
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=120)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def draw_views(top, side, flight: Flight, scenario: Scenario) -> None:
    """Draw the top view (x, y) and side view (y, z) of a flight on two matplotlib axes.

    Arguments:
        top, side: the axes.
        flight: a flight simulated with ``save_samples=True``.
        scenario: its scenario (goal frame, wall).
    """
    import matplotlib.pyplot as plt

    sol = flight.solution
    t = np.asarray(sol.sample_t_s)
    keep = np.isfinite(t) & (t < float(flight.end_t_s))
    pts = np.concatenate([np.asarray(scenario.ball_position_m)[None],
                          np.asarray(sol.samples)[keep][:, :3],
                          np.asarray(flight.end_position_m)[None]])
    half = float(scenario.goal_width_m) / 2
    height = float(scenario.goal_height_m)
    d = float(scenario.line_width_m)

    top.plot(pts[:, 0], pts[:, 1], "-", color="tab:blue", label="ball centre")
    top.plot([-half - d, half + d], [0, 0], "k-", lw=1)
    top.add_patch(plt.Rectangle((-half - d, -d), d, d, color="k"))
    top.add_patch(plt.Rectangle((half, -d), d, d, color="k"))
    top.plot([-half, -half, half, half], [0, 2, 2, 0], "k--", lw=0.8, label="goal / net")
    side.plot(pts[:, 1], pts[:, 2], "-", color="tab:blue")
    side.plot([0, 0], [0, height], "k-", lw=2)
    side.plot([-d, 0], [height, height], "k-", lw=3)
    side.axhline(0, color="g", lw=1)
    if scenario.wall is not None:
        w = scenario.wall
        c, n = np.asarray(w.centre_m), np.asarray(w.normal)
        tan = np.array([-n[1], n[0]]) * float(w.half_width_m)
        top.plot([c[0] - tan[0], c[0] + tan[0]], [c[1] - tan[1], c[1] + tan[1]], "r-", lw=4,
                 label="wall")
        side.plot([c[1], c[1]], [0, float(w.height_m)], "r-", lw=4)
    if bool(flight.crossed):
        x, y, z = np.asarray(flight.crossing_position_m)
        top.plot([x], [y], "o", color="tab:orange", label="goal-line crossing")
        side.plot([y], [z], "o", color="tab:orange")
    apex = np.asarray(flight.apex_position_m)
    side.plot([apex[1]], [apex[2]], "^", color="tab:green", label="apex")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m), goal at y = 0")
    top.set_title("top view")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="best", fontsize=8)
    side.set_xlabel("y (m)")
    side.set_ylabel("z (m)")
    side.set_title("side view")
    side.legend(loc="best", fontsize=8)


def plot_flight(flight: Flight, scenario: Scenario, path: str, title: str = "") -> None:
    """Save a PNG with a top view and a side view of the flight.

    Arguments:
        flight: a flight simulated with ``save_samples=True``.
        scenario: its scenario.
        path: output PNG path (written atomically).
        title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    draw_views(top, side, flight, scenario)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)
