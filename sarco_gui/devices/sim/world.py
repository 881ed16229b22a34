"""The simulated scanner: one clock, one phantom, and the twins of every device, wired together.

The motion firmware's *actual* axis positions drive the force sensor's contact model and the
camera's pose, so following error, a stalled axis or a moving subject show up in the force and
the clouds as they would on the real device. The host talks to the motion and force twins
through the real drivers over a *link*: their pseudo-terminals (``link="pty"``, the faithful
default) or the in-memory link (``link="memory"``: the same bytes and drivers, no tty and no
reader threads; for fast tests). The camera twin goes through pyrealsense2.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sarco_gui.config import SimConfig, UltrasoundConfig
from sarco_gui.core.frames import HandEye
from sarco_gui.core.kinematics import ProbePose, probe_pose
from sarco_gui.devices.force import SensorMount
from sarco_gui.devices.sim import FAULTS
from sarco_gui.devices.sim.camera import DEPTH_MODES, SimulatedRealSense
from sarco_gui.devices.sim.charuco import BoardTarget
from sarco_gui.devices.sim.clock import SimClock
from sarco_gui.devices.sim.force_firmware import DEFAULT_BIAS_N, ForceFirmware
from sarco_gui.devices.sim.ft300_firmware import FT300Firmware
from sarco_gui.devices.sim.memory import MemoryLink
from sarco_gui.devices.sim.motion_firmware import MotionFirmware
from sarco_gui.devices.sim.phantoms import Model, get_model
from sarco_gui.devices.sim.truth import SimTruth, draw_truth
from sarco_gui.devices.sim.ultrasound import ProbeSpec, SimulatedUltrasound
from sarco_gui.errors import ConfigError

__all__ = ["FAULTS", "LINKS", "SimWorld"]

LINKS = ("pty", "memory")
CAMERA_TARGETS = ("charuco-board",)  # calibration targets only the camera sees

@dataclass(frozen=True)
class SimInfo:
    phantom: str
    description: str
    params: dict
    speed: str
    link: str = "pty"


class SimWorld:
    """Everything simulated, started and ready for the drivers.

    Parameters
    ----------
    phantom : str
        Model name (bean-curd, piggy-bank, thigh).
    speed : float or None
        Real-time factor; None runs in lockstep as fast as possible (see :class:`SimClock`).
    hand_eye : HandEye
        The simulated device's true camera mount, instead of the truth's (tests of the
        capture geometry).
    link : str
        How the motion and force twins reach their drivers: ``"pty"`` (pseudo-terminals and
        pyserial) or ``"memory"`` (:mod:`sarco_gui.devices.sim.memory`). ``links`` holds them
        by device kind; each makes its host's transport (``host_transport``).
    step_s : float
        The physics step of the clock (1 ms: the motion servo and the tissue contact are
        integrated at 1 kHz). Up to 2 ms keeps every stream's rate (force 500 Hz).
    camera_mode : str
        The depth camera's mode, a key of :data:`~sarco_gui.devices.sim.camera.DEPTH_MODES`.
    sim : SimConfig
        The device's imperfections (``[sim]``: the ultrasound's clock and latency, ...).
    ultrasound : UltrasoundConfig
        How the host reads the ultrasound stream (``[ultrasound]``).
    force_sensor : str
        Which force/torque sensor the probe carries: ``"sarco"`` (our protocol) or ``"ft300"``
        (a Robotiq FT 300, drawn on the probe as ``force_mount`` says — the host's
        configuration — and turned off that by the truth's mount rotation, as our own is).
    camera : dict
        More keyword arguments of the camera twin (fps, frames per capture, frame timeout,
        ``record_to``: the SDK's recorder on the software device).

    The device's hidden geometry and timing (:mod:`~sarco_gui.devices.sim.truth`, drawn by
    ``sim.calibration_seed``) is ``self.truth``: the motion twin's axes are its encoders, the
    physical axes ``encoder − zero``; the camera sits on the true hand-eye mount; the
    ultrasound's latency is the true one (unless ``[sim.ultrasound] latency_ms`` sets it) and
    its image sits where the true image-to-probe transform puts it.
    """

    def __init__(self, phantom: str = "bean-curd", speed: float | None = 1.0, *,
                 hand_eye: HandEye | None = None, seed: int = 0,
                 ultrasound_fps: float = 30.0, link: str = "pty", step_s: float = 0.001,
                 camera_mode: str = "1280x720", sim: SimConfig | None = None,
                 ultrasound: UltrasoundConfig | None = None, force_sensor: str = "sarco",
                 force_mount: SensorMount | None = None,
                 camera: dict | None = None) -> None:
        if link not in LINKS:
            raise ConfigError(f"devices.sim_link must be one of {', '.join(LINKS)}, "
                              f"got {link!r}")
        if camera_mode not in DEPTH_MODES:
            raise ConfigError(f"devices.sim_camera_mode must be one of "
                              f"{', '.join(DEPTH_MODES)}, got {camera_mode!r}")
        self.model: Model = get_model(phantom)
        self.link = link
        self.sim = sim or SimConfig()
        self.truth: SimTruth = draw_truth(self.sim.calibration_seed)
        cal = self.truth.calibration
        self._zeros = (cal.theta_zero_deg, cal.r_zero_mm, cal.psi_zero_deg)
        self.clock = SimClock(speed, step_s)
        self.motion = MotionFirmware(self.clock, seed=seed)
        self.force = self._force_twin(force_sensor, force_mount, seed + 1)
        if link == "pty":  # a USB-serial adapter's latency and stalls on each line
            # imported here: pseudo-terminals are POSIX's (termios), and the in-memory link
            # must work where there are none (Windows: installer/WINDOWS.md)
            from sarco_gui.devices.sim.pty import PtyServer  # noqa: PLC0415

            self.links = {"motion": PtyServer(self.motion, self.clock, self.sim.serial, seed),
                          "force": PtyServer(self.force, self.clock, self.sim.serial, seed + 1)}
        else:
            self.links = {"motion": MemoryLink(self.motion), "force": MemoryLink(self.force)}
        self.camera = SimulatedRealSense(self.clock, self.model, self.carriage,
                                         hand_eye or cal.hand_eye,
                                         intr=DEPTH_MODES[camera_mode], seed=seed + 2,
                                         **(camera or {}))
        self.ultrasound = SimulatedUltrasound(self.clock, self.model, self.probe_pose,
                                              ProbeSpec(fps=ultrasound_fps), seed=seed + 3,
                                              timing=self._us_timing(), host=ultrasound,
                                              truth=self.true_state,
                                              image_to_probe=cal.image_to_probe)
        self.clock.start()

    def _force_twin(self, sensor: str, mount: SensorMount | None, seed: int) -> ForceFirmware:
        """Our own sensor's firmware, or the FT 300's (the same physics, its bytes), mounted
        and zeroed as the device's truth says: turned by ``force_mount.rotation`` (the FT 300
        on top of its configured adapter), its zero offset the true bias (the nominal twin's
        :data:`DEFAULT_BIAS_N` in the probe frame) warming up by ``force_bias_n_per_k``."""
        fm = self.truth.calibration.force_mount
        turn = np.asarray(fm.rotation)
        physics = {"bias_n_per_k": self.truth.force_bias_n_per_k}
        if sensor == "ft300":
            mount = mount or SensorMount()
            R = turn @ mount.rotation
        elif sensor == "sarco":
            R = turn
        else:
            raise ConfigError(f"devices.force must be sarco or ft300, got {sensor!r}")
        physics["bias_n"] = fm.bias_n if self.truth.seed else R.T @ np.asarray(DEFAULT_BIAS_N)
        if sensor == "ft300":
            return FT300Firmware(self.clock, self.model, self.probe_pose, mount=mount,
                                 true_rotation=turn, seed=seed, **physics)
        return ForceFirmware(self.clock, self.model, self.probe_pose, seed=seed,
                             mount_rotation=turn, **physics)

    def _us_timing(self):
        """``[sim.ultrasound]`` with the device's own image latency unless it sets one."""
        tm = self.sim.ultrasound
        if tm.latency_ms != -1.0:
            return tm
        return dataclasses.replace(tm, latency_ms=self.truth.calibration.latency_ms)

    @property
    def info(self) -> SimInfo:
        s = "max" if self.clock.speed is None else f"{self.clock.speed:g}"
        return SimInfo(self.model.name, self.model.description, dict(self.model.params), s,
                       self.link)

    def physical_axes(self) -> tuple[float, float, float, float]:
        """The axes' physical positions now: θ (°), r (mm), ψ (°), z (mm) — the encoders
        less the device's true zeros."""
        a, (t0, r0, p0) = self.motion.axes, self._zeros
        return (a["theta"].actual - t0, a["r"].actual - r0, a["psi"].actual - p0,
                a["z"].actual)

    def carriage(self) -> tuple[float, float]:
        theta, _, _, z = self.physical_axes()
        return theta, z

    def probe_pose(self) -> ProbePose:
        theta, r, psi, z = self.physical_axes()
        return probe_pose(theta, r, psi, z)

    def true_state(self) -> tuple[float, float, float, float]:
        """The device's true θ (°), ψ (°), r (mm) and radial contact force (N) now: the
        twin's ground truth, which the host never reads."""
        theta, r, psi, z = self.physical_axes()
        pose = probe_pose(theta, r, psi, z)
        nx, ny = self.force.last_normal
        ax, ay = pose.axis
        radial = self.force.last_contact_n * (nx * ax + ny * ay)
        return theta, psi, r, radial

    def truth_dict(self, bias_time_s: float | None = None) -> dict:
        """The hidden truth as ``sim_truth.json`` holds it, with the force sensor as it sits:
        its rotation on the probe (an FT 300's on top of its configured adapter) and its zero
        offset at ``bias_time_s`` (device time; the zero drifts, so a calibration is compared
        with it when it was measured) or at power-on."""
        d = self.truth.as_dict()
        fm = d["parameters"]["force_mount"]
        fm["rotation"] = [list(map(float, row)) for row in self.force.mount_rotation]
        fm["bias_n"] = [float(v) for v in (self.force.bias if bias_time_s is None
                                           else self.force.bias_at(bias_time_s))]
        if bias_time_s is not None:
            d["force_bias_time_s"] = float(bias_time_s)
        return d

    def place(self, name: str) -> None:
        """Put another phantom or calibration target into the arch (what a technician does
        when a procedure asks): every twin sees ``name`` from now on. A camera-only target
        (:data:`CAMERA_TARGETS`: the ChArUco board on its fixture, at the fixture's true pose)
        is seen by the camera's infrared imager alone; placing a phantom takes it away."""
        if name in CAMERA_TARGETS:
            self.camera.target = BoardTarget(self.truth.board_pose.matrix())
            return
        model = get_model(name)
        self.camera.target = None
        self.model = model
        self.camera.model = model
        self.ultrasound.model = model
        self.force.place(model)

    def inject(self, fault: str, **kw) -> None:
        """Make one of :data:`FAULTS` happen now."""
        if fault == "serial-unplug":
            self.motion.unplugged = self.force.unplugged = True
        elif fault == "motion-line-lost":  # the controller's USB adapter alone pulled out
            link = self.links["motion"]
            if self.link == "pty":
                link.vanish()  # the host's port raises, as a vanished /dev/ttyUSBn
            else:
                self.motion.unplugged = True  # the memory link has no port to lose
        elif fault == "serial-garble":
            self.motion.garble_probability = self.force.garble_probability = kw.get("p", 0.01)
        elif fault == "force-spike":
            self.force.spike(kw.get("newtons", 15.0), kw.get("duration_s", 0.02))
        elif fault == "force-dropout":
            self.force.dropout(kw.get("duration_s", 0.5))
        elif fault == "force-saturate":
            self.force.saturate(kw.get("duration_s", 0.05), kw.get("newtons", 400.0))
        elif fault == "force-overtemp":
            if isinstance(self.force, FT300Firmware):
                raise ConfigError("force-overtemp: the FT 300 reports no temperature")
            self.force.overheat()
        elif fault == "axis-stall":
            self.motion.stall(kw.get("axis", "theta"))
        elif fault == "subject-moves":
            dx, dy = kw.get("shift_mm", (3.0, -2.0))
            for twin in (self.force, self.camera, self.ultrasound):
                twin.subject_shift_xy = (dx, dy)
        elif fault == "camera-drop":  # the camera stops sending until a hardware reset
            self.camera.hang(survives_reset=kw.get("survives_reset", False))
        elif fault == "estop":
            self.motion._command("ESTOP", ())
        elif fault == "us-loss":
            self.ultrasound.lost = True
        else:
            raise ConfigError(f"unknown fault {fault!r}: choose one of {', '.join(FAULTS)}")

    def close(self) -> None:
        self.clock.stop()
        self.ultrasound.close()
        self.camera.close()
        self.force.close()
        self.motion.close()
