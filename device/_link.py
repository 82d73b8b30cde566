"""Host side of the wristband link: stop-and-wait delivery over any pyserial URL.

One frame is outstanding at a time. It is retransmitted (same packet bytes, same seq) every
``retransmit_interval`` until an ACK that verifies arrives or ``give_up_after`` passes; then an
alarm is raised (logged, returned/raised, and passed to a callback). A background thread PINGs
every ``ping_interval`` and keeps a link state; a lost port is reopened as soon as it is back.
The host seq counter is persisted before every send so seqs only grow across restarts, and
every command, retry, ACK and alarm is appended to an fsynced JSON-lines log.
"""

from __future__ import annotations

import enum
import fcntl
import hashlib
import json
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import serial

from device._files import append_line, atomic_write_json, read_json
from device._protocol import (
    KEY_SIZE,
    SEQ_MAX,
    ZERO_KEY,
    AckBody,
    AckStatus,
    ClearBody,
    FrameDecoder,
    FrameType,
    GoalBody,
    Packet,
    PairBody,
    ProtocolError,
    TagError,
    TestBody,
    build_packet,
    frame_packet,
    parse_packet,
)

__all__ = [
    "LinkState",
    "Delivery",
    "LinkStatus",
    "LinkError",
    "PortError",
    "StateDirBusy",
    "DeliveryAlarm",
    "WrongKeyError",
    "BandNotPairedError",
    "BandRefusedError",
    "BandLink",
    "DeliveryLog",
    "default_state_dir",
]

logger = logging.getLogger("kickopt.band")

STATE_FILE = "host-state.json"
LOG_FILE = "delivery.log"
LOCK_FILE = "lock"
READ_SLICE_S = 0.01


def default_state_dir() -> Path:
    """``$XDG_STATE_HOME/kickopt``, or ``~/.local/state/kickopt``."""
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local",
                                                            "state")
    return Path(base) / "kickopt"


def _fingerprint(key: bytes) -> str:
    # Names a key in the state file without storing it.
    return hashlib.blake2s(key, digest_size=8, person=b"kickfp").hexdigest()


class LinkState(enum.StrEnum):
    """Link health as the operator sees it."""

    UP = "up"  # recent ACKs, first try, quick
    DEGRADED = "degraded"  # ACKs arrive but needed retries, were lost or slow
    DOWN = "down"  # no port, or no ACK for ``down_after`` seconds


@dataclass(frozen=True)
class Delivery:
    """The outcome of one command.

    ``latency_s`` runs from the first send to the accepted ACK; ``attempts`` counts frames sent
    (a resync's new seq included).
    """

    command: str
    seq: int
    ok: bool
    status: int | None
    attempts: int
    latency_s: float | None
    band_high_water: int | None = None
    band_seq: int | None = None
    resynced: bool = False
    alarm: str | None = None
    decision_id: int | None = None


class LinkStatus(NamedTuple):
    """A snapshot for ``band status``."""

    state: LinkState
    port: str
    port_open: bool
    rtt_s: float | None
    last_ack_age_s: float | None
    band_high_water: int | None
    band_seq: int | None
    host_seq: int


class LinkError(Exception):
    """Base of the link's errors; the message is one line for the operator."""


class PortError(LinkError):
    """The serial port cannot be opened."""


class StateDirBusy(LinkError):
    """Another process holds the state directory (it would race the seq counter)."""


class DeliveryAlarm(LinkError):
    """A command was not acknowledged in time (or was refused); ``delivery`` has the details."""

    def __init__(self, message: str, delivery: Delivery) -> None:
        super().__init__(message)
        self.delivery = delivery


class WrongKeyError(DeliveryAlarm):
    """The band answered, but its ACKs do not verify with this key."""


class BandNotPairedError(DeliveryAlarm):
    """The band answered "bad tag" with the all-zero key: it was never paired."""


