"""The one documented configuration, with units in every name.

Numbers from the paper (capture angles, set point, step, arcs) and from the hardware (limits,
hand-eye calibration) live here, not as literals scattered through the code. A TOML file can
override any of them::

    [capture]
    angles_deg = [-40, -30, -20, -10, 0, 10, 20, 30]
    band_half_width_mm = 1.0

    [fit]
    n_arcs = 2
    robust = true

    [hand_eye]
    translation_mm = [0, 380, 40]

Unknown sections or keys and values of the wrong type are errors (:class:`ConfigError`) that name
the file, the key and what was expected, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

from sarco_gui.config_devices import (
    D435I_USB2_MODES,
    D435I_USB3_MODES,
    FORCE_SENSORS,
    CameraConfig,
    DevicesConfig,
    SimConfig,
    SimSerialConfig,
    SimUltrasoundConfig,
    UltrasoundConfig,
    _positive,
    parse_mode,
)
from sarco_gui.core.frames import HandEye
from sarco_gui.errors import ConfigError

__all__ = ["D435I_USB2_MODES", "D435I_USB3_MODES", "FORCE_SENSORS", "LIMITS",
           "CalibrationConfig", "CameraConfig",
           "CaptureConfig", "Config", "DevicesConfig", "FitConfig", "Limits", "ScanConfig",
           "SimConfig", "SimSerialConfig", "SimUltrasoundConfig", "UltrasoundConfig", "as_toml",
           "limits", "load_config", "parse_mode", "with_overrides"]


@dataclass(frozen=True)
class Limits:
    """The values a numeric setting may take: ``low ≤ value ≤ high``, or ``low ≤ value < high``
    with ``below_high`` (the force set point must stay under the soft limit)."""

    low: float
    high: float
    unit: str = ""
    below_high: bool = False

    def __contains__(self, value: float) -> bool:
        return self.low <= value and (value < self.high if self.below_high
                                      else value <= self.high)

    @property
    def text(self) -> str:
        """``"0.5 – under 6 N"``, ``"1 – 8"``: the range as the Settings dialog shows it."""
        unit = f" {self.unit}" if self.unit and self.unit != "°" else self.unit
        return f"{self.low:g} – {'under ' if self.below_high else ''}{self.high:g}{unit}"

    def check(self, value: float, key: str) -> None:
        """Raise ConfigError naming ``key`` and the range unless ``value`` is in it."""
        if value in self:
            return
        unit = f" {self.unit}" if self.unit and self.unit != "°" else self.unit
        bound = (f"≥ {self.low:g}{unit}" if value < self.low else
                 f"< {self.high:g}{unit}" if self.below_high else f"≤ {self.high:g}{unit}")
        raise ConfigError(f"{key} must be {bound} (allowed {self.text}), got {value:g}")


# The ranges of the settings the app offers (the Settings dialog shows these and checks them
# with the same objects), per "section.key"; a function of the section for the limits that
# depend on another of its settings.
LIMITS: dict[str, typing.Callable[[typing.Any], Limits]] = {
    # below 0.5 N the contact (0.4 N threshold) cannot be told from the sensor's noise; the set
    # point must stay under the soft limit, where the scan warns and slows down
    "scan.force_setpoint_n": lambda scan: Limits(0.5, scan.force_soft_limit_n, "N",
                                                 below_high=True),
    "scan.theta_step_deg": lambda scan: Limits(0.05, 5.0, "°"),
    "fit.n_arcs": lambda fit: Limits(1, 8),
}


def limits(config: Config, key: str) -> Limits:
    """The allowed range of the setting ``key`` (``"scan.force_setpoint_n"``) in ``config``."""
    section = key.split(".")[0]
    return LIMITS[key](getattr(config, section))


def _check_limits(obj, section: str) -> None:
    for key, make in LIMITS.items():
        if key.startswith(section + "."):
            make(obj).check(getattr(obj, key.split(".")[1]), key)


@dataclass(frozen=True)
class CaptureConfig:
    """The 8-point eye-in-hand capture (paper Figure 2) and the point-cloud pipeline."""

    angles_deg: tuple[float, ...] = (-40.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0)
    band_half_width_mm: float = 1.0  # keep points within this distance of the scan plane z
    depth_min_mm: float = 280.0  # D435i minimum depth at 1280 × 720
    depth_max_mm: float = 1000.0  # anything farther is the room, not the thigh
    max_radius_mm: float = 200.0  # farther from the arch centre is the arch or the bed
    voxel_mm: float = 0.5  # down-sampling of the band before fitting (0 = off)
    outlier_neighbors: int = 20  # statistical outlier removal of flying pixels (0 = off)
    outlier_std_ratio: float = 2.0
    scan_z_mm: float = 150.0  # linear-guide position of the scan plane (mid-thigh)

    def __post_init__(self) -> None:
        if len(self.angles_deg) < 1:
            raise ConfigError("capture.angles_deg: at least one capture angle is needed")
        _positive(self, "band_half_width_mm", "depth_max_mm", "max_radius_mm")
        if not 0 <= self.depth_min_mm < self.depth_max_mm:
            raise ConfigError("capture: need 0 ≤ depth_min_mm < depth_max_mm")
        if self.voxel_mm < 0:
            raise ConfigError("capture.voxel_mm must be ≥ 0")


@dataclass(frozen=True)
class FitConfig:
    """The enhanced piecewise arc fit and the checks on its result before any contact."""

    n_arcs: int = 2
    method: str = "geometric"
    robust: bool = True
    outlier_sigma: float = 3.5
    min_radius_mm: float = 40.0
    max_radius_mm: float = 120.0
    max_rms_mm: float = 3.0
    min_points: int = 200

    def __post_init__(self) -> None:
        _check_limits(self, "fit")
        if self.method not in ("pratt", "geometric", "paper"):
            raise ConfigError(f"fit.method must be pratt, geometric or paper, got {self.method!r}")
        _positive(self, "outlier_sigma", "min_radius_mm", "max_radius_mm", "max_rms_mm")
        if self.min_radius_mm >= self.max_radius_mm:
            raise ConfigError("fit: need min_radius_mm < max_radius_mm")


@dataclass(frozen=True)
class ScanConfig:
    """The sweep, the force control and the safety limits (paper: 2.5 N, 0.5° steps,
    θ −41.5 … 30°)."""

    force_setpoint_n: float = 2.5
    force_soft_limit_n: float = 6.0  # warn and slow down above this
    force_hard_limit_n: float = 10.0  # retract at once and fault above this
    mode: str = "continuous"  # or "stepwise" (the paper's θ → ψ → r sequence)
    theta_start_deg: float = -41.5
    theta_end_deg: float = 30.0
    theta_step_deg: float = 0.5  # stepwise step; continuous mode: the planned path's spacing
    sweep_speed_deg_s: float = 1.25  # continuous mode: 71.5° in about 57 s
    control_period_s: float = 0.01
    watchdog_s: float = 0.1  # the least silence of a serial stream that faults and retracts;
    # each stream's own limit is 3 sample periods + serial_latency_s + serial_stall_s
    serial_latency_s: float = 0.016  # bytes a USB-serial adapter holds back (FTDI's latency
    # timer: 16 ms by default); data older than 3 samples + this: the axes wait in contact
    serial_stall_s: float = 1.0  # the longest delivery stall of a sound serial line: USB-serial
    # adapters 50–100 ms; Linux's tty receive work on a loaded PC: over 0.5 s measured. Safe to
    # wait this long: in contact the axes are held still from 3 samples + serial_latency_s on
    approach_standoff_mm: float = 6.0  # start the approach this far outside the fitted arc
    approach_speed_mm_s: float = 3.0
    contact_threshold_n: float = 0.4
    settle_tolerance_n: float = 0.15  # force within this of the set point ...
    settle_time_s: float = 0.3  # ... for this long counts as settled
    settle_timeout_s: float = 10.0  # at contact: not settled by then is a warning, not a stop
    point_settle_timeout_s: float = 3.0  # the same at each point of a stepwise sweep
    lift_off_mm: float = 10.0  # how far r backs off when pausing
    subject_jump_n: float = 1.5  # a force step this large within 50 ms: the subject moved
    max_path_deviation_mm: float = 6.0  # r needed by the force loop vs the fitted arc
    headless_pause_aborts: bool = True  # no operator to resume: a pause ends the run
    window_timeout_s: float = 3.0  # the app's window silent this long in contact → pause
    ultrasound_watchdog_s: float = 0.35  # no frame for this long in contact → fault (the
    # twin streams at 10 fps: three and a half frame periods)
    max_frame_gap_deg: float = 1.0  # the sweep needs a frame at least every this much θ (twice
    # the paper's 0.5° step); no frame, or a wider gap, is a fault, never "done"
    retract_r_mm: float = 180.0  # r of a retracted probe (the r axis's home, clear of any thigh)
    lift_off_confirm_s: float = 3.0  # motion line lost: watch the force sensor this long for
    # the controller's own host-lost retract (0.5 s after the last set-point) to leave the skin
    force_calibration_tilts_deg: tuple[float, ...] = (-20.0, 0.0, 20.0)  # ψ of the in-air
    # gravity calibration (paper: none; three tilts determine bias and probe weight)

    def __post_init__(self) -> None:
        if self.mode not in ("continuous", "stepwise"):
            raise ConfigError(f"scan.mode must be continuous or stepwise, got {self.mode!r}")
        _positive(self, "force_soft_limit_n", "force_hard_limit_n", "sweep_speed_deg_s",
                  "control_period_s", "watchdog_s", "serial_latency_s", "serial_stall_s",
                  "window_timeout_s", "ultrasound_watchdog_s", "retract_r_mm", "max_frame_gap_deg",
                  "lift_off_confirm_s", "settle_timeout_s", "point_settle_timeout_s")
        if len(set(self.force_calibration_tilts_deg)) < 2:
            raise ConfigError("scan.force_calibration_tilts_deg: at least two different tilts "
                              "are needed to tell the probe's weight from the sensor's bias")
        if not self.force_soft_limit_n < self.force_hard_limit_n:
            raise ConfigError("scan: need force_soft_limit_n < force_hard_limit_n")
        _check_limits(self, "scan")  # the set point under the soft limit among them
        if self.theta_start_deg >= self.theta_end_deg:
            raise ConfigError("scan: need theta_start_deg < theta_end_deg")


@dataclass(frozen=True)
class CalibrationConfig:
    """Where the device's calibration is (``sarco calibrate``) and how a scan treats it.

    ``file`` empty: ``calibration.toml`` beside the settings; ``"nominal"``: no calibration at
    all, the drawings' geometry (to see what calibration changes). On the real device a scan
    refuses to start without one (``required``); one older than ``max_age_days`` or made with
    other devices is a warning at the start of the scan. The daily check (``sarco calibrate
    check``) scans the reference cylinder (``reference_radius_mm``, coaxial with the arch) and
    passes when its fitted radius, centre and RMS are within the ``check_*`` tolerances.
    """

    file: str = ""
    max_age_days: float = 30.0
    required: bool = True
    # the daily check: the reference cylinder's radius (its drawing) and the tolerances
    reference_radius_mm: float = 50.0
    check_radius_tolerance_mm: float = 0.3
    check_centre_tolerance_mm: float = 0.5
    check_rms_tolerance_mm: float = 1.0

    def __post_init__(self) -> None:
        if not 0 < self.max_age_days <= 3650:
            raise ConfigError(f"calibration.max_age_days must be within 0 … 3650 days, got "
                              f"{self.max_age_days:g}")


@dataclass(frozen=True)
class Config:
    """Everything configurable, grouped by section."""

    capture: CaptureConfig = field(default_factory=CaptureConfig)
    fit: FitConfig = field(default_factory=FitConfig)
    hand_eye: HandEye = field(default_factory=HandEye)
    devices: DevicesConfig = field(default_factory=DevicesConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    ultrasound: UltrasoundConfig = field(default_factory=UltrasoundConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)

    def __post_init__(self) -> None:
        kind, _, serial = self.devices.camera.partition(":")
        if kind == "realsense" and serial and self.camera.serial and serial != self.camera.serial:
            raise ConfigError(f"devices.camera names camera {serial} but camera.serial is "
                              f"{self.camera.serial}: give the serial in one place")


def _coerce(value, typ, where: str):
    """Check a TOML value against a dataclass field type (float, int, bool, str, tuples)."""
    origin = typing.get_origin(typ)
    if origin is tuple:
        args = typing.get_args(typ)
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in pairs)
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected a whole number, got {value!r}")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected text, got {value!r}")
        return value
    raise ConfigError(f"{where}: unsupported setting type")  # pragma: no cover


def _build(cls, table: dict, where: str):
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown setting {unknown[0]!r} "
                          f"(known: {', '.join(sorted(names))})")
    kwargs = {}
    for name, value in table.items():
        typ = hints[name]
        if dataclasses.is_dataclass(typ):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}.{name}: expected a [section]")
            kwargs[name] = _build(typ, value, f"{where}.{name}")
        else:
            kwargs[name] = _coerce(value, typ, f"{where}.{name}")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def load_config(path: str | os.PathLike | None = None, base: Config | None = None) -> Config:
    """``base`` (default: the built-in defaults), overridden by a TOML file when one is given.

    Raises
    ------
    ConfigError
        Unreadable file, TOML syntax error, unknown key, wrong type or value out of range; the
        message starts with the file name.
    """
    if path is None:
        return base or Config()
    p = Path(path)
    try:
        table = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{p}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    if base is not None:
        return with_overrides(base, table, str(p))
    return _build(Config, table, str(p))


def with_overrides(config: Config, table: dict, where: str) -> Config:
    """``config`` with the sections and keys of ``table`` (TOML-like values) replaced, checked
    exactly as a configuration file is (same errors, prefixed with ``where``)."""
    sections = {f.name for f in dataclasses.fields(Config)}
    for name, values in table.items():
        if name not in sections:
            raise ConfigError(f"{where}: unknown section [{name}] "
                              f"(known: {', '.join(sorted(sections))})")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}.{name}: expected a [section]")
        current = getattr(config, name)
        merged = _merge(as_toml(current), values)
        config = dataclasses.replace(config, **{name: _build(type(current), merged,
                                                             f"{where}.{name}")})
    return config


def _merge(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s keys replaced; sub-tables (``[sim.ultrasound]``) merged key by
    key, so a file that sets one key of a sub-table keeps the others."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def as_toml(value):
    """A setting's value as TOML would spell it (tuples as lists, sections as tables)."""
    if isinstance(value, tuple):
        return [as_toml(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: as_toml(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value
