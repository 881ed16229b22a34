"""The depth camera's twin: renders the phantom from the camera's pose and feeds the frames
through pyrealsense2's software device, so the SDK's own deprojection makes the cloud.

Noise is shaped like a D435i's: depth error growing with distance (σ = σ₀ + k z²), extra
scatter of a rough surface (the paper's wet tissue), holes where the surface is seen at a grazing
angle, a few random dropouts, and flying pixels along the silhouette, pushed towards the
background.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sarco_gui.core.frames import HandEye, camera_pose
from sarco_gui.devices.camera import CloudFrame, depth_frame_to_points, intrinsics_dict
from sarco_gui.devices.sim.clock import SimClock
from sarco_gui.devices.sim.phantoms import Model
from sarco_gui.errors import DeviceError
from sarco_gui.vocabulary import DeviceKind

__all__ = ["D435I", "DEPTH_MODES", "DepthNoise", "SimulatedRealSense", "render_depth_mm"]


@dataclass(frozen=True)
class Intrinsics:
    width: int = 1280
    height: int = 720
    fx: float = 674.5  # 87° horizontal field of view at 1280 px
    fy: float = 674.5
    ppx: float = 639.5
    ppy: float = 359.5


D435I = Intrinsics()
# The D435i's depth modes with the full field of view: 848 × 480 is the 1280 × 720 image scaled
# by 0.6625 (the focal length with it; 480 rows are 3 more than 720 × 0.6625, so its vertical
# field is 0.6 % wider, as the real camera's intrinsics at 848 × 480 say). The twin's default is
# 1280 × 720, as the real camera's driver; the smaller mode renders and deprojects 2.3× fewer
# pixels (``devices.sim_camera_mode``, for tests that need a cloud, not its density).
DEPTH_MODES = {
    "1280x720": D435I,
    "848x480": Intrinsics(848, 480, 674.5 * 0.6625, 674.5 * 0.6625, 423.5, 239.5),
}


@dataclass(frozen=True)
class DepthNoise:
    """Depth error model (mm). Defaults give ≈ 1 mm RMS at 30 cm, as a D435i at close range."""

    sigma0_mm: float = 0.25
    k_per_mm: float = 8e-6  # σ grows as k z²
    grazing_cos: float = 0.30  # holes where |cos(incidence)| falls below this (soft edge)
    dropout: float = 0.01  # random invalid pixels
    flying_fraction: float = 0.5  # of silhouette pixels
    flying_spread: float = 0.25  # pushed back by up to this fraction of their depth


def _rays(intr: Intrinsics) -> np.ndarray:
    u, v = np.meshgrid(np.arange(intr.width, dtype=np.float32),
                       np.arange(intr.height, dtype=np.float32))
    return np.stack([(u - intr.ppx) / intr.fx, (v - intr.ppy) / intr.fy,
                     np.ones_like(u)], axis=-1).reshape(-1, 3)


def render_depth_mm(model: Model, T_robot_camera: np.ndarray, intr: Intrinsics = D435I,
                    noise: DepthNoise | None = DepthNoise(), rng=None,
                    shift_xy=(0.0, 0.0), z_centre_mm: float = 150.0,
                    rays: np.ndarray | None = None) -> np.ndarray:
    """Depth image (mm along the optical axis, float32, 0 = no data) of the model's surface."""
    rng = np.random.default_rng(0) if rng is None else rng
    d_cam = _rays(intr) if rays is None else rays
    R, o = T_robot_camera[:3, :3], T_robot_camera[:3, 3]
    d = d_cam @ R.T.astype(np.float32)
    ol = model.outline
    s = ol.ray_hit(o[0] - shift_xy[0], o[1] - shift_xy[1], d[:, 0], d[:, 1]).astype(np.float32)
    z = o[2] + s * d[:, 2]
    hit = np.isfinite(s) & (np.abs(z - z_centre_mm) <= model.length_mm / 2)
    depth = np.where(hit, s, 0.0).astype(np.float32)
    if noise is None:
        return depth.reshape(intr.height, intr.width)
    idx = np.flatnonzero(hit)
    px = o[0] + s[idx] * d[idx, 0]
    py = o[1] + s[idx] * d[idx, 1]
    nx, ny = ol.normal(px - shift_xy[0], py - shift_xy[1])
    dn = d[idx]
    cos_inc = np.abs(nx * dn[:, 0] + ny * dn[:, 1]) / np.linalg.norm(dn, axis=1)
    keep = cos_inc > noise.grazing_cos * rng.uniform(0.6, 1.4, idx.size)
    keep &= rng.random(idx.size) >= noise.dropout
    zz = depth[idx]
    sigma = noise.sigma0_mm + noise.k_per_mm * zz * zz
    zz = zz + rng.normal(0.0, 1.0, idx.size).astype(np.float32) * np.hypot(
        sigma, model.surface_roughness_mm).astype(np.float32)
    depth[idx] = np.where(keep, zz, 0.0)
    img = depth.reshape(intr.height, intr.width)
    # flying pixels: on the silhouette (a true hit next to a true miss), mixed with the
    # background behind it; holes from noise do not make flying pixels
    valid = hit.reshape(intr.height, intr.width)
    edge = valid & ~(np.roll(valid, 1, 0) & np.roll(valid, -1, 0) & np.roll(valid, 1, 1)
                     & np.roll(valid, -1, 1)) & (img > 0)
    ey, ex = np.nonzero(edge)
    fly = rng.random(ey.size) < noise.flying_fraction
    img[ey[fly], ex[fly]] *= 1.0 + rng.uniform(0.0, noise.flying_spread, int(fly.sum()))
    return img


