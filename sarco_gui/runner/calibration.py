"""Run calibration procedures into a session folder in this process (``sarco calibrate``,
tests, benchmarks), and write what was accepted into the calibration file.

The run starts from the calibration in force (the configured values with the calibration
file's parameters over them), put into force on the devices before the first step; each
accepted procedure's result is in force for the ones after it. The file is written only at
the end, atomically, and only with accepted results: a rejected procedure, a fault or an abort
leave the previous calibration untouched.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from sarco_gui import records as R
from sarco_gui.config import Config
from sarco_gui.devices.calibrated import configured_calibration, put_in_force
from sarco_gui.devices.factory import DeviceSet
from sarco_gui.engine.calibration_procedures import calibration_procedure
from sarco_gui.engine.engine import ScanEngine
from sarco_gui.engine.stops import Stopped
from sarco_gui.records import FaultKind, Outcome
from sarco_gui.store import calibration_file as cf_mod
from sarco_gui.store.calibration_file import CalibrationFile
from sarco_gui.store.registry import session_closed
from sarco_gui.store.session import SessionWriter

__all__ = ["CalibrationRun", "InForce", "SimOperator", "WindowOperator", "calibration_in_force",
           "run_calibration", "session_dir_for", "SIM_TRUTH_JSON"]

SIM_TRUTH_JSON = "sim_truth.json"


class SimOperator:
    """The twin's technician: places each target at once (``world.place``)."""

    def __init__(self, world) -> None:
        self.world = world
        self.placed: list[str] = []

    def place(self, target: str, instruction: str) -> None:
        try:
            self.world.place(target)
        except Exception as exc:  # noqa: BLE001 - an unknown target: the run stops, says why
            raise Stopped(Outcome.FAULT, FaultKind.CALIBRATION,
                          f"the twin has no {target!r} to place ({exc})") from None
        self.placed.append(target)


class WindowOperator:
    """The technician at the Calibration window, seen from the scan process: each
    :meth:`place` waits until the window says its target is in place (``Command.PLACED`` with
    the prompt's number, handed to :meth:`confirm` by the command listener) — never on a
    click meant for another prompt. Meanwhile ``check`` (the engine's own, bound once the
    engine exists) is called every 50 ms, so Abort and the emergency stop end the wait as they
    end any step, and a pause is refused with the engine's usual warning. On the twin the
    world then places the target (the technician's hands); on the device the technician did.
    """

    POLL_S = 0.05

    def __init__(self, world=None) -> None:
        self.hands = SimOperator(world) if world is not None else None
        self.check = lambda: None  # the engine's check(): raises Stopped on abort / e-stop
        self.prompts = 0  # place() calls so far: the n-th answers the run's n-th PromptRecord
        self._confirmed = 0  # the highest prompt number the window confirmed
        self._cond = threading.Condition()

    def confirm(self, prompt: int) -> None:
        """The window's "Target is in place" for its ``prompt``-th prompt (any thread)."""
        with self._cond:
            self._confirmed = max(self._confirmed, int(prompt))
            self._cond.notify_all()

    def place(self, target: str, instruction: str) -> None:
        self.prompts += 1
        n = self.prompts
        with self._cond:
            while self._confirmed < n:
                self._cond.wait(self.POLL_S)
                self.check()
        if self.hands is not None:
            self.hands.place(target, instruction)


