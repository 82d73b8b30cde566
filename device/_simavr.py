"""The wristband firmware running in simavr, as a Python context manager.

:class:`SimulatedBand` builds the firmware and the harness if needed (``make``), starts
``device/sim/build/band_sim`` on the ELF, and collects its JSON lines: the pty path, every pin
change of PB5 (goal LED), PD3 (motor), PB0 (link LED) and PB1 (benchmark builds only) with the
simulated time, ``rx_end`` (a frame delimiter reached the AVR) and ``tx_start`` (first byte of a
band frame). EEPROM lives in a file, so :meth:`SimulatedBand.power_cycle` keeps it.
"""

from __future__ import annotations

import binascii
import json
import os
import shutil
import struct
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import serial
from cobs import cobs

from device._protocol import AckBody, FrameDecoder, Packet

ROOT = Path(__file__).resolve().parent
FIRMWARE_DIR = ROOT / "firmware"
SIM_DIR = ROOT / "sim"
HARNESS = SIM_DIR / "build" / "band_sim"

PIN_NAMES = {"PB5": "goal_led", "PD3": "motor", "PB0": "link_led", "PB1": "bench"}
TOOLS = ("make", "gcc", "avr-gcc", "avr-objcopy", "avr-size", "pkg-config")


class SimError(RuntimeError):
    """The harness could not be built or started, or it stopped unexpectedly."""


@dataclass(frozen=True)
class Event:
    """One harness line: a pin change (``pin``/``value``) or an event (``kind``)."""

    kind: str  # "pin", "rx_end", "tx_start", "reset", "crash", "exit"
    t_ms: float  # simulated time since power-up of this run
    cycle: int
    pin: str | None = None  # the port pin: "PB5", "PD3", "PB0" (PIN_NAMES gives the role)
    value: int | None = None
    run: int = 0  # which power-up of the band (0, 1, ... after power_cycle)
    extra: tuple[tuple[str, object], ...] = ()  # other fields (exit: "awake", "stack")

    def get(self, key: str, default: object = None) -> object:
        """An extra field of the harness line (e.g. ``stack`` bytes on ``exit``)."""
        return dict(self.extra).get(key, default)


def missing_tools() -> list[str]:
    """Names of the build tools and libraries the simulated band needs that are absent."""
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if shutil.which("pkg-config") and subprocess.run(
        ["pkg-config", "--exists", "simavr", "simavrparts"], capture_output=True
    ).returncode:
        missing.append("libsimavr-dev (pkg-config simavr simavrparts)")
    return missing


def firmware_elf(baud: int = 9600, bench: bool = False) -> Path:
    """Path of the firmware ELF for ``baud`` (and the PB1-instrumented benchmark variant)."""
    sub = "build" if baud == 9600 and not bench else f"build/{baud}{'-bench' if bench else ''}"
    return FIRMWARE_DIR / sub / "band.elf"


def build(baud: int = 9600, bench: bool = False) -> Path:
    """Runs make for the firmware (``baud``) and the harness; returns the ELF path."""
    elf = firmware_elf(baud, bench)
    build_dir = elf.parent.relative_to(FIRMWARE_DIR)
    cmds = [
        ["make", "-s", "-C", str(FIRMWARE_DIR), f"BAUD={baud}", f"BUILD={build_dir}",
         *(["BENCH=1"] if bench else []), "all"],
        ["make", "-s", "-C", str(SIM_DIR)],
    ]
    for cmd in cmds:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            raise SimError(f"{' '.join(cmd[:4])} failed: " + " | ".join(tail))
    return elf


