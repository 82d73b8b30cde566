"""Wristband link under frame loss: delivery rate and GOAL->ACK latency.

The software band (``device.SoftBand``) is served on a pseudo-terminal with its UART emulated at
``--baud`` (each frame takes its 8N1 wire time both ways); a ``device.Relay`` between the host's
``BandLink`` and the band drops frames in both directions with the given probability. Every
GOAL uses the link's defaults: retransmission every 100 ms, alarm after 1 s (the FIFA limit for
the whole chain, crossing to the referee's wrist).

    .venv/bin/python benchmarks/bench_link.py            # 200 GOALs at 0, 10, 30, 50 % loss
    .venv/bin/python benchmarks/bench_link.py --n 50 --json out/bench_link.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from device import BandLink, BandServer, Faults, Pty, Relay, SoftBand  # noqa: E402

KEY = bytes(range(32))
FIFA_LIMIT_S = 1.0


def _pctl(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def run_level(loss: float, n: int, baud: int, seed: int) -> dict:
    """Sends ``n`` GOALs through a relay dropping ``loss`` of frames each way."""
    with tempfile.TemporaryDirectory() as tmp:
        state = Path(tmp) / "eeprom.json"
        state.write_text(json.dumps({"key": KEY.hex(), "high_water_reserved": 0,
                                     "tx_reserved": 0}))
        band = SoftBand(state)
        faults = Faults(drop=loss)
        with Pty() as pty, BandServer(band, pty, baud=baud), \
                Relay(pty.path, to_band=faults, to_host=faults, seed=seed) as relay, \
                BandLink(relay.path, KEY, state_dir=Path(tmp) / "host", baud=baud,
                         ping_interval=None, raise_on_alarm=False) as link:
            deliveries = [link.goal(i) for i in range(n)]
            stats = relay.stats
        acted = [a.body.decision_id for a in band.actions]
    ok = [d for d in deliveries if d.ok]
    lat = [d.latency_s * 1000 for d in ok]
    # stop-and-wait succeeds on an attempt when the frame and its ACK both survive
    p_attempt = (1 - loss) ** 2
    return {
        "loss": loss,
        "n": n,
        "delivered": len(ok),
        "success_rate": len(ok) / n,
        "expected_rate": 1 - (1 - p_attempt) ** 10,
        "median_ms": statistics.median(lat) if lat else None,
        "p95_ms": _pctl(lat, 0.95) if lat else None,
        "max_ms": max(lat) if lat else None,
        "within_fifa": sum(x <= FIFA_LIMIT_S * 1000 for x in lat) / n,
        "mean_attempts": statistics.mean(d.attempts for d in deliveries),
        "acted_twice": len(acted) - len(set(acted)),
        "frames_dropped": {k: v.dropped for k, v in stats.items()},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="GOALs per loss level")
    ap.add_argument("--loss", type=float, nargs="+", default=[0.0, 0.1, 0.3, 0.5])
    ap.add_argument("--baud", type=int, default=9600)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args(argv)

    t0 = time.monotonic()
    rows = [run_level(loss, args.n, args.baud, args.seed) for loss in args.loss]
    print(f"GOAL delivery over a pty, software band at {args.baud} baud, "
          f"{args.n} GOALs per level, retransmit 100 ms, alarm at 1 s "
          f"({time.monotonic() - t0:.0f} s)")
    print("| frame loss (each way) | delivered | expected | median | p95 | max "
          "| mean attempts | acted twice |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        def ms(x):
            return f"{x:.0f} ms" if x is not None else "-"
        print(f"| {r['loss']:.0%} | {r['delivered']}/{r['n']} ({r['success_rate']:.1%}) "
              f"| {r['expected_rate']:.1%} | {ms(r['median_ms'])} | {ms(r['p95_ms'])} "
              f"| {ms(r['max_ms'])} | {r['mean_attempts']:.2f} | {r['acted_twice']} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