def session_dir_for(file: Path, label: str) -> Path:
    """Where a calibration session goes unless told otherwise: beside the calibration file, in
    ``calibration-sessions/``, named by the time and the procedure (``sarco calibrate`` and
    the Calibration window alike)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path(file).parent / "calibration-sessions" / f"{stamp}-{label}"


@dataclass
class CalibrationRun:
    engine: ScanEngine
    results: list = field(default_factory=list)  # ProcedureResult, accepted ones and the last
    file: CalibrationFile | None = None  # as written (None: nothing written)

    @property
    def accepted(self) -> bool:
        return self.engine.outcome[0] == Outcome.DONE and all(r.accepted for r in self.results)


def device_identity(devs: DeviceSet) -> dict:
    """The devices a calibration was made with (serials where the driver knows them)."""
    out = {}
    for kind, dev in (("motion", devs.motion), ("force", devs.force), ("camera", devs.camera),
                      ("ultrasound", devs.ultrasound)):
        serial = (getattr(dev, "serial_number", None) or getattr(dev, "serial", None)
                  or getattr(dev, "firmware", None) or getattr(dev, "driver", ""))
        out[kind] = str(serial)
    if devs.world is not None:
        out["twin_calibration_seed"] = str(devs.world.truth.seed)
    return out


@dataclass
class InForce:
    """The calibration a scan runs with: the file it came from (None: none), the parameters,
    and what the operator should be told before the scan (old, made for other devices)."""

    file: CalibrationFile | None
    calibration: object  # core.calibration.Calibration
    warnings: list[str] = field(default_factory=list)

    def record(self) -> dict:
        return cf_mod.record(self.file)


NOMINAL_FILE = "nominal"  # [calibration] file: run with no calibration at all
TWIN_CALIBRATIONS = Path(__file__).resolve().parents[2] / "resources" / "twin-calibration"


def twin_calibration_path(seed: int) -> Path:
    """Where the twin's own calibration of the device of ``seed`` is kept (shipped for the
    default seed)."""
    return TWIN_CALIBRATIONS / f"seed-{seed}.toml"


def calibration_in_force(cfg: Config, devs: DeviceSet) -> InForce:
    """Read the configured calibration file and check it against the devices.

    On the real device (its motion controller not the twin) a scan needs one
    (``[calibration] required``): none is a :class:`CalibrationFileError` that says how to make
    it. On the twin, none means the twin's own calibration run for its device
    (:func:`twin_calibration_path`: ``resources/twin-calibration/seed-N.toml``, made by
    ``sarco calibrate all --sim`` and checked by the suite), or the nominal geometry with a
    warning for a seed that has none (seed 0 is the nominal device). A damaged file is always
    an error (never silently the nominal values)."""
    import datetime as dt  # noqa: PLC0415

    base = configured_calibration(cfg)
    real = cfg.devices.motion_port != "sim"
    if cfg.calibration.file == NOMINAL_FILE:  # asked for: the drawings' values, uncalibrated
        if real and cfg.calibration.required:
            raise cf_mod.CalibrationFileError(
                '[calibration] file = "nominal" on the real device: set [calibration] '
                "required = false to scan it uncalibrated")
        return InForce(None, base, ['[calibration] file = "nominal": no calibration applied '
                                    "(the drawings' geometry)"])
    path = Path(cfg.calibration.file) if cfg.calibration.file else cf_mod.default_path()
    if not path.exists():
        if real and cfg.calibration.required:
            raise cf_mod.CalibrationFileError(
                f"{path}: no calibration of this scanner: run `sarco calibrate all --real "
                f"--out {path}` first (or set [calibration] file)")
        if real:
            return InForce(None, base, [f"no calibration ({path}): nominal geometry"])
        world = getattr(devs, "world", None)
        if world is None:  # devices that are neither the twin nor real (tests' fakes)
            return InForce(None, base, [])
        seed = world.truth.seed
        own = twin_calibration_path(seed)
        if seed != 0 and own.exists():
            cf = cf_mod.load(own)
            return InForce(cf, cf.applied_to(base), [])
        return InForce(None, base, [] if seed == 0 else [
            f"the twin's device (calibration seed {seed}) has no calibration: nominal geometry "
            f"(run `sarco calibrate all --sim --out FILE` and set [calibration] file)"])
    cf = cf_mod.load(path)
    warnings = []
    if cf.missing:
        # on the twin, what the file lacks comes from the twin's own calibration run (as a
        # scan without any file would have it); on the device, the drawings' nominal values
        world = getattr(devs, "world", None)
        own = None if real or world is None else twin_calibration_path(world.truth.seed)
        if own is not None and world.truth.seed != 0 and own.exists():
            base = cf_mod.load(own).applied_to(base)
            where = f"the twin's own calibration ({own.name})"
        else:
            where = "nominal values"
        warnings.append(f"calibration {path} lacks {', '.join(cf.missing)} ({where})")
    oldest = cf.oldest()
    if oldest is not None:
        age = (dt.datetime.now(dt.UTC) - oldest).total_seconds() / 86400.0
        if age > cfg.calibration.max_age_days:
            warnings.append(f"calibration {path} is {age:.0f} days old (more than "
                            f"{cfg.calibration.max_age_days:g}): recalibrate")
    now = device_identity(devs)
    skip = set()
    for name, e in cf.entries.items():
        for kind, was in e.devices.items():
            if kind in now and was and now[kind] != was:
                if name == "force_mount" and kind == "force":
                    # another sensor sits differently: its mount would turn every reading
                    # wrongly; the configured mount is the better guess until recalibrated
                    skip.add(name)
                    warnings.append(f"force_mount was calibrated with another force sensor "
                                    f"({was}; now {now[kind]}): not applied, recalibrate "
                                    "(sarco calibrate force)")
                    continue
                warnings.append(f"{name} was calibrated with another {kind} ({was}; now "
                                f"{now[kind]}): recalibrate")
    return InForce(cf, cf.applied_to(base, skip), list(dict.fromkeys(warnings)))


def prepare(cfg: Config, devs: DeviceSet) -> tuple[Config, InForce]:
    """The calibration in force, applied to the devices; the configuration that goes with it."""
    inforce = calibration_in_force(cfg, devs)
    return put_in_force(devs, cfg, inforce.calibration), inforce


def run_calibration(devs: DeviceSet, cfg: Config, out: Path, names, *,
                    start: CalibrationFile | None = None, save_to: Path | None = None,
                    operator=None, progress=None, subscribers=(),
                    ready=None) -> CalibrationRun:
    """Run the procedures ``names`` into the session folder ``out``; with ``save_to``, write
    the accepted results over ``start`` (the calibration file the run began from) there
    (:func:`~sarco_gui.store.calibration_file.merged`: the Calibration window writes the same
    way, later, once the technician has accepted). ``ready(engine)`` is called just before the
    engine runs (the scan process routes the window's commands to it)."""
    base = configured_calibration(cfg)
    cal = start.applied_to(base) if start is not None else base
    cfg = put_in_force(devs, cfg, cal)
    if operator is None and devs.world is not None:
        operator = SimOperator(devs.world)
    ids = device_identity(devs)
    engine = ScanEngine(devs, cfg, procedure=calibration_procedure(names, cfg),
                        technician=operator, calibration=cal,
                        info={"kind": "calibration", "procedures": list(names),
                              "device_identity": ids})
    writer = SessionWriter(Path(out), hand_eye=cfg.hand_eye,
                           device_calibration=cf_mod.record(start))
    engine.subscribe(writer, critical=True)
    made: list[R.CalibrationResult] = []  # what the file gets: the records the window gets
    engine.subscribe(lambda r: made.append(r) if isinstance(r, R.CalibrationResult) else None)
    for s in subscribers:
        engine.subscribe(s)
    if progress is not None:
        engine.subscribe(lambda r: progress(r.stage, r.fraction)
                         if isinstance(r, R.ProgressRecord) else None)
    if devs.world is not None:  # the twin's hidden truth, for tests and reviewers only
        (Path(out) / SIM_TRUTH_JSON).write_text(json.dumps(devs.world.truth_dict(), indent=2))
    if ready is not None:
        ready(engine)
    try:
        engine.run()
    finally:
        writer.close()
        session_closed(out)  # the root's catalog, if it has one, lists the run now
    run = CalibrationRun(engine, list(engine.ctx.data.results))
    bias_at = [r.extra["bias_time_s"] for r in run.results if "bias_time_s" in r.extra]
    if devs.world is not None and bias_at:  # the zero drifts: the truth when it was measured
        (Path(out) / SIM_TRUTH_JSON).write_text(
            json.dumps(devs.world.truth_dict(bias_at[-1]), indent=2))
    if save_to is not None and run.accepted and run.results:
        run.file = cf_mod.save(cf_mod.merged(start, made, ids), save_to)
    return run