class BandRefusedError(DeliveryAlarm):
    """The band answered with an authentic non-OK status (e.g. 5, not in pairing mode)."""


class DeliveryLog:
    """Append-only JSON-lines log; every line is fsynced before :meth:`write` returns."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self._lock = threading.Lock()

    def write(self, event: str, **fields: Any) -> None:
        """Appends ``{"ts": ..., "mono": ..., "event": event, **fields}``."""
        record = {
            "ts": datetime.now(UTC).isoformat(timespec="milliseconds"),
            "mono": round(time.monotonic(), 6),
            "event": event,
            **fields,
        }
        line = json.dumps(record, default=str)
        with self._lock:
            if self._fd >= 0:
                append_line(self._fd, line)

    def close(self) -> None:
        """Closes the file."""
        with self._lock:
            if self._fd >= 0:
                os.close(self._fd)
                self._fd = -1


class _Aborted(Exception):
    """A background PING gave way to a command."""


class BandLink:
    """Authenticated, acknowledged link to a wristband.

    Arguments:
        port: a pyserial URL or device path (``/dev/ttyUSB0``, ``socket://h:p``, a pty path...).
        key: the 32-byte pairing key (use the all-zero key only to pair a fresh band).
        state_dir: where the seq counters, the delivery log and the lock live.
        baud: serial speed.
        retransmit_interval: seconds between retransmissions of an unacknowledged frame.
        give_up_after: seconds after the first send at which a command raises its alarm.
        ping_interval: seconds between background PINGs; ``None`` disables the thread.
        down_after: seconds without any ACK after which the link counts as down.
        on_alarm: called with the failed :class:`Delivery` of every alarm.
        on_state: called with the new :class:`LinkState` on every change.
        raise_on_alarm: raise :class:`DeliveryAlarm` (default) or return the failed delivery.
        require_port: raise :class:`PortError` now if the port cannot be opened; otherwise the
            link starts down and keeps trying.
    """

    def __init__(
        self,
        port: str,
        key: bytes,
        *,
        state_dir: str | os.PathLike[str] | None = None,
        baud: int = 9600,
        retransmit_interval: float = 0.1,
        give_up_after: float = 1.0,
        ping_interval: float | None = 1.0,
        down_after: float = 3.0,
        reconnect_interval: float = 0.2,
        on_alarm: Callable[[Delivery], None] | None = None,
        on_state: Callable[[LinkState], None] | None = None,
        raise_on_alarm: bool = True,
        require_port: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if len(key) != KEY_SIZE:
            raise ValueError(f"key must be {KEY_SIZE} bytes, got {len(key)}")
        self.url = port
        self.key = bytes(key)
        self.baud = baud
        self.retransmit_interval = retransmit_interval
        self.give_up_after = give_up_after
        self.ping_interval = ping_interval
        self.down_after = down_after
        self.reconnect_interval = reconnect_interval
        self.on_alarm = on_alarm
        self.on_state = on_state
        self.raise_on_alarm = raise_on_alarm
        self.clock = clock

        self.state_dir = Path(state_dir) if state_dir is not None else default_state_dir()
        self.state_dir.mkdir(parents=True, exist_ok=True)
        self._lock_fd = self._take_lock()
        self._io_lock = threading.Lock()
        self._urgent = 0  # commands waiting for the port; a background PING yields to them
        self._urgent_lock = threading.Lock()
        self._closed = threading.Event()

        state = read_json(self.state_dir / STATE_FILE) or {}
        self._host_seq = int(state.get("host_seq", 0))
        self._band_seqs: dict[str, int] = dict(state.get("band_seqs", {}))
        self.log = DeliveryLog(self.state_dir / LOG_FILE)

        self._port: serial.SerialBase | None = None
        self._open_error: str | None = None  # logged once per distinct failure
        self._next_open = 0.0
        self._decoder = FrameDecoder(self.key)
        self._recent: deque[tuple[bool, int]] = deque(maxlen=5)
        self._last_ack: float | None = None
        self._last_exchange = -float("inf")
        self.rtt_s: float | None = None
        self.band_high_water: int | None = None
        self._state = LinkState.DOWN

        opened = self._ensure_port()
        if not opened and require_port:
            self._release()
            raise PortError(self._open_error or f"cannot open port {port}")
        self._pinger: threading.Thread | None = None
        if ping_interval is not None:
            self._pinger = threading.Thread(target=self._ping_loop, name="band-ping", daemon=True)
            self._pinger.start()

    # -- resources ------------------------------------------------------------------------

    def _take_lock(self) -> int:
        fd = os.open(self.state_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StateDirBusy(
                f"state dir {self.state_dir} is in use by another band link"
            ) from None
        return fd

    def _release(self) -> None:
        if hasattr(self, "log"):
            self.log.close()
        if self._lock_fd >= 0:
            os.close(self._lock_fd)  # closing drops the flock
            self._lock_fd = -1

    def close(self) -> None:
        """Stops the PING thread, saves the counters, closes the port, the log and the lock."""
        if self._closed.is_set():
            return
        self._closed.set()
        if self._pinger is not None:
            self._pinger.join(timeout=3)
        with self._io_lock:
            self._save_state()
            self._close_port()
        self._release()

    def __enter__(self) -> BandLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- persistent counters --------------------------------------------------------------

    @property
    def host_seq(self) -> int:
        """The last seq this host used."""
        return self._host_seq

    @property
    def band_seq(self) -> int:
        """The last band (ACK) seq accepted from the band with this key."""
        return self._band_seqs.get(_fingerprint(self.key), 0)

    def _set_band_seq(self, value: int) -> None:
        self._band_seqs[_fingerprint(self.key)] = value

    def _save_state(self) -> None:
        atomic_write_json(self.state_dir / STATE_FILE,
                          {"host_seq": self._host_seq, "band_seqs": self._band_seqs})

    def _next_seq(self) -> int:
        if self._host_seq >= SEQ_MAX:
            raise LinkError("host seq counter exhausted; pair the band again with a new state")
        self._host_seq += 1
        self._save_state()  # durable before the frame with this seq can leave
        return self._host_seq

    # -- port -----------------------------------------------------------------------------

    def _ensure_port(self) -> bool:
        if self._port is not None:
            return True
        now = self.clock()
        if now < self._next_open:
            return False
        try:
            # A fixed short read timeout: setting it per read would reconfigure the tty each
            # time; the exchange loop re-checks its timers after every read instead.
            self._port = serial.serial_for_url(self.url, baudrate=self.baud,
                                               timeout=READ_SLICE_S, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._next_open = now + self.reconnect_interval
            message = f"cannot open port {self.url}: {exc}"
            if message != self._open_error:
                self.log.write("port", state="unavailable", port=self.url, error=str(exc))
            self._open_error = message
            return False
        self._decoder.reset()
        self._open_error = None
        self.log.write("port", state="open", port=self.url)
        return True

    def _close_port(self) -> None:
        if self._port is not None:
            try:
                self._port.close()
            except (serial.SerialException, OSError):
                pass
            self._port = None

    def _lost(self, exc: Exception) -> None:
        logger.warning("band port %s lost: %s", self.url, exc)
        self.log.write("port", state="lost", port=self.url, error=str(exc))
        self._close_port()
        self._next_open = self.clock() + self.reconnect_interval / 2
        self._update_state()

    def _write(self, data: bytes) -> bool:
        if not self._ensure_port():
            return False
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as exc:
            self._lost(exc)
            return False
        return True

    def _read(self, timeout: float) -> list[Packet | ProtocolError]:
        if not self._ensure_port():
            time.sleep(max(0.0, min(timeout, self._next_open - self.clock())))
            return []
        try:
            data = self._port.read(max(1, self._port.in_waiting))
        except (serial.SerialException, OSError) as exc:
            self._lost(exc)
            return []
        return self._decoder.feed(data) if data else []

    # -- link state -----------------------------------------------------------------------

    @property
    def state(self) -> LinkState:
        """The current link state (recomputed)."""
        return self._update_state()

    def _update_state(self) -> LinkState:
        now = self.clock()
        if self._port is None or self._last_ack is None or now - self._last_ack > self.down_after:
            new = LinkState.DOWN
        elif any(not ok or attempts > 1 for ok, attempts in self._recent) or (
            self.rtt_s is not None and self.rtt_s > 0.5
        ):
            new = LinkState.DEGRADED
        else:
            new = LinkState.UP
        if new != self._state:
            old, self._state = self._state, new
            self.log.write("link", state=new.value, previous=old.value, rtt_s=self.rtt_s)
            logger.info("band link %s", new.value)
            if self.on_state is not None:
                self.on_state(new)
        return new

    def status(self) -> LinkStatus:
        """Returns a :class:`LinkStatus` snapshot."""
        state = self._update_state()
        age = None if self._last_ack is None else self.clock() - self._last_ack
        return LinkStatus(state, self.url, self._port is not None, self.rtt_s, age,
                          self.band_high_water, self.band_seq, self._host_seq)

    # -- exchange -------------------------------------------------------------------------

    def _exchange(
        self,
        ftype: FrameType,
        body: bytes,
        *,
        ack_key: bytes | None = None,
        background: bool = False,
        decision_id: int | None = None,
    ) -> Delivery:
        """Sends one command and waits for its ACK (retransmitting), under the I/O lock."""
        if background:
            if not self._io_lock.acquire(blocking=False):
                raise _Aborted
        else:
            with self._urgent_lock:
                self._urgent += 1
            try:
                self._io_lock.acquire()
            finally:
                with self._urgent_lock:
                    self._urgent -= 1
        try:
            if self._closed.is_set() and background:
                raise _Aborted
            return self._exchange_locked(ftype, body, ack_key or self.key, background,
                                         decision_id)
        finally:
            self._io_lock.release()

    def _exchange_locked(
        self,
        ftype: FrameType,
        body: bytes,
        ack_key: bytes,
        background: bool,
        decision_id: int | None,
    ) -> Delivery:
        name = ftype.name
        logged = not background and ftype != FrameType.PING
        start = self.clock()
        deadline = start + self.give_up_after
        seq = self._next_seq()
        wire = frame_packet(build_packet(ftype, seq, body, self.key))
        self._decoder.key = ack_key
        attempts = 0
        resynced = False
        next_tx = start
        last_tx = start
        wrong_key = unpaired = False
        fields: dict[str, Any] = {"type": name}
        if decision_id is not None:
            fields["decision_id"] = decision_id
        if logged:
            self.log.write("send", seq=seq, body=body.hex() if ftype != FrameType.PAIR else None,
                           **fields)

        def done(ok: bool, status: int | None, ack: AckBody | None, band_seq: int | None,
                 alarm: str | None) -> Delivery:
            now = self.clock()
            self._recent.append((ok, attempts))
            self._last_exchange = now
            return Delivery(name, seq, ok, status, attempts, now - start if ok else None,
                            ack.band_high_water if ack else None, band_seq, resynced, alarm,
                            decision_id)

        while True:
            now = self.clock()
            if now >= deadline:
                break
            if now >= next_tx:
                if self._write(wire):
                    attempts += 1
                    last_tx = now
                    if attempts > 1 and logged:
                        self.log.write("retry", seq=seq, attempt=attempts, **fields)
                next_tx = max(next_tx + self.retransmit_interval, now)
            if background:
                with self._urgent_lock:
                    if self._urgent or self._closed.is_set():
                        raise _Aborted
            wait = min(next_tx, deadline) - now
            for result in self._read(min(wait, 0.02) if background else wait):
                verdict = self._judge(result, seq, ftype, logged, fields)
                if verdict == "wrong_key":
                    wrong_key = True
                elif verdict == "unpaired":
                    unpaired = True
                if not isinstance(verdict, tuple):
                    continue
                ack, band_seq = verdict
                self._last_ack = self.clock()
                if ack.status == AckStatus.OK:
                    if attempts == 1:  # Karn: only an unambiguous ACK times the round trip
                        self.rtt_s = self._last_ack - last_tx
                    delivery = done(True, ack.status, ack, band_seq, None)
                    if logged:
                        self.log.write("ack", seq=seq, status=int(ack.status), band_seq=band_seq,
                                       band_high_water=ack.band_high_water,
                                       attempts=attempts,
                                       latency_ms=round(delivery.latency_s * 1000, 3), **fields)
                    self._update_state()
                    return delivery
                if ack.status == AckStatus.REPLAY and not resynced:
                    # The band has seen higher seqs (another host, or host state lost):
                    # jump past its mark and resend the same command once.
                    old = seq
                    self._host_seq = max(self._host_seq, ack.band_high_water)
                    seq = self._next_seq()
                    wire = frame_packet(build_packet(ftype, seq, body, self.key))
                    resynced = True
                    next_tx = self.clock()
                    self.log.write("resync", old_seq=old, new_seq=seq,
                                   band_high_water=ack.band_high_water, **fields)
                    break
                reason = _REFUSALS.get(ack.status, f"band refused it with status {ack.status}")
                return self._alarm(done(False, ack.status, ack, band_seq, reason), reason,
                                   BandRefusedError, logged, fields)
        self._update_state()
        if unpaired:
            reason, cls = "band is not paired (it answers with the all-zero key)", \
                BandNotPairedError
        elif wrong_key and ftype == FrameType.PAIR:
            reason, cls = ("band answers with a key this host does not hold: is it in pairing "
                           "mode (button held at power-up)?"), WrongKeyError
        elif wrong_key:
            reason, cls = "band answers but its ACKs do not verify: wrong key?", WrongKeyError
        else:
            reason = f"no ACK within {self.give_up_after:g} s ({attempts} attempts)"
            if self._port is None:
                reason += f"; port {self.url} unavailable"
            cls = DeliveryAlarm
        delivery = done(False, None, None, None, reason)
        if background:
            return delivery
        return self._alarm(delivery, reason, cls, logged, fields)

    def _judge(
        self,
        result: Packet | ProtocolError,
        seq: int,
        ftype: FrameType,
        logged: bool,
        fields: dict[str, Any],
    ) -> tuple[AckBody, int] | str | None:
        """Classifies one decoded frame: an acceptable ACK, a diagnosis, or noise."""
        if (ftype == FrameType.PAIR and isinstance(result, TagError) and result.raw
                and result.ftype == FrameType.ACK):
            # A refused PAIR is answered with the band's current key, not the new one: ours,
            # or the all-zero key of a band never paired.
            for key in (self.key, ZERO_KEY):
                try:
                    result = parse_packet(result.raw, key)
                    break
                except ProtocolError:
                    pass
        if isinstance(result, TagError) and result.ftype == FrameType.ACK and result.raw:
            try:
                pkt = parse_packet(result.raw, ZERO_KEY)
                zero = AckBody.unpack(pkt.body)
            except ProtocolError:
                zero = None
            if logged:
                self.log.write("ignored", reason="ACK tag does not verify", seq=seq, **fields)
            if zero is not None and zero.status == AckStatus.BAD_TAG and zero.acked_seq == seq:
                return "unpaired"
            return "wrong_key"
        if not isinstance(result, Packet) or result.ftype != FrameType.ACK:
            return None
        ack = AckBody.unpack(result.body)
        fresh = result.seq > self.band_seq or ftype == FrameType.PAIR
        if ack.acked_seq != seq or not fresh:
            if fresh:
                self._set_band_seq(result.seq)  # authentic: raises the bar for replays
            if logged:
                why = "stale band seq" if not fresh else "acked_seq is not outstanding"
                self.log.write("ignored", reason=why, seq=seq, acked_seq=ack.acked_seq,
                               band_seq=result.seq, **fields)
            return None
        if ftype != FrameType.PAIR:  # a PAIR's ACK starts the new key's count (see pair())
            self._set_band_seq(result.seq)
        self.band_high_water = ack.band_high_water
        return ack, result.seq

    def _alarm(
        self,
        delivery: Delivery,
        reason: str,
        cls: type[DeliveryAlarm],
        logged: bool,
        fields: dict[str, Any],
    ) -> Delivery:
        message = f"{delivery.command} seq {delivery.seq} not delivered: {reason}"
        self.log.write("alarm", seq=delivery.seq, reason=reason, attempts=delivery.attempts,
                       status=delivery.status, **fields)
        logger.error("ALARM: %s", message)
        if self.on_alarm is not None:
            self.on_alarm(delivery)
        if self.raise_on_alarm:
            raise cls(message, delivery)
        return delivery

    def _ping_loop(self) -> None:
        assert self.ping_interval is not None
        while not self._closed.wait(self.ping_interval / 4):
            if self.clock() - self._last_exchange < self.ping_interval:
                self._update_state()
                continue
            try:
                self._exchange(FrameType.PING, b"", background=True)
            except _Aborted:
                continue
            except LinkError as exc:
                logger.warning("ping failed: %s", exc)
            self._update_state()

    # -- commands -------------------------------------------------------------------------

    def goal(self, decision_id: int, crossing_ms: int = 0, margin_mm: int = 0) -> Delivery:
        """Signals a goal: LED and vibration on the band for 3 s.

        Arguments:
            decision_id: the decision being signalled (u32).
            crossing_ms: when the ball crossed, ms on the host's clock (u32).
            margin_mm: how far over the line, mm (i16).

        Returns:
            The :class:`Delivery`; raises :class:`DeliveryAlarm` on failure unless
            ``raise_on_alarm`` is false.
        """
        body = GoalBody(decision_id, crossing_ms, margin_mm).pack()
        return self._exchange(FrameType.GOAL, body, decision_id=decision_id)

    def clear(self, decision_id: int) -> Delivery:
        """Withdraws a decision: LED and motor off."""
        return self._exchange(FrameType.CLEAR, ClearBody(decision_id).pack(),
                              decision_id=decision_id)

    def test(self, pattern: int = 0x07) -> Delivery:
        """Blinks the outputs selected by ``pattern`` (bit0 LED, bit1 motor, bit2 link LED)."""
        return self._exchange(FrameType.TEST, TestBody(pattern).pack())

    def ping(self) -> Delivery:
        """One PING, with retransmission; updates the round-trip time."""
        return self._exchange(FrameType.PING, b"")

    def pair(self, new_key: bytes) -> Delivery:
        """Sends PAIR (the band must have been powered up with its button held).

        On success the link uses ``new_key`` from then on.
        """
        body = PairBody(bytes(new_key)).pack()
        delivery = self._exchange(FrameType.PAIR, body, ack_key=bytes(new_key))
        if delivery.ok:
            self.key = bytes(new_key)
            self._set_band_seq(delivery.band_seq or 0)
            self._decoder.key = self.key
            self._save_state()
        return delivery


_REFUSALS = {
    AckStatus.BAD_TAG: "band rejected the tag",
    AckStatus.REPLAY: "band still reports a replay after resync",
    AckStatus.UNKNOWN_TYPE: "band does not know this frame type",
    AckStatus.MALFORMED: "band reports a malformed frame",
    AckStatus.NOT_PAIRING: "band is not in pairing mode (hold its button at power-up)",
}
