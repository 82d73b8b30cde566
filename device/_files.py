"""Durable file helpers: atomic replacement, fsynced appends, key files."""

from __future__ import annotations

import json
import logging
import os
import stat
from pathlib import Path
from typing import Any

from device._protocol import KEY_SIZE

__all__ = [
    "atomic_write_bytes",
    "atomic_write_json",
    "read_json",
    "append_line",
    "load_key",
    "write_key",
    "KeyFileError",
]

logger = logging.getLogger("kickopt.band")


class KeyFileError(ValueError):
    """A key file that is missing or not 32 raw bytes / 64 hex characters."""


def _fsync_dir(path: Path) -> None:
    # A rename is durable only once the directory entry itself reached the disk.
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, mode: int = 0o644) -> None:
    """Replaces ``path`` with ``data`` so that a crash leaves either the old or the new file.

    Writes a temporary file in the same directory with ``mode``, fsyncs it, renames it over
    ``path`` and fsyncs the directory.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    try:
        os.fchmod(fd, mode)  # the umask must not widen or narrow a key file's mode
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.fsync(fd)
    finally:
        os.close(fd)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Atomically writes ``obj`` as JSON (see :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, (json.dumps(obj, sort_keys=True) + "\n").encode())


def read_json(path: str | os.PathLike[str]) -> Any | None:
    """Returns the JSON in ``path``, or ``None`` when the file does not exist."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        return None


def append_line(fd: int, line: str) -> None:
    """Appends one line to an ``O_APPEND`` descriptor and fsyncs it before returning."""
    data = (line.rstrip("\n") + "\n").encode()
    # One write() per line: with O_APPEND the line lands whole even with other writers.
    os.write(fd, data)
    os.fsync(fd)


def load_key(path: str | os.PathLike[str]) -> bytes:
    """Reads a pairing key: 32 raw bytes, or 64 hex characters (surrounding whitespace allowed).

    Raises:
        KeyFileError: the file is missing or holds anything else.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        name = str(path) if len(str(path)) <= 120 else str(path)[:117] + "..."
        raise KeyFileError(f"cannot read key file {name}: {exc.strerror or exc}") from None
    if len(data) == KEY_SIZE:
        key = data
    else:
        try:
            key = bytes.fromhex(data.decode("ascii").strip())
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != KEY_SIZE:
            raise KeyFileError(f"key file {path} is neither 32 raw bytes nor 64 hex characters")
    if stat.S_IMODE(path.stat().st_mode) & 0o077:
        logger.warning("key file %s is readable by others; chmod 600 it", path)
    return key


def write_key(path: str | os.PathLike[str], key: bytes) -> None:
    """Atomically writes ``key`` as 64 hex characters and a newline, mode 0600."""
    if len(key) != KEY_SIZE:
        raise KeyFileError(f"key must be {KEY_SIZE} bytes, got {len(key)}")
    atomic_write_bytes(path, key.hex().encode() + b"\n", mode=0o600)
