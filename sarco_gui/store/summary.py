"""``sarco session summary``: what a session folder holds, computed from its files alone.

Works on damaged and interrupted sessions too: whatever is readable is reported, and what is
not is named in ``problems``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sarco_gui.records import State
from sarco_gui.store.catalog import live_state, open_session

__all__ = ["format_summary", "summarize"]


def _span(transitions: list[dict], start: str, end: str) -> float | None:
    t0 = next((t["t_s"] for t in transitions if t["to"] == start), None)
    t1 = next((t["t_s"] for t in transitions if t["to"] == end), None)
    return None if t0 is None or t1 is None else round(t1 - t0, 3)


def summarize(folder: str | Path) -> dict:
    """The summary of ``sarco session summary DIR --json``, from :func:`open_session`'s reading
    of the folder (so the CLI and the review window agree on what a damaged session holds).

    Raises
    ------
    SessionFormatError
        The folder does not exist or holds none of a session's files.
    """
    s = open_session(folder)
    meta, tele, frames = s.meta, s.telemetry, s.frames
    state = live_state(s.folder, str(meta.get("state", "unknown")))
    force = tele["force_n"][tele["state"] == State.SWEEP]
    force = force[np.isfinite(force)]  # a missing column reads as NaN: JSON has no NaN
    t, theta = tele["t_s"][np.isfinite(tele["t_s"])], frames["theta_deg"]
    fit = s.fit or {}
    trans = meta.get("transitions", [])
    clouds = sorted((s.folder / "clouds").glob("theta_*.ply"))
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
        "n_frames": s.n_frames,
        "device_time_s": float(t[-1] - t[0]) if t.size else None,
        "capture_fit_device_time_s": _span(trans, State.CAPTURE, State.PLAN),
        "sweep_device_time_s": _span(trans, State.SWEEP, State.RETRACT),
        "faults": meta.get("faults", []),
        "warnings": len(meta.get("warnings", [])),
        "problems": list(s.problems),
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
