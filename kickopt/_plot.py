"""Pictures of flights: top and side views of pitch, goal, wall and trajectory."""

from __future__ import annotations

import numpy as np

from ._files import atomic_savefig
from ._flight import Flight
from ._scenario import Scenario


def _section_patch(plt, centre, width, depth, shape, **kwargs):
    # A post's (or the bar's) cross-section as a matplotlib patch, centred at `centre`.
    if shape == "round":
        return plt.Circle(centre, 0.5 * width, **kwargs)
    if shape == "elliptical":
        from matplotlib.patches import Ellipse

        return Ellipse(centre, width, depth, **kwargs)
    return plt.Rectangle((centre[0] - 0.5 * width, centre[1] - 0.5 * depth), width, depth,
                         **kwargs)


_CONTACT_STYLE = {"ground": ("o", "tab:green"), "post": ("X", "tab:red"),
                  "bar": ("X", "tab:red"), "net": ("s", "k"), "side-netting": ("s", "k"),
                  "wall": ("X", "darkred")}


def draw_views(top, side, flight: Flight, scenario: Scenario) -> None:
    """Draw the top view (x, y) and side view (y, z; x, z for a ball that travels mostly
    across the goal, as from a corner) of a flight on two matplotlib axes:
    the path (bounces included), each contact marked, the frame's posts and bar in their
    shape, the net and the wall.

    Arguments:
        top, side: the axes.
        flight: a flight simulated with ``save_samples=True``.
        scenario: its scenario (goal frame, wall).
    """
    import matplotlib.pyplot as plt

    from ._world import SURFACE_NAMES

    sol = flight.solution
    t = np.asarray(sol.sample_t_s)
    keep = np.isfinite(t) & (t <= float(flight.end_t_s))
    pts = np.concatenate([np.asarray(scenario.ball_position_m)[None],
                          np.asarray(sol.samples)[keep][:, :3],
                          np.asarray(flight.end_position_m)[None]])
    frame = scenario.frame
    half = float(frame.goal_width_m) / 2
    height = float(frame.goal_height_m)
    w, d = float(frame.width_m), float(frame.depth_m)
    side_x, roof, back = float(frame.side_net_x_m), float(frame.roof_z_m), float(frame.net_depth_m)

    top.plot(pts[:, 0], pts[:, 1], "-", color="tab:blue", label="ball centre")
    top.plot([-half - w, half + w], [0, 0], "k-", lw=1)
    for sign in (-1.0, 1.0):
        top.add_patch(_section_patch(plt, (sign * (half + 0.5 * w), -0.5 * d), w, d,
                                     frame.shape, color="k"))
    top.plot([-side_x, -side_x, side_x, side_x], [0, back, back, 0], "k--", lw=0.8,
             label="net")
    # A ball that travels mostly across the goal (a corner) is seen from the pitch (x, z):
    # seen from the side (y, z) its path folds back on itself where it curls in.
    across = abs(pts[-1, 0] - pts[0, 0]) > abs(pts[-1, 1] - pts[0, 1])
    h = 0 if across else 1
    side.plot(pts[:, h], pts[:, 2], "-", color="tab:blue")
    if across:
        for sign in (-1.0, 1.0):
            side.plot([sign * (half + 0.5 * w)] * 2, [0, height + w], "k-", lw=2)
        side.plot([-half - w, half + w], [height + 0.5 * w] * 2, "k-", lw=2)
    else:
        side.plot([-0.5 * d, -0.5 * d], [0, height], "k-", lw=2)
        side.add_patch(_section_patch(plt, (-0.5 * d, height + 0.5 * w), d, w, frame.shape,
                                      color="k"))
        side.plot([0, back, back], [roof, roof, 0], "k--", lw=0.8)
    side.axhline(0, color="g", lw=1)
    if scenario.wall is not None:
        wall = scenario.wall
        c, n = np.asarray(wall.centre_m), np.asarray(wall.normal)
        tan = np.array([-n[1], n[0]]) * float(wall.half_width_m)
        top.plot([c[0] - tan[0], c[0] + tan[0]], [c[1] - tan[1], c[1] + tan[1]], "r-", lw=4,
                 label="wall")
        if across:
            side.fill_between([c[0] - abs(tan[0]), c[0] + abs(tan[0])], 0, float(wall.height_m),
                              color="r", alpha=0.4)
        else:
            side.plot([c[1], c[1]], [0, float(wall.height_m)], "r-", lw=4)
    if bool(flight.crossed):
        x, y, z = np.asarray(flight.crossing_position_m)
        top.plot([x], [y], "o", color="tab:orange", label="goal-line crossing")
        side.plot([(x, y)[h]], [z], "o", color="tab:orange")
    labelled = set()
    for i in range(int(flight.contact_count)):
        code = int(flight.contact_surface[i])
        if code < 0:
            break
        name = SURFACE_NAMES[code]
        marker, colour = _CONTACT_STYLE[name]
        x, y, z = np.asarray(flight.contact_position_m[i])
        label = None if name in labelled else name
        labelled.add(name)
        top.plot([x], [y], marker, color=colour, ms=6, label=label)
        side.plot([(x, y)[h]], [z], marker, color=colour, ms=6)
    apex = np.asarray(flight.apex_position_m)
    side.plot([apex[h]], [apex[2]], "^", color="tab:green", label="apex")
    end = np.asarray(flight.end_position_m)
    top.plot([end[0]], [end[1]], "*", color="k", ms=8, label="end")
    side.plot([end[h]], [end[2]], "*", color="k", ms=8)
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m), goal at y = 0")
    top.set_title("top view")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="best", fontsize=8)
    side.set_xlabel("x (m)" if across else "y (m)")
    side.set_ylabel("z (m)")
    side.set_title("seen from the pitch" if across else "side view")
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