class SimulatedRealSense:
    """Simulated D435i on pyrealsense2's software device.

    Parameters
    ----------
    clock : SimClock
        Each capture takes ``frames_per_capture`` frame periods of simulated time.
    model : Model
        What is in the arch.
    carriage : callable
        Returns the carriage's actual (θ in degrees, z in mm) when the frame is taken.
    hand_eye : HandEye
        The *true* camera mount of the simulated device.
    """

    kind = DeviceKind.CAMERA
    driver = "simulated D435i (pyrealsense2 software device)"
    port = "pyrealsense2 software device"

    def __init__(self, clock: SimClock, model: Model, carriage: Callable[[], tuple[float, float]],
                 hand_eye: HandEye | None = None, noise: DepthNoise | None = DepthNoise(),
                 intr: Intrinsics = D435I, fps: int = 30, frames_per_capture: int = 3,
                 depth_unit_m: float = 0.0001, seed: int = 2) -> None:
        self.clock, self.model, self.carriage = clock, model, carriage
        self.hand_eye = hand_eye or HandEye()
        self.noise, self.intr, self.fps = noise, intr, fps
        self.frames_per_capture = frames_per_capture
        self.depth_unit_m = depth_unit_m
        self.rng = np.random.default_rng(seed)
        self.subject_shift_xy = (0.0, 0.0)
        self.drop_next = 0  # fault: frames that never arrive
        self._rays = _rays(intr)
        self._frame_no = 0
        self._keep: list = []  # pixel buffers must outlive their frames (SDK double free)
        self._lock = threading.Lock()
        self._dev = None

    def open(self) -> None:
        import pyrealsense2 as rs  # noqa: PLC0415

        self._rs = rs
        dev = rs.software_device()
        sensor = dev.add_sensor("Depth")
        ri = rs.intrinsics()
        ri.width, ri.height = self.intr.width, self.intr.height
        ri.fx, ri.fy, ri.ppx, ri.ppy = self.intr.fx, self.intr.fy, self.intr.ppx, self.intr.ppy
        ri.model, ri.coeffs = rs.distortion.brown_conrady, [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = rs.stream.depth, 0, 0
        vs.width, vs.height, vs.fps, vs.bpp = self.intr.width, self.intr.height, self.fps, 2
        vs.fmt, vs.intrinsics = rs.format.z16, ri
        self._profile = sensor.add_video_stream(vs).as_video_stream_profile()
        sensor.add_read_only_option(rs.option.depth_units, self.depth_unit_m)
        self._queue = rs.frame_queue(2)
        sensor.open(self._profile)
        sensor.start(self._queue)
        self._dev, self._sensor = dev, sensor
        self._pc = rs.pointcloud()
        self._intr_dict = intrinsics_dict(ri)

    def _inject(self, depth_mm: np.ndarray) -> None:
        rs = self._rs
        units = np.clip(np.round(depth_mm / (self.depth_unit_m * 1000.0)), 0, 65535)
        pixels = np.ascontiguousarray(units.astype(np.uint16))
        f = rs.software_video_frame()
        f.pixels, f.bpp, f.stride = pixels, 2, self.intr.width * 2
        self._frame_no += 1
        f.timestamp = self.clock.now() * 1000.0
        f.domain = rs.timestamp_domain.hardware_clock
        f.frame_number = self._frame_no
        f.profile = self._profile
        f.depth_units = self.depth_unit_m
        self._keep = [pixels, f]
        self._sensor.on_video_frame(f)

    def capture(self) -> CloudFrame:
        if self._dev is None:
            raise DeviceError("camera is not open", device=DeviceKind.CAMERA)
        with self._lock:
            self.clock.sleep(self.frames_per_capture / self.fps)
            theta, z = self.carriage()
            T = camera_pose(theta, self.hand_eye, z)
            depth = render_depth_mm(self.model, T, self.intr, self.noise, self.rng,
                                    self.subject_shift_xy, rays=self._rays)
            if self.drop_next > 0:
                self.drop_next -= 1
            else:
                self._inject(depth)
            try:
                frame = self._queue.wait_for_frame(500)
            except RuntimeError:
                raise DeviceError("no depth frame from the camera within 500 ms "
                                  "(frame dropped)", device=DeviceKind.CAMERA) from None
            df = frame.as_depth_frame()
            pts = depth_frame_to_points(df, self._pc)
            return CloudFrame(pts, df.get_timestamp() / 1e3, df.get_frame_number(),
                              self.intr.width, self.intr.height, self._intr_dict)

    def close(self) -> None:
        if self._dev is not None:
            try:
                self._sensor.stop()
                self._sensor.close()
            except RuntimeError:
                pass
        self._dev = None