def build_selftest() -> Path:
    """Builds the AVR self-test image (``make selftest``) and the harness; returns the ELF."""
    for cmd in (["make", "-s", "-C", str(FIRMWARE_DIR), "selftest"],
                ["make", "-s", "-C", str(SIM_DIR)]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            raise SimError(f"{' '.join(cmd[:4])} failed: " + " | ".join(tail))
    return FIRMWARE_DIR / "build" / "selftest.elf"


def firmware_size(elf: Path) -> dict[str, int]:
    """Flash (text + data) and static RAM (data + bss) of an ELF, from ``avr-size``."""
    out = subprocess.run(["avr-size", str(elf)], capture_output=True, text=True, check=True)
    text, data, bss = (int(x) for x in out.stdout.splitlines()[1].split()[:3])
    return {"text": text, "data": data, "bss": bss, "flash": text + data, "ram": data + bss}


EEPROM_SIZE = 1024
PAIRED_MAGIC = 0xA5


def write_paired_eeprom(
    path: str | os.PathLike[str], key: bytes, high_water: int | None = None,
    band_seq: int | None = None,
) -> None:
    """Writes an EEPROM image of a band paired with ``key``.

    Layout (firmware main.c): byte 0 = 0xA5 when paired, bytes 1..32 = key, counter records A
    at 0x40 and B at 0x50 (reserved high-water u32 LE, reserved band seq u32 LE, CRC-16 BE).
    Without ``high_water``/``band_seq`` the records stay erased and both counters start at 0;
    with them the band resumes exactly there (its next ACK carries ``band_seq + 1``).
    """
    if len(key) != 32:
        raise ValueError(f"key must be 32 bytes, got {len(key)}")
    image = bytearray(b"\xff" * EEPROM_SIZE)
    image[0] = PAIRED_MAGIC
    image[1:33] = key
    if high_water is not None or band_seq is not None:
        rec = struct.pack("<II", high_water or 0, band_seq or 0)
        rec += binascii.crc_hqx(rec, 0xFFFF).to_bytes(2, "big")
        image[0x40:0x4A] = rec
        image[0x50:0x5A] = rec
    Path(path).write_bytes(bytes(image))


class SimulatedBand:
    """The firmware in simavr behind a pseudo-terminal.

    Arguments:
        button: hold the pairing button (PD2) at power-up.
        eeprom: EEPROM image file (created if missing); a temporary one by default.
        baud: firmware baud rate (each rate is its own build).
        bench: use the PB1-instrumented benchmark build.
        speed: simulated seconds per wall-clock second (1.0: real time, for host links).
        build_first: run make before starting.
        link: keep a symlink here to the current pty, so a host can reopen "the same port"
            after :meth:`power_cycle` (which gives a new pty).
        elf: run this ELF instead of the band firmware (e.g. :func:`build_selftest`).
    """

    def __init__(
        self,
        *,
        button: bool = False,
        eeprom: str | os.PathLike[str] | None = None,
        baud: int = 9600,
        bench: bool = False,
        speed: float = 1.0,
        build_first: bool = True,
        link: str | os.PathLike[str] | None = None,
        elf: str | os.PathLike[str] | None = None,
    ) -> None:
        self.button = button
        self.baud = baud
        self.bench = bench
        self.speed = speed
        self.link = Path(link) if link is not None else None
        self._tmp = None
        if eeprom is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="band-ee-")
            eeprom = Path(self._tmp.name) / "eeprom.bin"
        self.eeprom = Path(eeprom)
        if elf is not None:
            self.elf = Path(elf)
        else:
            self.elf = build(baud, bench) if build_first else firmware_elf(baud, bench)
        self.events: list[Event] = []
        self.port: str = ""
        self.run = -1
        self._proc: subprocess.Popen[str] | None = None
        self._reader: threading.Thread | None = None
        self._cond = threading.Condition()

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> SimulatedBand:
        """Powers the band up (a new harness process); returns self."""
        if self._proc is not None:
            raise SimError("band already running")
        cmd = [str(HARNESS), "--eeprom", str(self.eeprom), "--speed", str(self.speed)]
        if self.button:
            cmd.append("--button")
        cmd.append(str(self.elf))
        self._proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1
        )
        first = self._proc.stdout.readline() if self._proc.stdout else ""
        try:
            self.port = json.loads(first)["pty"]
        except (ValueError, KeyError):
            err = self._proc.stderr.read() if self._proc.stderr else ""
            self._proc.kill()
            self._proc = None
            raise SimError(f"harness did not start: {err.strip()[-300:] or first!r}") from None
        self.run += 1
        if self.link is not None:
            tmp = self.link.with_name(f".{self.link.name}.tmp")
            tmp.unlink(missing_ok=True)
            os.symlink(self.port, tmp)
            os.replace(tmp, self.link)
        self._reader = threading.Thread(target=self._read, args=(self._proc, self.run),
                                        daemon=True)
        self._reader.start()
        return self

    def _read(self, proc: subprocess.Popen[str], run: int) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            try:
                d = json.loads(line)
            except ValueError:
                continue
            if "pin" in d:
                ev = Event("pin", d["t_ms"], d["cyc"], d["port"], d["level"], run)
            else:
                extra = tuple((k, v) for k, v in d.items() if k not in ("ev", "t_ms", "cyc"))
                ev = Event(d.get("ev", "?"), d.get("t_ms", 0.0), d.get("cyc", 0), run=run,
                           extra=extra)
            with self._cond:
                self.events.append(ev)
                self._cond.notify_all()
        if proc.stderr is not None:
            proc.stderr.read()  # drain so the harness never blocks on a full pipe

    def stop(self) -> None:
        """Powers the band down (SIGTERM; the harness saves EEPROM on the way out)."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if self._reader is not None:
            self._reader.join(timeout=5)

    def power_cycle(self, button: bool | None = None) -> None:
        """Stops and restarts the band (EEPROM kept); the pty path changes."""
        self.stop()
        if button is not None:
            self.button = button
        self.start()

    def close(self) -> None:
        """Stops the band and removes a temporary EEPROM file."""
        self.stop()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> SimulatedBand:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def alive(self) -> bool:
        """True while the harness runs."""
        return self._proc is not None and self._proc.poll() is None

    # -- events ---------------------------------------------------------------------------
    def pin_events(self, pin: str, run: int | None = None) -> list[Event]:
        """Pin changes of ``pin`` ("PB5", "PD3", "PB0", "PB1") in ``run`` (default: current)."""
        run = self.run if run is None else run
        with self._cond:
            return [e for e in self.events if e.kind == "pin" and e.pin == pin and e.run == run]

    def kinds(self, kind: str, run: int | None = None) -> list[Event]:
        """Events of one kind ("rx_end", "tx_start", "reset", "crash") in ``run``."""
        run = self.run if run is None else run
        with self._cond:
            return [e for e in self.events if e.kind == kind and e.run == run]

    def wait_for(self, pred, timeout: float = 5.0) -> Event | None:
        """Waits until an event satisfies ``pred``; returns it, or None on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            seen = 0
            while True:
                for e in self.events[seen:]:
                    if pred(e):
                        return e
                seen = len(self.events)
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)


