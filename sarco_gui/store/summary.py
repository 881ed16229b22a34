"""``sarco session summary``: what a session folder holds, computed from its files alone.

Works on damaged and interrupted sessions too: whatever is readable is reported, and what is
not is named in ``problems``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from sarco_gui.errors import SessionFormatError

__all__ = ["format_summary", "summarize"]


def _read_csv(path: Path, problems: list[str]) -> list[dict]:
    if not path.exists():
        problems.append(f"{path.name} is missing")
        return []
    rows = []
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        reader = csv.DictReader(f)
        for i, row in enumerate(reader, 2):
            if None in row or any(v is None or v == "" for v in row.values()):
                problems.append(f"{path.name} line {i} is incomplete (the run was cut off?)")
                break
            rows.append(row)
    return rows


def _col(rows: list[dict], name: str) -> np.ndarray:
    try:
        return np.array([float(r[name]) for r in rows])
    except (KeyError, ValueError):
        return np.array([])


def _span(transitions: list[dict], start: str, end: str) -> float | None:
    t0 = next((t["t_s"] for t in transitions if t["to"] == start), None)
    t1 = next((t["t_s"] for t in transitions if t["to"] == end), None)
    return None if t0 is None or t1 is None else round(t1 - t0, 3)


def summarize(folder: str | Path) -> dict:
    """The summary of ``sarco session summary DIR --json``.

    Raises
    ------
    SessionFormatError
        The folder holds neither a session.json nor a telemetry.csv.
    """
    d = Path(folder)
    if not d.is_dir():
        raise SessionFormatError(f"{d}: not a folder")
    problems: list[str] = []
    meta: dict = {}
    if (d / "session.json").exists():
        try:
            meta = json.loads((d / "session.json").read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            problems.append(f"session.json is damaged ({exc})")
    elif not (d / "telemetry.csv").exists():
        raise SessionFormatError(f"{d}: not a session folder (no session.json or telemetry.csv)")
    else:
        problems.append("session.json is missing")
    tele = _read_csv(d / "telemetry.csv", problems)
    frames = _read_csv(d / "frames.csv", problems)
    state = meta.get("state", "unknown")
    if state == "running":
        state, problems = "interrupted", problems + ["the run ended without closing the session"]
    sweep = [r for r in tele if r.get("state") == "Sweep"]
    force = _col(sweep, "force_n")
    t = _col(tele, "t_s")
    theta = _col(frames, "theta_deg")
    fit = meta.get("fit") or {}
    trans = meta.get("transitions", [])
    clouds = sorted((d / "clouds").glob("theta_*.ply")) if (d / "clouds").is_dir() else []
    missing = [r["file"] for r in frames if not (d / r["file"]).exists()]
    if missing:
        problems.append(f"{len(missing)} frame files listed in frames.csv are missing")
    return {
        "state": state,
        "reason": meta.get("reason", ""),
        "session_id": meta.get("session_id"),
        "subject": meta.get("subject"),
        "n_clouds": len(clouds),
        "fit": {"algebraic": fit.get("algebraic"), "arcs": fit.get("arcs", [])},
        "force": {"mean_n": float(force.mean()) if force.size else None,
                  "sd_n": float(force.std()) if force.size else None,
                  "max_n": float(force.max()) if force.size else None},
        "theta_range_deg": [float(theta.min()), float(theta.max())] if theta.size else None,
        "n_frames": len(frames),
        "device_time_s": float(t[-1] - t[0]) if t.size else None,
        "capture_fit_device_time_s": _span(trans, "Capture", "Plan"),
        "sweep_device_time_s": _span(trans, "Sweep", "Retract"),
        "faults": meta.get("faults", []),
        "warnings": len(meta.get("warnings", [])),
        "problems": problems,
    }


def format_summary(folder: Path, s: dict) -> str:
    f = s["force"]
    lines = [f"session {folder}: {s['state'].upper()}" + (f" — {s['reason']}" if s["reason"]
                                                          else "")]
    alg = (s["fit"] or {}).get("algebraic")
    if alg:
        arcs = ", ".join(f"R {a['r']:.2f} mm" for a in s["fit"]["arcs"])
        lines.append(f"  fit: algebraic centre ({alg['cx']:.2f}, {alg['cy']:.2f}) mm, "
                     f"R {alg['r']:.2f} mm; arcs {arcs}")
    lines.append(f"  clouds: {s['n_clouds']}, frames: {s['n_frames']}" +
                 (f" over θ {s['theta_range_deg'][0]:.1f} … {s['theta_range_deg'][1]:.1f}°"
                  if s["theta_range_deg"] else ""))
    if f["mean_n"] is not None:
        lines.append(f"  radial force during the sweep: {f['mean_n']:.2f} ± {f['sd_n']:.2f} N "
                     f"(max {f['max_n']:.2f} N)")
    times = [("capture + fit", s["capture_fit_device_time_s"]),
             ("sweep", s["sweep_device_time_s"]), ("whole run", s["device_time_s"])]
    lines.append("  device time: " + ", ".join(f"{n} {v:.1f} s" for n, v in times
                                               if v is not None))
    for fault in s["faults"]:
        lines.append(f"  FAULT {fault['kind']} at {fault['t_s']:.1f} s: {fault['message']} → "
                     f"{fault['reaction']}")
    if s.get("injected_fault"):
        i = s["injected_fault"]
        at = "never (the run ended first)" if i["injected_at_s"] is None else \
            f"at {i['injected_at_s']:.1f} s"
        lines.append(f"  injected fault: {i['fault']} {at}")
    for p in s["problems"]:
        lines.append(f"  problem: {p}")
    return "\n".join(lines)
