"""The judged track's segments against a rendered clip's true contacts.

Judges each clip with ``vision.Judge`` as ``kickopt judge`` does and compares where the
written track's segments start (``Judge.track_rows``) with ``truth.json``'s ``contacts``: a
contact inside the tracked span is found where a segment starts within 2.5 frames of it; a
segment start farther than that from every contact is extra. Decisions are printed too.

Run: ``.venv/bin/python benchmarks/segment_contacts.py CLIP [CLIP ...]`` (clips rendered by
``kickopt render`` or kept by ``bench_judge.py --keep``).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

# bench_judge's judging of a clip, as `kickopt judge` does it (its XLA flags and float64 too).
from bench_judge import judge_clip

WINDOW_FRAMES = 2.5


def judge_segments(clip: Path):
    """Decisions and each track's segments ``(first t, last t)`` of a clip."""
    decisions, _, _, judge = judge_clip(clip)
    segments = [[(track.observations[s.first].t_s, track.observations[s.last].t_s)
                 for s in track.segments] for track in judge.tracker.history]
    return decisions, segments, judge.calibration.cameras[0].fps


def main() -> int:
    total = {"contacts": 0, "found": 0, "extra": 0}
    for clip in map(Path, sys.argv[1:]):
        truth = json.loads((clip / "truth.json").read_text())
        decisions, segments, fps = judge_segments(clip)
        window = WINDOW_FRAMES / fps
        contacts = [c["t"] for c in truth.get("contacts", [])]
        starts = [s[0] for track in segments for s in track[1:]]
        spans = [(track[0][0], track[-1][1]) for track in segments if track]
        seen = [c for c in contacts if any(lo < c < hi for lo, hi in spans)]
        found = [c for c in seen if any(abs(s - c) <= window for s in starts)]
        extra = [s for s in starts if not any(abs(s - c) <= window for c in contacts)]
        total["contacts"] += len(seen)
        total["found"] += len(found)
        total["extra"] += len(extra)
        print(f"{clip.name}: contacts {[round(c, 4) for c in seen]} found {len(found)}, "
              f"missed {[round(c, 4) for c in seen if c not in found]}, "
              f"extra starts {[round(s, 4) for s in extra]}; segments "
              f"{[[(round(a, 4), round(b, 4)) for a, b in track] for track in segments]}")
        for d in decisions:
            r = d.to_json()
            print(f"    {r['event']} margin {r.get('margin_m')} m, x {r.get('x')}, "
                  f"z {r.get('z')}, segment {r.get('segment')}")
    print(f"contacts found {total['found']} / {total['contacts']}, "
          f"extra segment starts {total['extra']} (load average {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
