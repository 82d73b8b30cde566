"""A fault-injecting relay: host <-> pty <-> relay <-> upstream port (the band).

The relay is frame-aware: it splits each direction on 0x00 and decides per frame, with its own
seeded random generator, whether to drop it, flip one bit in it, delay it, or send it twice.
Tests and benchmarks put it between :class:`~device._link.BandLink` and a band.
"""

from __future__ import annotations

import heapq
import itertools
import random
import select
import threading
import time
from dataclasses import dataclass, field

import serial

from device._pty import Pty

__all__ = ["Faults", "DirectionStats", "Relay"]

_MAX_UNFRAMED = 512  # bytes without a delimiter are passed on once this many pile up


@dataclass(frozen=True)
class Faults:
    """Per-frame fault probabilities for one direction.

    Arguments:
        drop: probability that a frame vanishes.
        corrupt: probability that one random bit of the frame (not its delimiter) flips.
        delay: probability that a frame is held back ``delay_s`` seconds.
        duplicate: probability that a frame is sent twice.
        delay_s: how long a delayed frame is held.
    """

    drop: float = 0.0
    corrupt: float = 0.0
    delay: float = 0.0
    duplicate: float = 0.0
    delay_s: float = 0.2


@dataclass
class DirectionStats:
    """What the relay did to one direction."""

    frames: int = 0
    dropped: int = 0
    corrupted: int = 0
    delayed: int = 0
    duplicated: int = 0


@dataclass
class _Direction:
    faults: Faults
    stats: DirectionStats = field(default_factory=DirectionStats)
    buf: bytearray = field(default_factory=bytearray)


class Relay:
    """Relays frames between a new host-side pty and ``upstream``, injecting faults.

    Arguments:
        upstream: the band's port: a pty path or any pyserial URL.
        to_band: faults for host -> band frames.
        to_host: faults for band -> host frames.
        seed: seeds the fault decisions, so a run can be repeated.
        link: optional symlink path for the host-side pty (see :class:`~device._pty.Pty`).

    Attributes:
        path: what the host opens.
    """

    def __init__(
        self,
        upstream: str,
        *,
        to_band: Faults | None = None,
        to_host: Faults | None = None,
        seed: int | None = 0,
        link: str | None = None,
    ) -> None:
        self._rng = random.Random(seed)
        self._up = serial.serial_for_url(upstream, timeout=0)
        self._pty = Pty(link)
        self.path = self._pty.name
        self._dirs = {"to_band": _Direction(to_band or Faults()),
                      "to_host": _Direction(to_host or Faults())}
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._order = itertools.count()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)

    @property
    def stats(self) -> dict[str, DirectionStats]:
        """Counters for ``"to_band"`` and ``"to_host"``."""
        return {name: d.stats for name, d in self._dirs.items()}

    def set_faults(self, *, to_band: Faults | None = None, to_host: Faults | None = None) -> None:
        """Changes the fault probabilities while running."""
        with self._lock:
            if to_band is not None:
                self._dirs["to_band"].faults = to_band
            if to_host is not None:
                self._dirs["to_host"].faults = to_host

    def _ingest(self, name: str, data: bytes, now: float) -> None:
        d = self._dirs[name]
        d.buf += data
        while (end := d.buf.find(0)) >= 0:
            frame = bytes(d.buf[: end + 1])
            del d.buf[: end + 1]
            self._frame(d, name, frame, now)
        if len(d.buf) > _MAX_UNFRAMED:  # not frames at all: pass the noise through untouched
            self._schedule(now, name, bytes(d.buf))
            d.buf.clear()

    def _frame(self, d: _Direction, name: str, frame: bytes, now: float) -> None:
        f, s, rng = d.faults, d.stats, self._rng
        s.frames += 1
        if rng.random() < f.drop:
            s.dropped += 1
            return
        if rng.random() < f.corrupt and len(frame) > 1:
            i = rng.randrange(len(frame) - 1)
            frame = frame[:i] + bytes([frame[i] ^ (1 << rng.randrange(8))]) + frame[i + 1 :]
            s.corrupted += 1
        due = now
        if rng.random() < f.delay:
            due += f.delay_s
            s.delayed += 1
        self._schedule(due, name, frame)
        if rng.random() < f.duplicate:
            s.duplicated += 1
            self._schedule(due, name, frame)

    def _schedule(self, due: float, name: str, data: bytes) -> None:
        heapq.heappush(self._queue, (due, next(self._order), name, data))

    def _flush(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, name, data = heapq.heappop(self._queue)
            if name == "to_band":
                self._up.write(data)
            else:
                self._pty.write(data)

    def _run(self) -> None:
        fds = [self._pty.fileno()]
        try:
            fds.append(self._up.fileno())
        except (AttributeError, NotImplementedError, serial.SerialException):
            pass  # e.g. loop://: poll it on the short timeout instead
        while not self._stop.is_set():
            timeout = 0.005 if len(fds) == 1 else 0.05
            if self._queue:
                timeout = min(timeout, max(self._queue[0][0] - time.monotonic(), 0.0))
            ready, _, _ = select.select(fds, [], [], timeout)
            now = time.monotonic()
            with self._lock:
                if self._pty.fileno() in ready:
                    data = self._pty.read(0)
                    if data:
                        self._ingest("to_band", data, now)
                try:
                    waiting = self._up.in_waiting
                    data = self._up.read(waiting) if waiting else b""
                except (serial.SerialException, OSError):
                    data = b""  # upstream gone: the host sees silence, as with a dead radio
                if data:
                    self._ingest("to_host", data, now)
                self._flush(now)
            if len(fds) > 1 and fds[1] in ready and not data:
                time.sleep(0.005)  # readable yet empty: upstream hung up; do not spin

    def start(self) -> Relay:
        """Starts relaying in a background thread."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stops the thread and closes both sides (the host-side pty disappears)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        self._pty.close()
        try:
            self._up.close()
        except (serial.SerialException, OSError):
            pass

    def __enter__(self) -> Relay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
