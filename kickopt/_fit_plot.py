"""Picture of a model fit: residuals against time, and the tracks with the fitted flights."""

from __future__ import annotations

from ._files import atomic_savefig


def plot_fit(tracks, result, path: str) -> None:
    """Save a PNG: residuals (model - measurement, cm) against time per coordinate, and the
    measured points with the fitted flights seen from the side and from above.

    Arguments:
        tracks: the fitted :class:`kickopt._fit.Track` s.
        result: the :class:`kickopt._fit.FitResult`.
        path: output PNG (written atomically).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (res, side, top) = plt.subplots(1, 3, figsize=(16, 4.8))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (track, r) in enumerate(zip(tracks, result.residuals_m, strict=True)):
        t = track.t_s
        for c, (name, style) in enumerate((("x", "-"), ("y", "--"), ("z", ":"))):
            res.plot(t, r[:, c] * 100, style, color=colours[c], lw=0.9,
                     label=name if k == 0 else None)
        model = track.position_m + r
        colour = colours[(k + 3) % len(colours)]
        side.plot(track.position_m[:, 1], track.position_m[:, 2], ".", ms=3, color=colour,
                  alpha=0.6, label="measured" if k == 0 else None)
        side.plot(model[:, 1], model[:, 2], "-", color="k", lw=1,
                  label="fitted" if k == 0 else None)
        top.plot(track.position_m[:, 0], track.position_m[:, 1], ".", ms=3, color=colour,
                 alpha=0.6)
        top.plot(model[:, 0], model[:, 1], "-", color="k", lw=1)
    res.axhline(0, color="k", lw=0.8)
    res.set_xlabel("t (s)")
    res.set_ylabel("residual, model - measured (cm)")
    res.set_title(f"residual RMS {result.residual_rms_m * 100:.2f} cm")
    res.legend(fontsize=8)
    side.set_xlabel("y (m)")
    side.set_ylabel("z (m)")
    side.set_title("side view")
    side.legend(fontsize=8)
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view")
    top.set_aspect("equal", adjustable="datalim")
    shared = ", ".join(f"{k} {v['value']:.3f} ± {v['sigma']:.3f}"
                       for k, v in result.shared.items() if v["sigma"] > 0)
    fig.suptitle(f"kickopt fit: {len(tracks)} flight(s); {shared}" if shared else
                 f"kickopt fit: {len(tracks)} flight(s)")
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)
