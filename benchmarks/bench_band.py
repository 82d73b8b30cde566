"""Wristband firmware in simavr: size, BLAKE2s cost on the AVR, GOAL latencies and round trip.

Runs the real ELF (ATmega328P, 16 MHz) in ``device/sim/build/band_sim`` in real time:

* flash and RAM from ``avr-size``, plus the deepest stack seen (the firmware paints free RAM);
* BLAKE2s cycles per tag from the benchmark build (PB1 high around each tag, simavr cycles);
* simulated time from the GOAL's last byte at the AVR to goal LED on and to the ACK's first
  byte (budget 10 ms);
* wall-clock GOAL->ACK round trip over the pty (host write to verified ACK) at 9600 and 115200.

    .venv/bin/python benchmarks/bench_band.py               # 30 GOALs per baud rate
    .venv/bin/python benchmarks/bench_band.py --n 10 --json out/bench_band.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from device._protocol import encode_frame  # noqa: E402
from device._simavr import (  # noqa: E402
    RawHost,
    SimError,
    SimulatedBand,
    build,
    firmware_size,
    missing_tools,
    write_paired_eeprom,
)

KEY = bytes(range(32))
F_CPU = 16_000_000


def _goal(seq: int) -> bytes:
    return encode_frame(0x01, seq, struct.pack("<IIh", seq, 1000 + seq, 12), KEY)


def _clear(seq: int) -> bytes:
    return encode_frame(0x02, seq, struct.pack("<I", seq), KEY)


def run_baud(baud: int, n: int, bench: bool) -> dict:
    """``n`` GOAL/CLEAR pairs against a freshly paired band; returns the measurements."""
    with tempfile.TemporaryDirectory() as tmp:
        ee = Path(tmp) / "ee.bin"
        write_paired_eeprom(ee, KEY)
        band = SimulatedBand(eeprom=ee, baud=baud, bench=bench, build_first=False)
        with band:
            host = RawHost(band.port, KEY, baud=baud)
            time.sleep(0.2)  # boot-time EEPROM reservation out of the way
            rtts, led, ack, macs, frame_cycles = [], [], [], [], []
            seq, last_on = 0, -1
            for _ in range(n):
                seq += 1
                t0 = time.perf_counter()
                pkt, a = host.exchange(_goal(seq))
                rtts.append(time.perf_counter() - t0)
                assert a.status == 0, a
                on = band.wait_for(lambda e, c=last_on: e.pin == "PB5" and e.value == 1
                                   and e.cycle > c, 1.0)
                last_on = on.cycle if on else last_on
                ends = [e for e in band.kinds("rx_end") if on and e.cycle <= on.cycle]
                if on and ends:
                    rx = ends[-1]
                    tx = next(e for e in band.kinds("tx_start") if e.cycle >= rx.cycle)
                    led.append((on.cycle - rx.cycle) / F_CPU * 1e3)
                    ack.append((tx.cycle - rx.cycle) / F_CPU * 1e3)
                    frame_cycles.append(on.cycle - rx.cycle)
                    if bench:
                        pins = [e for e in band.pin_events("PB1") if e.cycle >= rx.cycle]
                        ups = [e for e in pins if e.value == 1]
                        downs = [e for e in pins if e.value == 0]
                        macs += [d.cycle - u.cycle for u, d in zip(ups[:2], downs[:2],
                                                                   strict=False)]
                seq += 1
                host.exchange(_clear(seq))
                time.sleep(0.05)
            host.close()
        exit_ev = [e for e in band.events if e.kind == "exit"]
        return {
            "baud": baud,
            "n": n,
            "rtt_ms_median": statistics.median(rtts) * 1e3,
            "rtt_ms_max": max(rtts) * 1e3,
            "led_ms_median": statistics.median(led) if led else None,
            "led_ms_max": max(led) if led else None,
            "ack_ms_median": statistics.median(ack) if ack else None,
            "ack_ms_max": max(ack) if ack else None,
            "frame_to_led_cycles_median": statistics.median(frame_cycles) if frame_cycles
            else None,
            "mac_cycles_median": statistics.median(macs) if macs else None,
            "stack_bytes": exit_ev[0].get("stack") if exit_ev else None,
            "awake": exit_ev[0].get("awake") if exit_ev else None,
        }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=30, help="GOALs per baud rate (default 30)")
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args(argv)
    if args.n < 1:
        print("error: --n must be at least 1", file=sys.stderr)
        return 2
    missing = missing_tools()
    if missing:
        print(f"error: missing {', '.join(missing)} (run .ci/install-sysdeps.sh)", file=sys.stderr)
        return 2
    try:
        sizes = firmware_size(build(9600))
        build(115200)
        build(9600, bench=True)
        t0 = time.monotonic()
        runs = [run_baud(9600, args.n, False), run_baud(115200, args.n, False)]
        mac = run_baud(9600, max(5, args.n // 3), True)
    except (SimError, OSError, AssertionError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    stack = max(r["stack_bytes"] or 0 for r in runs + [mac])
    print(f"Wristband firmware in simavr, {args.n} GOALs per baud rate "
          f"({time.monotonic() - t0:.0f} s)")
    print(f"flash {sizes['flash']} B of 8192 (text {sizes['text']}, data {sizes['data']}); "
          f"RAM {sizes['ram']} B static (data + bss) + {stack} B deepest stack = "
          f"{sizes['ram'] + stack} B of 1024 (2048 on the chip)")
    print(f"BLAKE2s: {mac['mac_cycles_median']:.0f} cycles per 16-byte tag "
          f"({mac['mac_cycles_median'] / F_CPU * 1e6:.0f} us at 16 MHz), one compression: "
          f"the key block's state is cached per key")
    print("| baud | GOAL->ACK round trip (wall, median / max) | last byte -> LED on (sim, median"
          " / max) | last byte -> ACK first byte (sim, median / max) |")
    print("|---|---|---|---|")
    for r in runs:
        print(f"| {r['baud']} | {r['rtt_ms_median']:.1f} / {r['rtt_ms_max']:.1f} ms | "
              f"{r['led_ms_median']:.2f} / {r['led_ms_max']:.2f} ms | "
              f"{r['ack_ms_median']:.2f} / {r['ack_ms_max']:.2f} ms |")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"sizes": sizes, "stack": stack, "runs": runs,
                                               "mac": mac}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
