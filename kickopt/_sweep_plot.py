"""Pictures of sweeps: success maps, 1-D profiles, Monte Carlo goal-mouth scatters and the
penalty-window study."""

from __future__ import annotations

import numpy as np

from ._files import atomic_savefig
from ._parameters import PARAMETERS

# One colour per outcome label; labels the physics core may add later get the fallbacks.
OUTCOME_COLOURS = {"goal": "#2ca02c", "woodwork": "#ff7f0e", "wide": "#9a9a9a",
                   "over": "#1f77b4", "short": "#8c564b", "blocked": "#d62728"}
_FALLBACK = ("#9467bd", "#e377c2", "#bcbd22", "#17becf", "#393b79")
MARGIN_LEVELS_M = (-0.5, -0.25, -0.1, 0.1, 0.25, 0.5)


def _colours(labels):
    extra = iter(_FALLBACK)
    return [OUTCOME_COLOURS.get(str(lab)) or next(extra, "#000000") for lab in labels]


def axis_label(name: str) -> str:
    """``speed (m/s)``, ``cd_scale``, ..."""
    unit = PARAMETERS[name].unit if name in PARAMETERS else ""
    return f"{name} ({unit})" if unit else name


def _legend(ax, labels, colours, present):
    import matplotlib.patches as mpatches

    handles = [mpatches.Patch(color=colours[i], label=str(labels[i])) for i in present]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
              title="outcome", title_fontsize=8)


def _continuous_part(margin, jump=4.0):
    """The margin where it is continuous across the grid, NaN beside a jump.

    A bounce just before or after the line, a post or the wall moves the crossing by metres
    between neighbouring grid points; contours drawn across such a jump are a bundle of every
    level and small closed loops, not the margin. A step between neighbours counts as a jump
    when it exceeds ``jump`` times the median step along that axis (and 2 cm).
    """
    out = margin.copy()
    for axis in range(margin.ndim):
        step = np.abs(np.diff(margin, axis=axis))
        finite = step[np.isfinite(step)]
        if finite.size == 0:
            continue
        big = step > max(jump * float(np.median(finite)), 0.02)
        lo = [slice(None)] * margin.ndim
        hi = [slice(None)] * margin.ndim
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        out[tuple(lo)][big] = np.nan
        out[tuple(hi)][big] = np.nan
    return out


def _map_2d(ax, x, y, codes, margin, labels, colours, x_name, y_name):
    from matplotlib.colors import BoundaryNorm, ListedColormap

    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(len(labels) + 1) - 0.5, len(labels))
    ax.pcolormesh(x, y, codes.T, cmap=cmap, norm=norm, shading="nearest", rasterized=True)
    crossed = _continuous_part(np.where(np.isfinite(margin), margin, np.nan))
    if np.isfinite(crossed).sum() > 3 and len(x) > 1 and len(y) > 1:
        lo, hi = np.nanmin(crossed), np.nanmax(crossed)
        levels = [v for v in MARGIN_LEVELS_M if lo < v < hi]
        if levels:
            cs = ax.contour(x, y, crossed.T, levels=levels, colors="k", linewidths=0.6,
                            alpha=0.6)
            ax.clabel(cs, fmt=lambda v: f"{v * 100:+.0f} cm", fontsize=7)
        if lo < 0 < hi:
            ax.contour(x, y, crossed.T, levels=[0.0], colors="k", linewidths=1.4)
    ax.set_xlabel(axis_label(x_name))
    ax.set_ylabel(axis_label(y_name))


