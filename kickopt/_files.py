"""Output files written whole or not at all: bytes, JSON and figures.

Every file kickopt writes for the user (sweep archives and tables, model files, studies,
pictures) goes through :func:`atomic_write_bytes`: a temporary file beside the destination,
fsynced, renamed over it, the directory fsynced. An interrupted run (Ctrl-C, a crash, a full
disk) leaves the old file or the new one, never half of one. The new file gets the mode a
plain ``open()`` would give it (0666 less the umask), not ``mkstemp``'s private 0600.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from typing import Any


def _umask() -> int:
    # os.umask can only be read by setting it; set it straight back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_directory(directory: str) -> None:
    # A rename is durable once the directory entry itself is on the disk.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on a directory
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Replace ``path`` with ``data`` atomically and durably.

    Arguments:
        path: the destination (its directory must exist and be writable).
        data: the whole content.

    Raises:
        OSError: the file could not be written (nothing is left behind).
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    suffix = os.path.splitext(path)[1] or ".tmp"
    fd, tmp = tempfile.mkstemp(prefix=".kickopt-", suffix=suffix, dir=directory)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_directory(directory)


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON with :func:`atomic_write_bytes`.

    Arguments:
        path: the destination.
        obj: a JSON-ready object.
    """
    atomic_write_bytes(path, (json.dumps(obj, indent=1) + "\n").encode())


def atomic_savefig(fig, path: str | os.PathLike[str], dpi: int = 120) -> None:
    """Save a matplotlib figure as PNG with :func:`atomic_write_bytes`.

    Arguments:
        fig: the figure.
        path: the destination.
        dpi: resolution, dots per inch.
    """
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    atomic_write_bytes(path, buffer.getvalue())
