"""Frame sources for the judge: video files (PyAV) and live cameras (OpenCV capture).

Detection works on luma at full resolution and chroma at half resolution, which is what a
YUV 4:2:0 stream already holds: a file's frames are taken from the decoder's planes without
any colour conversion (the conversion to BGR would cost more than the judge's processing).
Every problem a user's file can have ends in :class:`VideoError` with one line naming the
file: missing, not a video, a size or frame rate the calibration does not describe, a
stream that breaks off (reported by the reader as ``truncated``).
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._calibration import Camera, short_path

# The highest device index taken for a live camera (V4L2 numbers /dev/video0-63; OpenCV reads
# 100 and up as a backend's base plus an index, its old API).
MAX_DEVICE_INDEX = 99


class VideoError(ValueError):
    """A video that cannot be judged; the message is one line naming the file."""


@dataclass
class Frame:
    """One decoded frame.

    Attributes:
        camera: index of the camera in the calibration.
        index: frame number (frame ``i`` is taken at ``t0 + i / fps``).
        t_s: its time, s.
        y: ``(H, W)`` uint8 luma.
        u, v: ``(H/2, W/2)`` uint8 chroma.
        arrived_s: ``time.monotonic()`` when it became available (for latency).
    """

    camera: int
    index: int
    t_s: float
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    arrived_s: float
    owner: object = None  # what owns the planes' memory (a decoded frame), kept alive


def _plane(plane, height: int, width: int) -> np.ndarray:
    # A decoder plane may be padded (line size > width): view it without the padding.
    buf = np.frombuffer(plane, np.uint8)
    stride = plane.line_size
    return buf.reshape(-1, stride)[:height, :width]


class FileSource:
    """Frames of a video file or an image sequence, decoded with PyAV in a background thread.

    An image sequence is a folder of numbered images (``frame00000.png``, ...) or a printf
    pattern (``frames/%05d.png``); its frame ``i`` is its ``i``-th number in order.

    Arguments:
        path: the file.
        camera: its calibrated camera (size and rate are checked against it).
        camera_index: the camera's index in the calibration.
        realtime: deliver frames no faster than the camera's rate (a rehearsal of a live
            session: latency is then measured as a live one would be).
        queue_frames: the most decoded frames held (bounded memory).
        epoch_s: with ``realtime``, the frame time at which the rehearsal's clock starts
            (default the camera's ``t0``; give every camera of a rig the earliest ``t0``, so a
            camera that started later delivers its frames later).

    Raises:
        VideoError: the file is missing, not a video, or does not match the camera.
    """

    def __init__(self, path, camera: Camera, camera_index: int, *, realtime: bool = False,
                 queue_frames: int = 16, epoch_s: float | None = None):
        import av

        self.path = Path(path)
        self.camera = camera
        self.camera_index = camera_index
        self.realtime = realtime
        self.epoch_s = camera.t0_s if epoch_s is None else epoch_s
        self.name = str(path)
        try:
            images = image_sequence(self.path)
            if images is None:
                if not self.path.exists():
                    raise VideoError(f"video {short_path(path)}: no such file")
                if not self.path.is_file():
                    raise VideoError(f"video {short_path(path)}: not a regular file")
        except OSError as exc:
            # (A name longer than the file system's limit, a folder that cannot be read.)
            raise VideoError(f"video {short_path(path)}: {exc.strerror or exc}") from None
        try:
            if images is None:
                self.container = av.open(str(self.path), "r")
            else:
                # FFmpeg's image2 demuxer: frame i is the image numbered start + i, at the
                # calibration's rate (an image file states none).
                pattern, start, _ = images
                self.container = av.open(pattern, "r", format="image2", options={
                    "start_number": str(start), "framerate": f"{camera.fps:.12g}"})
        except (av.error.FFmpegError, OSError, ValueError) as exc:
            raise VideoError(f"video {path}: cannot be opened as a video ({_reason(exc)})") \
                from None
        if not self.container.streams.video:
            self.container.close()
            raise VideoError(f"video {path}: has no video stream")
        self.stream = self.container.streams.video[0]
        # One decoding thread per video (each video has its own already): FFmpeg's frame
        # threads (``AUTO``: three a video on two cores) cost a fifth more CPU a frame for
        # the same pixels (its decoders are exact whatever the threading), CPU the judge's
        # threads need (benchmarks/README.md, "One decoding thread a video").
        self.stream.thread_type = "NONE"
        self.stream.thread_count = 1
        ctx = self.stream.codec_context
        width, height = ctx.width, ctx.height
        if width <= 0 or height <= 0:
            # (FFmpeg's probe finds a stream in some files of noise, without a picture size.)
            self.container.close()
            raise VideoError(f"video {path}: cannot be opened as a video (its video stream "
                             f"has no picture size)")
        if (width, height) != camera.image_size:
            self.container.close()
            raise VideoError(f"video {path} is {width}x{height} but calibration camera "
                             f"{camera.name!r} is {camera.width}x{camera.height}")
        rate = self.stream.average_rate or self.stream.guessed_rate
        self.file_fps = float(rate) if rate else None
        self.rate_note: str | None = None
        if self.file_fps and abs(self.file_fps - camera.fps) > 0.01 * camera.fps:
            # The calibration is the contract (frame i at t0 + i / fps); a container's rate
            # is often a muxer's default (25 for frames written from images), so it is
            # reported, not trusted.
            self.rate_note = (f"video {path} says {self.file_fps:g} frames/s; its frames "
                              f"are timed at the calibration's {camera.fps:g} for camera "
                              f"{camera.name} (frame i at t0 + i / fps)")
        self.frames_expected = int(self.stream.frames) if self.stream.frames else None
        if images is not None:
            self.frames_expected = images[2]
        if self.frames_expected is None and self.file_fps:
            # Containers without a frame count (Matroska) still state their duration.
            duration = None
            if self.stream.duration and self.stream.time_base:
                duration = float(self.stream.duration * self.stream.time_base)
            elif self.container.duration:
                duration = self.container.duration / 1e6
            if duration:
                self.frames_expected = int(round(duration * self.file_fps))
        self.error: str | None = None
        self.finished = False
        self.delivered = 0
        self._queue: deque[Frame] = deque()
        self._cond = threading.Condition()
        self._limit = queue_frames
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=f"decode-{camera.name}",
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import av

        start = time.monotonic()
        index = 0
        try:
            for vf in self.container.decode(self.stream):
                if vf.format.name not in ("yuv420p", "yuvj420p"):
                    vf = vf.reformat(format="yuv420p")
                h, w = vf.height, vf.width
                # Views of the decoder's planes, no copies: the frame keeps its buffers alive.
                y = _plane(vf.planes[0], h, w)
                u = _plane(vf.planes[1], (h + 1) // 2, (w + 1) // 2)
                v = _plane(vf.planes[2], (h + 1) // 2, (w + 1) // 2)
                t = float(self.camera.frame_time_s(index))
                if self.realtime:
                    due = start + (t - self.epoch_s)
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                frame = Frame(self.camera_index, index, t, y, u, v, time.monotonic(), vf)
                with self._cond:
                    while len(self._queue) >= self._limit and not self._stop:
                        self._cond.wait(0.1)
                    if self._stop:
                        return
                    self._queue.append(frame)
                    self._cond.notify_all()
                index += 1
        except (av.error.FFmpegError, OSError, ValueError, MemoryError) as exc:
            self.error = f"video {self.name}: decoding failed after {index} frames " \
                         f"({_reason(exc)})"
        finally:
            with self._cond:
                self.finished = True
                if (self.error is None and self.frames_expected
                        and index < 0.98 * self.frames_expected - 1):
                    self.error = (f"video {self.name}: only {index} of the "
                                  f"{self.frames_expected} frames its header announces "
                                  f"could be decoded (truncated?)")
                self._cond.notify_all()

    def next(self, timeout: float | None = None) -> Frame | None:
        """The next frame, or None at the end of the stream (check :attr:`error`)."""
        with self._cond:
            end = None if timeout is None else time.monotonic() + timeout
            while not self._queue and not self.finished:
                remaining = None if end is None else end - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(0.05 if remaining is None else min(remaining, 0.05))
            if not self._queue:
                return None
            frame = self._queue.popleft()
            self._cond.notify_all()
        self.delivered += 1
        return frame

    def close(self) -> None:
        """Stop decoding and close the file."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout=5)
        try:
            self.container.close()
        except Exception:  # noqa: BLE001 - closing a broken container must not raise
            pass


