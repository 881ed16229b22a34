"""``sarco session summary``: what a session folder holds, computed from its files alone.

Works on damaged and interrupted sessions too: whatever is readable is reported, and what is
not is named in ``problems``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sarco_gui.records import FRAME_DROPPED, State
from sarco_gui.store.catalog import live_state, open_session

__all__ = ["format_summary", "group_warnings", "summarize"]

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?")


def group_warnings(messages) -> list[tuple[str, int]]:
    """Warnings that differ only in their numbers as one line and a count, in the order they
    first came: ``("frame at t = … s has no pose within 40 ms: not recorded", 17)`` — a number
    the same in all of them is kept, one that varies becomes "…"."""
    groups: dict[tuple[str, ...], list] = {}
    for m in messages:
        text, nums = tuple(_NUMBER.split(m)), _NUMBER.findall(m)
        g = groups.get(text)
        if g is None:
            groups[text] = [1, nums]
        else:
            g[0] += 1
            g[1] = [a if a == b else None for a, b in zip(g[1], nums, strict=True)]
    out = []
    for text, (n, nums) in groups.items():
        parts = [text[0]]
        for num, rest in zip(nums, text[1:], strict=True):
            parts += ["…" if num is None else num, rest]
        out.append(("".join(parts), n))
    return out


def _is_frame_drop(w: dict) -> bool:
    kind = w.get("kind")
    if kind:
        return kind == FRAME_DROPPED
    return "has no pose within" in str(w.get("message", ""))  # written before kinds were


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
    warnings = [w for w in meta.get("warnings", []) if isinstance(w, dict)]
    return {
        "state": state,
        "reason": meta.get("reason", ""),
        "session_id": meta.get("session_id"),
        "subject": meta.get("subject"),
        "n_clouds": len(clouds),
        "fit": {"algebraic": fit.get("algebraic"), "arcs": fit.get("arcs", [])},
        "force": {"mean_n": float(force.mean()) if force.size else None,
                  "sd_n": float(force.std()) if force.size else None,
                  "min_n": float(force.min()) if force.size else None,
                  "max_n": float(force.max()) if force.size else None},
        "theta_range_deg": [float(theta.min()), float(theta.max())] if theta.size else None,
        "n_frames": s.n_frames,
        "n_frames_dropped": sum(map(_is_frame_drop, warnings)),
        "device_time_s": float(t[-1] - t[0]) if t.size else None,
        "capture_fit_device_time_s": _span(trans, State.CAPTURE, State.PLAN),
        "sweep_device_time_s": _span(trans, State.SWEEP, State.RETRACT),
        "faults": meta.get("faults", []),
        "warnings": len(meta.get("warnings", [])),
        "warning_groups": [{"message": m, "count": n} for m, n in
                           group_warnings(str(w.get("message", "")) for w in warnings)],
        "folder": str(s.folder),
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
    dropped = s.get("n_frames_dropped") or 0
    lines.append(f"  clouds: {s['n_clouds']}, frames: {s['n_frames']}" +
                 (f" ({dropped} dropped: no pose)" if dropped else "") +
                 (f" over θ {s['theta_range_deg'][0]:.1f} … {s['theta_range_deg'][1]:.1f}°"
                  if s["theta_range_deg"] else ""))
    if f["mean_n"] is not None:
        lines.append(f"  radial force during the sweep: {f['mean_n']:.2f} ± {f['sd_n']:.2f} N "
                     f"(range {f['min_n']:.2f} – {f['max_n']:.2f} N)")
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
    for g in s.get("warning_groups", []):
        lines.append(f"  warning: {g['count']}× {g['message']}" if g["count"] > 1 else
                     f"  warning: {g['message']}")
    for p in s["problems"]:
        lines.append(f"  problem: {p}")
    return "\n".join(lines)