def plot_sweep(arrays: dict, path: str, title: str = "",
               mark: tuple[float, float] | None = None) -> None:
    """Save a PNG of a sweep file's arrays.

    A 2-D grid is a success map (outcome classes in colour, contours of the margin inside
    the clean-entry opening in cm, the zero contour bold); a 1-D grid a profile of the
    margin coloured by outcome; 3-4 axes a map of the fraction of scoring points over the
    other axes against the first two; a Monte Carlo sweep the crossing points in the goal
    mouth.

    Arguments:
        arrays: the sweep's arrays (``meta`` as a dict).
        path: output PNG (written atomically).
        title: figure title.
        mark: a point to mark on a 2-D map (the solved kick), axis units.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta = arrays["meta"]
    labels = [str(v) for v in arrays["outcome_labels"]]
    colours = _colours(labels)
    codes = np.asarray(arrays["outcome"]).astype(int)
    margin = np.asarray(arrays["margin_m"], float)
    margin = np.where(np.isfinite(arrays["crossing_x_m"]), margin, np.nan)
    present = sorted(set(np.unique(codes).tolist()))
    names = meta["names"]
    if meta["mode"] != "grid":
        fig, ax = plt.subplots(figsize=(8, 4.8))
        _goal_mouth(ax, arrays, meta, labels, colours)
        _legend(ax, labels, colours, present)
    elif len(names) == 1:
        fig, ax = plt.subplots(figsize=(9, 4.5))
        x = np.asarray(arrays[names[0]])
        for i in present:
            sel = codes == i
            ax.scatter(x[sel], np.where(np.isfinite(margin[sel]), margin[sel] * 100, np.nan),
                       s=8, color=colours[i], label=labels[i])
        ax.plot(x, margin * 100, "-", color="k", lw=0.6, alpha=0.5)
        ax.axhline(0, color="k", lw=1)
        ymin = ax.get_ylim()[0]
        ax.scatter(x, np.full_like(x, ymin), c=[colours[c] for c in codes], marker="s", s=12)
        ax.set_xlabel(axis_label(names[0]))
        ax.set_ylabel("margin inside the clean-entry opening (cm)")
        _legend(ax, labels, colours, present)
    elif len(names) == 2:
        fig, ax = plt.subplots(figsize=(9, 6))
        _map_2d(ax, np.asarray(arrays[names[0]]), np.asarray(arrays[names[1]]), codes,
                margin, labels, colours, names[0], names[1])
        _legend(ax, labels, colours, present)
        x, y = np.asarray(arrays[names[0]]), np.asarray(arrays[names[1]])
        ax.set_xlim(x.min(), x.max()) if x.size > 1 else None
        ax.set_ylim(y.min(), y.max()) if y.size > 1 else None
        if mark is not None:
            text = (f"solved kick: {names[0]} {mark[0]:.2f}, {names[1]} {mark[1]:.2f}")
            inside = x.min() <= mark[0] <= x.max() and y.min() <= mark[1] <= y.max()
            if inside:
                ax.plot([mark[0]], [mark[1]], "*", color="w", mec="k", ms=16)
                ax.annotate(text, mark, textcoords="offset points", xytext=(8, 8),
                            fontsize=8, bbox={"boxstyle": "round", "fc": "w", "alpha": 0.8})
            else:
                ax.text(0.02, 0.02, text + " (outside the map)", transform=ax.transAxes,
                        fontsize=8, bbox={"boxstyle": "round", "fc": "w", "alpha": 0.8})
    else:
        fig, ax = plt.subplots(figsize=(9, 6))
        goal = labels.index("goal") if "goal" in labels else 0
        fraction = np.mean(codes == goal, axis=tuple(range(2, codes.ndim)))
        x, y = np.asarray(arrays[names[0]]), np.asarray(arrays[names[1]])
        mesh = ax.pcolormesh(x, y, fraction.T, cmap="Greens", vmin=0, vmax=1,
                             shading="nearest", rasterized=True)
        fig.colorbar(mesh, ax=ax, label=f"fraction scoring over {', '.join(names[2:])}")
        ax.set_xlabel(axis_label(names[0]))
        ax.set_ylabel(axis_label(names[1]))
    if title:
        import textwrap

        # Long titles (many fixed or noisy parameters) wrap rather than run off the figure.
        ax.set_title(textwrap.fill(title, 100), fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)


def _goal_mouth(ax, arrays, meta, labels, colours, max_points: int = 20000):
    import matplotlib.pyplot as plt

    scenario = meta["scenario"]
    half, height = 0.5 * scenario["goal_width_m"], scenario["goal_height_m"]
    r = scenario["ball_radius_m"]
    x, z = np.asarray(arrays["crossing_x_m"]), np.asarray(arrays["crossing_z_m"])
    codes = np.asarray(arrays["outcome"]).astype(int)
    ok = np.flatnonzero(np.isfinite(x))
    if ok.size > max_points:
        ok = np.random.default_rng(0).choice(ok, max_points, replace=False)
    ax.scatter(x[ok], z[ok], s=3, c=[colours[c] for c in codes[ok]], alpha=0.6,
               rasterized=True)
    ax.plot([-half, -half, half, half], [0, height, height, 0], "k-", lw=3)
    ax.add_patch(plt.Rectangle((-half + r, 0), 2 * (half - r), height - r, fill=False,
                               ls="--", color="gray"))
    ax.axhline(0, color="g", lw=1)
    # The view: the goal and the middle 99 % of the crossings (after a post or a bounce a
    # whole flight may cross the plane far from the goal); how many it leaves out is said.
    if ok.size:
        lo_x, hi_x = np.percentile(x[ok], [0.5, 99.5])
        hi_z = np.percentile(z[ok], 99.5)
        left, right = min(-half - 1.0, lo_x), max(half + 1.0, hi_x)
        top = max(height + 1.0, hi_z)
        ax.set_xlim(left, right)
        ax.set_ylim(-0.1 * top, top)
        inside = (x[ok] >= left) & (x[ok] <= right) & (z[ok] <= top)
        if not inside.all():
            ax.text(0.01, 0.01, f"{np.sum(~inside)} of {ok.size} crossings shown lie outside "
                    "this view", transform=ax.transAxes, fontsize=7, color="0.3")
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("crossing x (m)")
    ax.set_ylabel("crossing z (m)")


def plot_penalty_window(study: dict, path: str) -> None:
    """Save the penalty-window study as a PNG: for each speed, the elevations whose ball
    centre crosses the line inside the band, with and without drag.

    Arguments:
        study: :func:`kickopt._studies.penalty_window`'s result.
        path: output PNG (written atomically).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6))
    styles = {"vacuum": ("tab:blue", "no drag (vacuum)"), "aero": ("tab:orange", "drag (aero)")}
    for model_name, rows in study["windows"].items():
        colour, label = styles.get(model_name, ("tab:gray", model_name))
        speeds = np.asarray([r["speed_mps"] for r in rows])
        most = max((len(r["elevation_deg"]) for r in rows), default=0)
        for k in range(most):
            lo = np.asarray([r["elevation_deg"][k][0] if len(r["elevation_deg"]) > k
                             else np.nan for r in rows])
            hi = np.asarray([r["elevation_deg"][k][1] if len(r["elevation_deg"]) > k
                             else np.nan for r in rows])
            ax.fill_between(speeds, lo, hi, color=colour, alpha=0.45, lw=0,
                            label=label if k == 0 else None)
            ax.plot(speeds, lo, "-", color=colour, lw=0.8)
            ax.plot(speeds, hi, "-", color=colour, lw=0.8)
    seed = study.get("seed", {})
    for theta in seed.get("elevations_deg", ()):
        ax.axhline(theta, color="k", ls=":", lw=1)
        ax.annotate(f"seed: {theta:g} deg", (ax.get_xlim()[0], theta), xytext=(4, 3),
                    textcoords="offset points", fontsize=8)
    if "min_speed_mps" in seed:
        ax.axvline(seed["min_speed_mps"], color="k", ls="--", lw=1)
        ax.annotate(f"seed: {seed['min_speed_mps'] * 3.6:.2f} km/h", (seed["min_speed_mps"],
                    ax.get_ylim()[1]), xytext=(4, -12), textcoords="offset points", fontsize=8)
    band = study["band"]
    ax.set_title(f"{study['scenario']}: elevations that put the ball centre {band['low_m']:.2f}-"
                 f"{band['high_m']:.2f} m high at the line, {abs(band['x_m']):.2f} m from the "
                 "centre", fontsize=10)
    ax.set_xlabel("launch speed (m/s)")
    ax.set_ylabel("elevation window (deg)")
    secondary = ax.secondary_xaxis("top", functions=(lambda v: v * 3.6, lambda v: v / 3.6))
    secondary.set_xlabel("launch speed (km/h)")
    ax.legend(loc="upper right", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)