class CameraSource:
    """Frames of a live camera (``cv2.VideoCapture``), with dropped frames reported.

    The capture runs in a thread that always keeps only the newest frames (a judge that falls
    behind drops frames rather than lagging without bound); each frame's index comes from its
    arrival time, so a gap in the indices is a dropped frame or a stall.

    Arguments:
        device: the OpenCV device index.
        camera: its calibrated camera.
        camera_index: the camera's index in the calibration.
        queue_frames: the most frames held.
    """

    def __init__(self, device: int, camera: Camera, camera_index: int, queue_frames: int = 8):
        import cv2

        self.camera = camera
        self.camera_index = camera_index
        self.name = f"camera {device}"
        if not 0 <= device <= MAX_DEVICE_INDEX:
            # (OpenCV takes -1 for "any camera", and crashes on it where there is none.)
            raise VideoError(f"camera {device}: a device index is 0-{MAX_DEVICE_INDEX}")
        # OpenCV warns on stderr for a device it cannot open; the error below says it in one
        # line (the warning would be a second, in OpenCV's words).
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        try:
            self.capture = cv2.VideoCapture(device)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if not self.capture.isOpened():
            raise VideoError(f"camera {device}: cannot be opened (no such device?)")
        self.capture.set(cv2.CAP_PROP_FRAME_WIDTH, camera.width)
        self.capture.set(cv2.CAP_PROP_FRAME_HEIGHT, camera.height)
        self.capture.set(cv2.CAP_PROP_FPS, camera.fps)
        ok, probe = self.capture.read()
        if not ok:
            self.capture.release()
            raise VideoError(f"camera {device}: delivers no frames")
        if probe.shape[1] != camera.width or probe.shape[0] != camera.height:
            self.capture.release()
            raise VideoError(f"camera {device} delivers {probe.shape[1]}x{probe.shape[0]} but "
                             f"calibration camera {camera.name!r} is "
                             f"{camera.width}x{camera.height}")
        self.error: str | None = None
        self.finished = False
        self.dropped = 0
        self.stalls: list[tuple[float, float]] = []
        self._queue: deque[Frame] = deque(maxlen=queue_frames)
        self._cond = threading.Condition()
        self._stop = False
        self._start = time.monotonic()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import cv2

        last_index = -1
        last_arrival = time.monotonic()
        while not self._stop:
            ok, bgr = self.capture.read()
            now = time.monotonic()
            if not ok:
                self.error = f"{self.name}: stopped delivering frames"
                break
            if now - last_arrival > 0.5:
                self.stalls.append((last_arrival - self._start, now - last_arrival))
            last_arrival = now
            index = int(round((now - self._start) * self.camera.fps))
            if index <= last_index:
                index = last_index + 1
            self.dropped += max(index - last_index - 1, 0)
            last_index = index
            yuv = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_I420)
            h, w = bgr.shape[:2]
            y = yuv[:h]
            chroma = yuv[h:].reshape(2, h // 2, w // 2)
            t = float(self.camera.frame_time_s(index))
            frame = Frame(self.camera_index, index, t, y, chroma[0], chroma[1], now)
            with self._cond:
                if len(self._queue) == self._queue.maxlen:
                    self.dropped += 1
                self._queue.append(frame)
                self._cond.notify_all()
        with self._cond:
            self.finished = True
            self._cond.notify_all()

    def next(self, timeout: float | None = None) -> Frame | None:
        """The next frame (None when the camera stopped or the timeout passed)."""
        with self._cond:
            end = None if timeout is None else time.monotonic() + timeout
            while not self._queue and not self.finished:
                remaining = None if end is None else end - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(0.05 if remaining is None else min(remaining, 0.05))
            return self._queue.popleft() if self._queue else None

    def close(self) -> None:
        """Stop the capture."""
        self._stop = True
        self._thread.join(timeout=5)
        self.capture.release()


def instant_rate(cameras) -> float:
    """The rate of the judge's instants: the fastest camera's, frames/s (see
    :func:`synchronised`)."""
    return max(c.fps for c in cameras)


def _slot(frame: Frame, t0_s: float, rate: float) -> int:
    # The nearest instant (floor(x + 1/2), not round(): Python rounds halves to even, which
    # would put two frames of a camera half a frame off the grid into one instant).
    return math.floor((frame.t_s - t0_s) * rate + 0.5)


def synchronised(sources) -> Iterator[list[Frame | None]]:
    """Frames of several sources grouped into instants (one list per instant, a slot per
    source).

    The fastest camera's frame times set the instants (``t0 + i / fps`` of that camera, for
    every integer ``i``: also before it starts and after it ends); every other camera's frame
    joins the instant nearest its own time. A camera no faster than that one has frames at
    least an instant apart, so no two of them share an instant and none is dropped. Each frame
    keeps its own time (:attr:`Frame.t_s`): the tracker and the fits use every camera's
    observation at its own frame time, never the instant's. Instants no camera has a frame in
    are skipped; a source that ends leaves ``None`` in its slot; iteration stops when all end.
    """
    ref = max(range(len(sources)), key=lambda k: sources[k].camera.fps)
    rate, t0 = sources[ref].camera.fps, sources[ref].camera.t0_s
    current: list[Frame | None] = [s.next() for s in sources]
    last = [-math.inf] * len(sources)

    def slot(k: int) -> int | None:
        f = current[k]
        if f is None:
            return None
        # (Strictly after the camera's previous frame's instant, whatever the rounding of
        # times that fall midway between two instants.)
        return int(max(_slot(f, t0, rate), last[k] + 1))

    slots = [slot(k) for k in range(len(sources))]
    while any(s is not None for s in slots):
        now = min(s for s in slots if s is not None)
        group: list[Frame | None] = []
        for k in range(len(sources)):
            if slots[k] == now:
                group.append(current[k])
                last[k] = now
                current[k] = sources[k].next()
                slots[k] = slot(k)
            else:
                group.append(None)
        yield group


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")


def image_sequence(path: Path) -> tuple[str, int, int] | None:
    """The image2 pattern, first number and count of an image sequence (None if not one).

    Arguments:
        path: a folder of numbered images, or a printf pattern such as ``frames/%05d.png``.

    Returns:
        ``(pattern, start, count)``, or None where ``path`` names no folder or pattern.

    Raises:
        VideoError: the folder holds no numbered images, several kinds, or a gap.
    """
    if "%" in path.name and not path.exists():
        match = re.fullmatch(r"(.*)%(0?)(\d*)d(.*)", path.name)
        if match is None or "%" in match.group(1) + match.group(4):
            raise VideoError(f"video {path}: a pattern holds one %d (e.g. frames/%05d.png)")
        if not path.parent.is_dir():
            raise VideoError(f"video {path}: directory {path.parent} does not exist")
        head, zero, width, tail = match.groups()
        numbered = re.compile(re.escape(head) + r"(\d+)" + re.escape(tail))
        spec = f"%{zero}{width}d"
        # Only names the pattern writes (FFmpeg formats each number with it: "%d" is not 00007).
        numbers = sorted(int(m.group(1)) for f in path.parent.iterdir()
                         if (m := numbered.fullmatch(f.name))
                         and spec % int(m.group(1)) == m.group(1))
        if not numbers:
            raise VideoError(f"video {path}: no image matches the pattern")
        return str(path), numbers[0], _count_without_gap(path, numbers)
    if not path.is_dir():
        return None
    found: dict[tuple[str, str, int], list[int]] = {}
    for f in path.iterdir():
        m = re.fullmatch(r"(.*?)(\d+)(\.[A-Za-z]+)", f.name)
        if f.is_file() and m and m.group(3).lower() in IMAGE_SUFFIXES:
            found.setdefault((m.group(1), m.group(3), len(m.group(2))), []).append(
                int(m.group(2)))
    if not found:
        raise VideoError(f"video {path} is a folder with no numbered images in it "
                         f"({', '.join(IMAGE_SUFFIXES)})")
    if len({(head, tail) for head, tail, _ in found}) > 1:
        raise VideoError(f"video {path}: the folder holds more than one sequence of images "
                         f"({', '.join(sorted({h + '#' + t for h, t, _ in found}))})")
    head, tail, width = max(found, key=lambda key: len(found[key]))
    if len(found) > 1:  # numbers of several widths: unpadded (1.png, ..., 10.png)
        pattern, numbers = f"{head}%d{tail}", sorted(n for v in found.values() for n in v)
    else:
        pattern, numbers = f"{head}%0{width}d{tail}", sorted(found[(head, tail, width)])
    target = path / pattern
    return str(target), numbers[0], _count_without_gap(target, numbers)


def _count_without_gap(pattern: Path, numbers: list[int]) -> int:
    gaps = [a for a, b in zip(numbers[:-1], numbers[1:], strict=True) if b != a + 1]
    if gaps:
        raise VideoError(f"video {pattern}: image {gaps[0] + 1} of the sequence is missing "
                         f"(frame i is image start + i: a gap would shift every later frame)")
    return len(numbers)


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:160]
