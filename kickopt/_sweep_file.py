"""Sweep files: ``.npz`` (and ``.csv``) outputs, shards of a sweep and their merge.

A grid sweep's ``.npz`` holds one 1-D array per axis named after its parameter (user units),
``outcome`` (integer codes; ``outcome_labels[code]`` is the label), ``margin_m``,
``crossing_x_m``, ``crossing_z_m``, ``flight_time_s``, ``wall_clearance_m`` and
``whole_flight`` (1 where the whole flight was integrated, 0 where the contact-free flight
decided the point exactly: :data:`kickopt._sweep.OUTPUTS`), each shaped like the grid
(axes in the order given), and ``meta``: a JSON string describing the sweep (scenario, model,
base kick, integrator, tolerance, flight, ``spec_digest``). A Monte Carlo sweep's
file holds one array per varied parameter with every sample's value and the outputs per
sample. A shard (``kickopt sweep --shard I/N``) holds its flat slice ``index_start:
index_stop`` of the outputs; :func:`merge` checks that the shards come from one sweep and
cover it exactly once, and rebuilds the file a single run writes.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from collections.abc import Sequence

import numpy as np

from ._files import atomic_write_bytes
from ._sweep import OUTCOME_LABELS, OUTPUTS

FORMAT = "kickopt-sweep"
VERSION = 2


def spec_digest(meta: dict) -> str:
    """BLAKE2s digest of everything that determines a sweep's numbers."""
    keys = ("mode", "names", "axes", "mean", "sigma", "seed", "samples", "kick", "scenario",
            "model", "integrator", "dtype")
    blob = json.dumps({k: meta.get(k) for k in keys}, sort_keys=True).encode()
    return hashlib.blake2s(blob, digest_size=16).hexdigest()


def sweep_arrays(result, meta: dict, shape: tuple[int, ...] | None) -> dict[str, np.ndarray]:
    """The arrays of a sweep file.

    Arguments:
        result: the :class:`~kickopt._sweep.SweepResult`.
        meta: the sweep's description (JSON-ready; ``names`` and, for a grid, ``axes``).
        shape: the grid's shape (None for Monte Carlo). A partial result (a shard) stays flat.

    Returns:
        ``{name: array}`` for :func:`save`.
    """
    meta = dict(meta)
    meta["format"], meta["version"] = FORMAT, VERSION
    meta["spec_digest"] = spec_digest(meta)
    partial = (result.start, result.stop) != (0, result.size)
    arrays: dict[str, np.ndarray] = {}
    if meta["mode"] == "grid":
        for name, axis in zip(meta["names"], meta["axes"], strict=True):
            arrays[name] = np.asarray(axis, np.float64)
    else:
        for j, name in enumerate(meta["names"]):
            arrays[name] = result.values[:, j].copy()
    for k in OUTPUTS:
        v = result.outputs[k]
        arrays[k] = v if (partial or shape is None) else v.reshape(shape)
    arrays["outcome_labels"] = np.asarray(OUTCOME_LABELS)
    if partial:
        arrays["index_start"] = np.asarray(result.start, np.int64)
        arrays["index_stop"] = np.asarray(result.stop, np.int64)
    arrays["meta"] = np.asarray(json.dumps(meta, sort_keys=True))
    return arrays


def save(path: str, arrays: dict[str, np.ndarray]) -> None:
    """Write a sweep file atomically (``.npz``)."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def load(path: str) -> dict[str, np.ndarray]:
    """Read a sweep file; ``ValueError`` (one line) when it is not one.

    Arguments:
        path: the ``.npz``.

    Returns:
        Its arrays, ``meta`` parsed into a dict.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable .npz file ({exc})") from None
    try:
        meta = json.loads(str(arrays["meta"]))
        assert meta["format"] == FORMAT
    except (KeyError, AssertionError, json.JSONDecodeError, TypeError):
        raise ValueError(f"{path}: not a kickopt sweep file") from None
    if meta.get("version") != VERSION:
        raise ValueError(f"{path}: sweep file version {meta.get('version')!r} is not supported")
    arrays["meta"] = meta
    return arrays


def merge(paths: Sequence[str]) -> dict[str, np.ndarray]:
    """Join the shards of one sweep into the file a single run writes.

    Arguments:
        paths: the shard files, in any order.

    Returns:
        The full sweep's arrays (for :func:`save`).

    Raises:
        ValueError: the shards come from different sweeps, overlap or leave a gap.
    """
    parts = [(p, load(p)) for p in paths]
    first_path, first = parts[0]
    digest = first["meta"]["spec_digest"]
    for p, a in parts:
        if "index_start" not in a:
            raise ValueError(f"{p}: not a shard (it holds a whole sweep)")
        if a["meta"]["spec_digest"] != digest:
            raise ValueError(f"{p} and {first_path} are shards of different sweeps "
                             "(scenario, parameters, integrator or dtype differ)")
    parts.sort(key=lambda pa: int(pa[1]["index_start"]))
    meta = first["meta"]
    size = int(meta["size"])
    position = 0
    for p, a in parts:
        lo, hi = int(a["index_start"]), int(a["index_stop"])
        if lo < position:
            raise ValueError(f"{p}: shard {lo}:{hi} overlaps the previous one (points "
                             f"{lo}:{position} twice)")
        if lo > position:
            raise ValueError(f"a shard is missing: none covers points {position}:{lo} of the "
                             f"sweep's {size}")
        position = hi
    if position != size:
        raise ValueError(f"the shards cover 0:{position} of the sweep's {size} points: "
                         "a shard is missing")
    meta = {k: v for k, v in meta.items() if k != "shard"}
    out: dict[str, np.ndarray] = {}
    names = meta["names"]
    for name in names:
        out[name] = (first[name] if meta["mode"] == "grid" else
                     np.concatenate([a[name] for _, a in parts]))
    shape = tuple(meta["shape"]) if meta["mode"] == "grid" else None
    for k in OUTPUTS:
        v = np.concatenate([a[k] for _, a in parts])
        out[k] = v.reshape(shape) if shape is not None else v
    out["outcome_labels"] = first["outcome_labels"]
    out["meta"] = np.asarray(json.dumps(meta, sort_keys=True))
    return out


def save_csv(path: str, arrays: dict[str, np.ndarray]) -> None:
    """One row per point: the parameters (user units), the outcome label and the outputs.

    Arguments:
        path: destination (written atomically).
        arrays: a sweep file's arrays (``meta`` as a dict or JSON string).
    """
    meta = arrays["meta"]
    meta = json.loads(str(meta)) if not isinstance(meta, dict) else meta
    names = meta["names"]
    if meta["mode"] == "grid" and "index_start" not in arrays:
        grids = np.meshgrid(*(arrays[n] for n in names), indexing="ij")
        columns = [g.ravel() for g in grids]
    elif meta["mode"] == "grid":
        axes = [np.asarray(arrays[n]) for n in names]
        flat = np.arange(int(arrays["index_start"]), int(arrays["index_stop"]))
        columns = [axes[j][k] for j, k in enumerate(np.unravel_index(flat, meta["shape"]))]
    else:
        columns = [np.ravel(arrays[n]) for n in names]
    labels = np.asarray(OUTCOME_LABELS)[np.ravel(arrays["outcome"]).astype(int)]
    values = [np.ravel(arrays[k]) for k in OUTPUTS[1:]]
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(list(names) + ["outcome"] + list(OUTPUTS[1:]))
    for row in zip(*columns, labels, *values, strict=True):
        writer.writerow([f"{v:.9g}" if isinstance(v, (float, np.floating)) else v for v in row])
    atomic_write_bytes(path, text.getvalue().encode())
