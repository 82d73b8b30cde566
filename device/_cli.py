"""``kickopt band``: pair, test, signal and watch the referee wristband, or simulate one.

The top-level CLI calls :func:`register` with its sub-parsers and hands ``args`` to :func:`run`
when ``args.command == "band"``. Every failure an operator can cause (no port, no or wrong key,
unpaired band, no ACK) ends in one line on stderr and a non-zero exit code.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import secrets
import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path

from device._files import KeyFileError, load_key, write_key
from device._link import (
    BandLink,
    BandNotPairedError,
    BandRefusedError,
    DeliveryAlarm,
    LinkError,
    PortError,
    StateDirBusy,
    WrongKeyError,
    default_state_dir,
)
from device._protocol import ZERO_KEY
from device._pty import Pty

__all__ = ["register", "run", "EXIT_OK", "EXIT_CONFIG", "EXIT_ALARM", "EXIT_REFUSED"]

EXIT_OK = 0
EXIT_CONFIG = 2  # no port, no usable key file, state dir busy
EXIT_ALARM = 3  # nothing acknowledged in time
EXIT_REFUSED = 4  # the band answered but refused: wrong key, unpaired, not in pairing mode

_PROG = "kickopt band"

_U32_MAX = 2**32 - 1


def _ranged(kind, lo, hi, what: str):
    """An argparse type: ``kind`` (int or float) within ``[lo, hi]``, else one line naming
    the range (argparse turns the ValueError's message into ``argument --flag: ...``)."""

    def parse(text: str):
        try:
            value = int(text, 0) if kind is int else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (lo <= value <= hi):  # also false for NaN
            raise argparse.ArgumentTypeError(f"{text} is outside {what}")
        return value

    return parse


# Serial speeds: the slowest standard UART rate to the fastest USB-serial bridges (FTDI, CH340).
_baud = _ranged(int, 50, 4_000_000, "50 to 4000000 baud")


def _sim_baud(text: str) -> int:
    """``--baud`` of the software band: 0 (answer at once) or a serial speed."""
    return 0 if text.strip() == "0" else _ranged(
        int, 50, 4_000_000, "0 (at once) or 50 to 4000000 baud")(text)


_seconds = _ranged(float, 0.001, 3600.0, "0.001 to 3600 s")


def _common(p: argparse.ArgumentParser, *, key: bool = True) -> None:
    p.add_argument("--port", default=os.environ.get("KICKOPT_BAND_PORT"),
                   help="serial port or pyserial URL (env KICKOPT_BAND_PORT)")
    if key:
        p.add_argument("--key", default=os.environ.get("KICKOPT_BAND_KEY"),
                       help="key file from `band pair` (env KICKOPT_BAND_KEY)")
    p.add_argument("--state-dir", type=Path, default=None,
                   help="seq counters and delivery log (default $XDG_STATE_HOME/kickopt)")
    p.add_argument("--baud", type=_baud, default=9600, help="serial speed (default 9600)")
    p.add_argument("--give-up", type=_seconds, default=1.0, metavar="S",
                   help="seconds before a command raises its alarm (default 1)")


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Adds the ``band`` command and its sub-commands to a top-level CLI.

    Returns:
        The ``band`` parser.
    """
    band = subparsers.add_parser("band", help="referee wristband: pair, test, goal, monitor",
                                 description=__doc__.splitlines()[0])
    sub = band.add_subparsers(dest="band_command", metavar="ACTION", required=True)

    p = sub.add_parser("pair", help="generate a key, save it (mode 0600) and send PAIR")
    _common(p, key=False)
    p.add_argument("--key-out", type=Path, required=True, help="where to write the new key")
    p.add_argument("--force", action="store_true", help="overwrite an existing key file")

    p = sub.add_parser("test", help="blink the band's outputs")
    _common(p)
    p.add_argument("--pattern", type=_ranged(int, 0, 7, "0 to 7 (three output bits)"),
                   default=0x07,
                   help="bit0 goal LED, bit1 motor, bit2 link LED (default 7)")

    p = sub.add_parser("goal", help="signal a goal decision")
    _common(p)
    p.add_argument("--id", type=_ranged(int, 0, _U32_MAX, f"0 to {_U32_MAX}"), required=True,
                   dest="decision_id", help="decision number (u32 on the wire)")
    p.add_argument("--crossing-ms", type=_ranged(int, 0, _U32_MAX, f"0 to {_U32_MAX} ms"),
                   default=0, help="video time of the crossing, ms (u32 on the wire)")
    p.add_argument("--margin-mm", type=_ranged(int, -32768, 32767, "-32768 to 32767 mm"),
                   default=0, help="signed margin past the line, mm (i16 on the wire)")

    p = sub.add_parser("clear", help="withdraw a decision")
    _common(p)
    p.add_argument("--id", type=_ranged(int, 0, _U32_MAX, f"0 to {_U32_MAX}"), required=True,
                   dest="decision_id", help="the decision to withdraw")

    p = sub.add_parser("status", help="link state, round-trip time, band high-water mark")
    _common(p)

    p = sub.add_parser("monitor", help="live link state and delivery log")
    _common(p)
    p.add_argument("--duration", type=_ranged(float, 0.001, 1e7, "0.001 to 1e7 s"),
                   default=None, help="stop after S seconds")

    p = sub.add_parser("sim", help="software wristband on a pseudo-terminal (no hardware)")
    p.add_argument("--serve", metavar="URL", default=None,
                   help="serve on this existing serial port / pyserial URL instead of a new "
                        "pseudo-terminal (whose path is the first line printed)")
    p.add_argument("--link", type=Path, default=None,
                   help="also make a symlink to the pty at this path")
    p.add_argument("--pairing", action="store_true", help="start with the pairing button held")
    p.add_argument("--state", type=Path, default=None,
                   help="band EEPROM file (default <state dir>/softband.json)")
    p.add_argument("--state-dir", type=Path, default=None)
    p.add_argument("--baud", type=_sim_baud,
                   default=9600, help="emulated UART speed; 0 answers at once (default 9600)")
    p.add_argument("--quiet", action="store_true", help="do not print pin events")
    band.set_defaults(command="band", run=run)
    return band


def _fail(message: str, code: int) -> int:
    # One line, whatever the user gave: a huge value (a path, a port) cut short.
    message = re.sub(r"\S{121,}", lambda m: m.group(0)[:117] + "...", message)
    sys.stderr.write(f"{_PROG}: error: {message}\n")
    sys.stderr.flush()
    return code


def _key(args: argparse.Namespace) -> bytes:
    if not args.key:
        raise KeyFileError("no key: pass --key FILE (the file `band pair` wrote)")
    return load_key(args.key)


def _open(args: argparse.Namespace, key: bytes, *, ping: bool = False) -> BandLink:
    if not args.port:
        raise PortError("no port: pass --port (a device path or pyserial URL)")
    return BandLink(args.port, key, state_dir=args.state_dir or default_state_dir(),
                    baud=args.baud, give_up_after=args.give_up,
                    ping_interval=1.0 if ping else None)


def _delivered(label: str, d) -> None:  # noqa: ANN001 - a Delivery
    print(f"{label}: delivered seq {d.seq} in {d.latency_s * 1000:.0f} ms "
          f"({d.attempts} attempt{'s' if d.attempts != 1 else ''})")


def _pair(args: argparse.Namespace) -> int:
    if args.key_out.exists() and not args.force:
        return _fail(f"{args.key_out} exists; pass --force to replace it", EXIT_CONFIG)
    key = secrets.token_bytes(32)
    # Saved before sending: if only the ACK is lost the band may hold this key already.
    write_key(args.key_out, key)
    with _open(args, ZERO_KEY) as link:
        d = link.pair(key)
    _delivered("paired", d)
    print(f"key written to {args.key_out} (mode 0600)")
    return EXIT_OK


def _command(args: argparse.Namespace) -> int:
    with _open(args, _key(args)) as link:
        if args.band_command == "goal":
            d = link.goal(args.decision_id, args.crossing_ms, args.margin_mm)
        elif args.band_command == "clear":
            d = link.clear(args.decision_id)
        else:
            d = link.test(args.pattern)
    _delivered(args.band_command, d)
    return EXIT_OK


def _status(args: argparse.Namespace) -> int:
    with _open(args, _key(args)) as link:
        link.ping()
        s = link.status()
    rtt = f"{s.rtt_s * 1000:.1f} ms" if s.rtt_s is not None else "n/a (retransmitted)"
    print(f"link: {s.state.value}")
    print(f"port: {s.port}")
    print(f"round trip: {rtt}")
    print(f"band high-water: {s.band_high_water}")
    print(f"band seq: {s.band_seq}")
    print(f"host seq: {s.host_seq}")
    return EXIT_OK


def _log_tail(path: Path, n: int) -> list[str]:
    try:
        with open(path, encoding="utf-8") as fh:
            return list(deque(fh, maxlen=n))
    except FileNotFoundError:
        return []


def _log_summary(line: str) -> str:
    try:
        r = json.loads(line)
    except ValueError:
        return line.strip()
    extra = " ".join(f"{k}={r[k]}" for k in ("type", "seq", "status", "attempt", "reason",
                                              "state", "latency_ms") if r.get(k) is not None)
    return f"{r.get('ts', '')[11:23]} {r.get('event', '?'):8} {extra}"


def _monitor(args: argparse.Namespace) -> int:
    from rich.console import Console, Group
    from rich.live import Live
    from rich.table import Table
    from rich.text import Text

    colors = {"up": "green", "degraded": "yellow", "down": "red"}
    console = Console()
    end = None if args.duration is None else time.monotonic() + args.duration
    with _open(args, _key(args), ping=True) as link:

        def render() -> Group:
            s = link.status()
            table = Table(title=f"band link {s.port}", show_header=False)
            table.add_row("state", Text(s.state.value, style=f"bold {colors[s.state.value]}"))
            table.add_row("round trip", f"{s.rtt_s * 1000:.1f} ms" if s.rtt_s else "-")
            table.add_row("last ACK", f"{s.last_ack_age_s:.1f} s ago"
                          if s.last_ack_age_s is not None else "never")
            table.add_row("band high-water", str(s.band_high_water))
            table.add_row("host seq", str(s.host_seq))
            tail = [Text(_log_summary(x)) for x in _log_tail(link.log.path, 10)]
            return Group(table, Text("delivery log:", style="bold"), *tail)

        try:
            with Live(render(), console=console, refresh_per_second=4,
                      transient=not console.is_terminal) as live:
                while end is None or time.monotonic() < end:
                    time.sleep(0.25)
                    live.update(render())
        except KeyboardInterrupt:
            pass
        if not console.is_terminal:  # a pipe gets one final snapshot instead of redraws
            console.print(render())
    return EXIT_OK


def _sim(args: argparse.Namespace) -> int:
    from device._softband import SerialAdapter

    state = args.state or (args.state_dir or default_state_dir()) / "softband.json"
    state.parent.mkdir(parents=True, exist_ok=True)
    stop = threading.Event()
    # SIGTERM ends the band like Ctrl-C, so the pty symlink is removed.
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.serve:
        import serial

        try:
            port = serial.serial_for_url(args.serve, baudrate=args.baud or 9600, timeout=0.01)
        except (serial.SerialException, ValueError) as exc:
            raise PortError(f"cannot open port {args.serve}: {exc}") from None
        with port:
            print(args.serve, flush=True)
            _serve(SerialAdapter(port), state, args, stop)
    else:
        with Pty(args.link) as pty:
            print(pty.name, flush=True)  # first line: the path, before any pin event
            _guide(pty.name, args)
            _serve(pty, state, args, stop)
    return EXIT_OK


def _guide(port: str, args: argparse.Namespace) -> None:
    """What to do next, on stderr (stdout is the path, then one JSON pin event per line)."""
    pair = ("" if args.pairing else
            "  (pairing needs the button held at power-up: restart this with --pairing)\n")
    sys.stderr.write(
        f"software wristband on {port}. In another terminal:\n"
        f"  kickopt band pair --port {port} --key-out band.key\n{pair}"
        f"  kickopt band goal --port {port} --key band.key --id 1\n"
        "Each line below is a pin event: {\"t_ms\", \"pin\", \"port\", \"level\"} with pin "
        "goal_led, motor or link_led and level 1 on, 0 off. The link LED blinks (an event "
        "every 250 ms) while no valid frame has arrived for 3 s. Ctrl-C stops.\n")
    sys.stderr.flush()


def _serve(port, state: Path, args: argparse.Namespace, stop: threading.Event) -> None:  # noqa: ANN001
    from device._softband import BandServer, SoftBand, print_event

    band = SoftBand(state, pairing=args.pairing, on_event=None if args.quiet else print_event)
    server = BandServer(band, port, baud=args.baud or None).start()
    try:
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


def run(args: argparse.Namespace) -> int:
    """Runs a ``band`` sub-command.

    Returns:
        The exit code: 0 done, 2 configuration (port, key, state dir), 3 no ACK in time,
        4 the band refused (wrong key, unpaired, not in pairing mode).
    """
    logging.getLogger("kickopt.band").propagate = False  # the one-line error says it all
    handlers = {"pair": _pair, "test": _command, "goal": _command, "clear": _command,
                "status": _status, "monitor": _monitor, "sim": _sim}
    try:
        return handlers[args.band_command](args)
    except (PortError, KeyFileError, StateDirBusy) as exc:
        return _fail(str(exc), EXIT_CONFIG)
    except WrongKeyError:
        return _fail("the band's ACKs do not verify with this key (wrong --key?)",
                     EXIT_REFUSED)
    except BandNotPairedError:
        return _fail("the band is not paired: run `kickopt band pair` with its button held at "
                     "power-up", EXIT_REFUSED)
    except BandRefusedError as exc:
        return _fail(str(exc), EXIT_REFUSED)
    except DeliveryAlarm as exc:
        return _fail(f"ALARM: {exc}", EXIT_ALARM)
    except LinkError as exc:
        return _fail(str(exc), EXIT_ALARM)
    except OSError as exc:
        return _fail(f"{exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), EXIT_CONFIG)
    except ValueError as exc:  # e.g. a decision id that does not fit a u32
        return _fail(str(exc), EXIT_CONFIG)


def main(argv: list[str] | None = None) -> int:
    """Standalone entry (``python -m device._cli band ...``) with the same parser shape as
    the top-level ``kickopt`` CLI."""
    parser = argparse.ArgumentParser(prog="kickopt")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
