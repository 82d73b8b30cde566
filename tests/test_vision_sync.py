"""``vision._video.synchronised``: frames of cameras at different rates and starts grouped into
instants, on synthetic frame times (no video)."""

import math

import numpy as np
import pytest

from vision import Camera
from vision._video import Frame, instant_rate, synchronised


class _Times:
    """A source of frames with given times (``next()`` as the video sources have it)."""

    def __init__(self, k: int, fps: float, t0_s: float, count: int):
        self.camera = Camera(f"cam{k}", (8, 8), np.eye(3), np.zeros(5), np.zeros(3),
                             np.array([0.0, 0.0, 5.0]), fps, t0_s)
        self.k, self.count, self.i = k, count, 0

    def next(self, timeout=None):
        if self.i >= self.count:
            return None
        i, self.i = self.i, self.i + 1
        t = float(self.camera.frame_time_s(i))
        return Frame(self.k, i, t, None, None, None, 0.0)


@pytest.mark.parametrize("rig", [
    ((240.0, 0.0, 240), (200.0, 0.0, 200)),           # 240 and 200: never on the same grid
    ((120.0, 0.0, 60), (240.0, 0.0, 120)),            # the faster second; 120 on its grid
    ((240.0, 0.0, 100), (240.0, 0.25, 100)),          # one starts 60 frames late
    ((50.0, 0.0, 40), (60.0, 0.0123, 40), (25.0, -0.3, 20)),  # earlier, later, three rates
    ((240.0, 0.0, 50), (240.0, 0.5 / 240.0, 50)),     # half a frame off: ties
])
def test_grouping_keeps_every_frame_at_its_own_time(rig):
    sources = [_Times(k, fps, t0, n) for k, (fps, t0, n) in enumerate(rig)]
    rate = instant_rate([s.camera for s in sources])
    ref = max(sources, key=lambda s: s.camera.fps).camera
    groups = list(synchronised(sources))
    seen = {k: [] for k in range(len(rig))}
    slots = []
    for group in groups:
        assert len(group) == len(rig) and any(f is not None for f in group)
        present = [f for f in group if f is not None]
        # The instant: the fastest camera's frame time nearest to the group's frames; every
        # frame is within half an instant of it, and keeps its own camera's frame time.
        slot = round((present[0].t_s - ref.t0_s) * rate)
        for k, f in enumerate(group):
            if f is None:
                continue
            assert f.camera == k
            assert f.t_s == pytest.approx(float(sources[k].camera.frame_time_s(f.index)))
            assert abs(f.t_s - (ref.t0_s + slot / rate)) <= 0.5 / rate + 1e-9
            seen[k].append(f.index)
        slots.append(slot)
    # Every frame of every camera once, in order; the instants in time order.
    for k, (_, _, n) in enumerate(rig):
        assert seen[k] == list(range(n))
    assert all(b > a for a, b in zip(slots, slots[1:], strict=False))
    # No more instants than the fastest camera's grid has slots over the streams' span.
    t_first = min(s.camera.t0_s for s in sources)
    t_last = max(float(s.camera.frame_time_s(s.count - 1)) for s in sources)
    assert len(groups) <= math.floor((t_last - t_first) * rate) + 2


def test_grouping_pairs_frames_taken_together():
    # 240 and 120 from the same start: every 120 frame is in the instant of the 240 frame
    # taken at the same time; 240's other frames are alone.
    sources = [_Times(0, 240.0, 0.0, 48), _Times(1, 120.0, 0.0, 24)]
    groups = list(synchronised(sources))
    assert len(groups) == 48
    for i, (a, b) in enumerate(groups):
        assert a.index == i
        assert (b is not None) == (i % 2 == 0)
        if b is not None:
            assert b.index == i // 2 and b.t_s == pytest.approx(a.t_s, abs=1e-12)
