"""Depth camera: the Intel RealSense D435i through pyrealsense2.

:class:`RealSenseCamera` runs a real camera (discovery, 1280 × 720 depth stream, the SDK's
spatial and temporal filters, point cloud from the SDK). The simulated twin
(:mod:`sarco_gui.devices.sim.camera`) injects rendered depth frames into the SDK's software device
and then takes the *same* path from a depth frame to a cloud, :func:`depth_frame_to_points`, so the
SDK's own deprojection produces the twin's cloud too.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from sarco_gui.errors import DeviceError
from sarco_gui.vocabulary import DeviceKind

__all__ = ["CloudFrame", "RealSenseCamera", "depth_frame_to_points", "intrinsics_dict"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CloudFrame:
    """One depth capture as a cloud in the camera frame.

    ``points_mm`` is (width · height, 3) float32, row-major over the image; invalid pixels are
    (0, 0, 0) as the SDK gives them.
    """

    points_mm: np.ndarray
    timestamp_s: float
    frame_number: int
    width: int
    height: int
    intrinsics: dict


def intrinsics_dict(intr) -> dict:
    return {"width": intr.width, "height": intr.height, "fx": intr.fx, "fy": intr.fy,
            "ppx": intr.ppx, "ppy": intr.ppy, "model": str(intr.model),
            "coeffs": list(intr.coeffs)}


def depth_frame_to_points(depth_frame, pointcloud) -> np.ndarray:
    """The SDK's deprojection of a depth frame, as (N, 3) float32 millimetres."""
    pts = pointcloud.calculate(depth_frame)
    v = np.asanyarray(pts.get_vertices()).view(np.float32).reshape(-1, 3)
    return v * np.float32(1000.0)


class RealSenseCamera:
    """A connected D435i (or any RealSense depth camera).

    Parameters
    ----------
    serial : str, optional
        Serial number of the camera to use; the first found by default.
    frames_per_capture : int
        Frames streamed per capture so the temporal filter settles; the last is returned.
    """

    kind = DeviceKind.CAMERA
    driver = "RealSense (pyrealsense2)"

    def __init__(self, serial: str | None = None, width: int = 1280, height: int = 720,
                 fps: int = 30, frames_per_capture: int = 5, timeout_ms: int = 2000) -> None:
        self.serial = serial
        self.width, self.height, self.fps = width, height, fps
        self.frames_per_capture = frames_per_capture
        self.timeout_ms = timeout_ms
        self._pipe = None
        self._filters: list = []
        self._pc = None
        self._intr: dict = {}

    @property
    def port(self) -> str:
        return f"USB (serial {self.serial or 'first found'})"

    def open(self) -> None:
        import pyrealsense2 as rs  # noqa: PLC0415 - only when a real camera is asked for

        devices = rs.context().query_devices()
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if not serials:
            raise DeviceError("no RealSense camera is connected (the SDK found none); "
                              "check the USB 3 cable, or use the simulated camera",
                              device=DeviceKind.CAMERA)
        if self.serial and self.serial not in serials:
            raise DeviceError(f"RealSense camera {self.serial} not found (found: "
                              f"{', '.join(serials)})", device=DeviceKind.CAMERA)
        self.serial = self.serial or serials[0]
        cfg = rs.config()
        cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        self._pipe = rs.pipeline()
        try:
            profile = self._pipe.start(cfg)
        except RuntimeError as exc:
            raise DeviceError(f"RealSense camera {self.serial} could not stream "
                              f"{self.width}×{self.height} depth: {exc}",
                              device=DeviceKind.CAMERA) from None
        stream = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        self._intr = intrinsics_dict(stream.get_intrinsics())
        self._filters = [rs.spatial_filter(), rs.temporal_filter()]
        self._pc = rs.pointcloud()

    def capture(self) -> CloudFrame:
        if self._pipe is None:
            raise DeviceError("camera is not open", device=DeviceKind.CAMERA)
        depth = None
        for _ in range(self.frames_per_capture):
            try:
                frames = self._pipe.wait_for_frames(self.timeout_ms)
            except RuntimeError as exc:
                raise DeviceError(f"no depth frame from camera {self.serial} within "
                                  f"{self.timeout_ms} ms ({exc})",
                                  device=DeviceKind.CAMERA) from None
            depth = frames.get_depth_frame()
            for f in self._filters:
                depth = f.process(depth)
        depth = depth.as_depth_frame()
        return CloudFrame(depth_frame_to_points(depth, self._pc), depth.get_timestamp() / 1e3,
                          depth.get_frame_number(), self.width, self.height, self._intr)

    def close(self) -> None:
        if self._pipe is not None:
            try:
                self._pipe.stop()
            except RuntimeError:
                pass
        self._pipe = None