class RawHost:
    """A bare host on the band's pty (no link logic): sends frames, decodes every ACK in a
    reader thread. For tests and benchmarks that want exact bytes on the wire."""

    def __init__(self, port: str, key: bytes, baud: int = 9600) -> None:
        self.ser = serial.Serial(port, baud, timeout=0.02)
        self.decoder = FrameDecoder(key)
        self.acks: list[tuple[Packet, AckBody]] = []
        self.bad = 0
        self._cond = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop:
            try:
                # one byte or whatever is waiting: read(256) would sit out its timeout
                data = self.ser.read(max(1, self.ser.in_waiting))
            except (serial.SerialException, OSError):
                return
            for item in self.decoder.feed(data):
                with self._cond:
                    if isinstance(item, Packet):
                        self.acks.append((item, AckBody.unpack(item.body)))
                    else:
                        self.bad += 1
                    self._cond.notify_all()

    def send(self, wire: bytes) -> None:
        self.ser.write(wire)
        self.ser.flush()

    def wait_acks(self, n: int, timeout: float = 1.5) -> list[tuple[Packet, AckBody]]:
        """Waits for n more ACKs than seen at the last call; returns those."""
        deadline = time.monotonic() + timeout
        with self._cond:
            start = getattr(self, "_seen", 0)
            while len(self.acks) < start + n and time.monotonic() < deadline:
                self._cond.wait(deadline - time.monotonic())
            got = self.acks[start: start + n]
            self._seen = start + len(got)
            return got

    def exchange(self, wire: bytes, timeout: float = 1.5) -> tuple[Packet, AckBody]:
        """Sends one frame and returns the ACK that answers its seq (stale ACKs are skipped)."""
        seq = struct.unpack_from("<I", cobs.decode(wire[:-1]), 2)[0]
        deadline = time.monotonic() + timeout
        self.send(wire)
        while True:
            got = self.wait_acks(1, max(0.0, deadline - time.monotonic()))
            if not got:
                raise AssertionError(f"no ACK for seq {seq}: {wire.hex()}")
            if got[0][1].acked_seq == seq:
                return got[0]

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2)
        self.ser.close()
