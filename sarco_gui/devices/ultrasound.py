"""Ultrasound image sources: an OpenIGTLink client and an importer of saved frames.

:class:`IgtlUltrasound` receives IMAGE messages (how PLUS server and many research scanners
stream) with pyigtl. pyigtl's client keeps only the newest message per device name, so a reader
thread takes each one as it arrives (pyigtl looks every 10 ms, so streams up to about 100 fps
keep every frame) and queues it. :func:`import_frames` reads frames that vendor software saved,
as a folder of images or a video. The simulated twin is in
:mod:`sarco_gui.devices.sim.ultrasound`; all give :class:`UltrasoundFrame`.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sarco_gui.errors import DeviceError, InputFileError
from sarco_gui.vocabulary import DeviceKind

__all__ = ["FrameQueue", "IgtlUltrasound", "UltrasoundFrame", "import_frames"]

log = logging.getLogger(__name__)
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".wmv", ".mpg", ".mpeg")


@dataclass(frozen=True)
class UltrasoundFrame:
    """One B-mode frame: rows are depth (row 0 at the probe face), columns across the array.

    ``spacing_mm`` is (axial, lateral) millimetres per pixel. ``truth`` (twin only) maps a
    boundary name to its depth in mm below the probe face in every column (NaN where absent).
    """

    image: np.ndarray
    spacing_mm: tuple[float, float]
    timestamp_s: float
    index: int
    truth: dict[str, np.ndarray] | None = field(default=None, repr=False)

    @property
    def depth_mm(self) -> float:
        return self.image.shape[0] * self.spacing_mm[0]

    @property
    def width_mm(self) -> float:
        return self.image.shape[1] * self.spacing_mm[1]


class FrameQueue:
    """Frames waiting for the host, oldest first, bounded (the oldest are dropped, counted)."""

    def __init__(self, now: Callable[[], float], maxlen: int = 512) -> None:
        self.now = now
        self._q: deque[UltrasoundFrame] = deque(maxlen=maxlen)
        self.dropped = 0
        self.last_at: float | None = None

    def push(self, frame: UltrasoundFrame) -> None:
        if len(self._q) == self._q.maxlen:
            self.dropped += 1
        self._q.append(frame)
        self.last_at = self.now()

    def drain(self) -> list[UltrasoundFrame]:
        """Every frame queued since the last call, oldest first."""
        out = []
        while self._q:
            out.append(self._q.popleft())
        return out

    def age_s(self) -> float:
        """Time since the newest frame arrived (inf before the first)."""
        return float("inf") if self.last_at is None else self.now() - self.last_at


class IgtlUltrasound:
    """OpenIGTLink IMAGE client (e.g. PLUS server on port 18944)."""

    kind = DeviceKind.ULTRASOUND
    driver = "OpenIGTLink IMAGE client (pyigtl)"

    def __init__(self, host: str = "127.0.0.1", port: int = 18944, device_name: str = "Image",
                 now: Callable[[], float] = time.monotonic, queue: int = 512,
                 connect_timeout_s: float = 3.0) -> None:
        self.host, self.igtl_port, self.device_name = host, port, device_name
        self.now = now
        self.connect_timeout_s = connect_timeout_s
        self.queue = FrameQueue(now, queue)
        self._client = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._last_ts = None
        self._count = 0

    @property
    def port(self) -> str:
        return f"igtl://{self.host}:{self.igtl_port} ({self.device_name})"

    def open(self) -> None:
        import pyigtl  # noqa: PLC0415

        self._client = pyigtl.OpenIGTLinkClient(self.host, self.igtl_port, start_now=True)
        t_end = time.monotonic() + self.connect_timeout_s
        while not self._client.is_connected():
            if time.monotonic() > t_end:
                self._client.stop()
                raise DeviceError(f"no OpenIGTLink server at {self.host}:{self.igtl_port} "
                                  f"(waited {self.connect_timeout_s:g} s)",
                                  device=DeviceKind.ULTRASOUND)
            time.sleep(0.02)
        self._running = True
        self._thread = threading.Thread(target=self._poll, name="igtl-rx", daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while self._running:
            msg = self._client.wait_for_message(self.device_name, timeout=0.1)
            if msg is None or msg.timestamp == self._last_ts:
                continue
            self._last_ts = msg.timestamp
            try:
                self._queue_message(msg)
            except (ValueError, AttributeError) as exc:
                log.warning("ignoring a malformed IMAGE message: %s", exc)

    def _queue_message(self, msg) -> None:
        img = np.asarray(msg.image)
        img = img.reshape(img.shape[-2:]) if img.ndim == 3 and img.shape[0] == 1 else img
        if img.ndim != 2:
            raise ValueError(f"expected a 2D image, got shape {img.shape}")
        m = np.asarray(msg.ijk_to_world_matrix, dtype=float)
        lateral, axial = (float(np.linalg.norm(m[:3, i])) for i in (0, 1))
        self.queue.push(UltrasoundFrame(_to_uint8(img), (axial or 1.0, lateral or 1.0),
                                        float(msg.timestamp), self._count))
        self._count += 1

    def frames(self) -> list[UltrasoundFrame]:
        """Every frame received since the last call, oldest first."""
        return self.queue.drain()

    def age_s(self) -> float:
        return self.queue.age_s()

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1)
        if self._client is not None:
            self._client.stop()


def _to_uint8(img: np.ndarray) -> np.ndarray:
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    lo, hi = float(np.min(img)), float(np.max(img))
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    return ((img.astype(np.float64) - lo) * scale).astype(np.uint8)


def import_frames(path: str | Path, spacing_mm: tuple[float, float],
                  fps: float = 30.0) -> list[UltrasoundFrame]:
    """Frames saved by vendor software: a folder of images (in file-name order) or a video.

    Saved frames carry no pixel spacing, so the caller gives it (axial, lateral mm/px), as read
    off the scanner's depth setting. Timestamps are index / fps for images, and the video's own
    presentation times for a video.

    Raises
    ------
    InputFileError
        Not a folder or video, no frames in it, or a frame that cannot be read.
    """
    from PIL import Image, UnidentifiedImageError  # noqa: PLC0415

    p = Path(path)
    if not (spacing_mm[0] > 0 and spacing_mm[1] > 0):
        raise InputFileError(f"pixel spacing must be positive, got {spacing_mm}")
    if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
        return _import_video(p, tuple(spacing_mm))
    if not p.is_dir():
        raise InputFileError("expected a folder of images or a video "
                             f"({', '.join(VIDEO_SUFFIXES)})")
    files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputFileError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in the folder")
    out = []
    for i, f in enumerate(files):
        try:
            with Image.open(f) as im:
                arr = np.asarray(im.convert("L"))
        except (UnidentifiedImageError, OSError) as exc:
            raise InputFileError(f"{f.name}: not a readable image ({exc})") from None
        out.append(UltrasoundFrame(arr, tuple(spacing_mm), i / fps, i))
    return out


def _import_video(path: Path, spacing_mm: tuple[float, float]) -> list[UltrasoundFrame]:
    import av  # noqa: PLC0415

    out = []
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise InputFileError("the file has no video stream")
            for i, frame in enumerate(container.decode(video=0)):
                t = float(frame.time) if frame.time is not None else float(i)
                out.append(UltrasoundFrame(frame.to_ndarray(format="gray"), spacing_mm, t, i))
    except av.error.FFmpegError as exc:
        raise InputFileError(f"cannot decode the video ({exc})") from None
    if not out:
        raise InputFileError("the video has no frames")
    return out
