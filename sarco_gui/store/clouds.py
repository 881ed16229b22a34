"""Write captured clouds: each camera-frame cloud and the merged robot-frame cloud, as PLY."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sarco_gui.core.frames import HandEye
from sarco_gui.core.pointcloud import Capture, merge_to_robot
from sarco_gui.store.ply import write_ply

__all__ = ["cloud_name", "write_clouds"]


def cloud_name(theta_deg: float) -> str:
    return f"theta_{theta_deg:+06.1f}.ply".replace("+", "p").replace("-", "m")


def write_clouds(out_dir: Path, captures: list[Capture], hand_eye: HandEye,
                 extra: dict | None = None) -> dict:
    """Write ``clouds/theta_*.ply`` (camera frame, valid points only, mm), the merged
    robot-frame cloud ``clouds/merged_robot.ply`` and ``clouds/clouds.json`` describing them.
    Returns that description."""
    d = Path(out_dir) / "clouds"
    d.mkdir(parents=True, exist_ok=True)
    entries = []
    for cap in captures:
        p = np.asarray(cap.points_mm)
        p = p[(p[:, 2] > 0) & np.isfinite(p).all(axis=1)]
        name = cloud_name(cap.theta_deg)
        write_ply(d / name, p.astype(np.float32), comments=(
            f"sarco_gui camera-frame cloud, mm, theta_deg={cap.theta_deg:.4f}, "
            f"z_mm={cap.z_mm:.4f}",))
        entries.append({"file": name, "frame": "camera", "theta_deg": cap.theta_deg,
                        "z_mm": cap.z_mm, "n_points": int(len(p))})
    merged = merge_to_robot(captures, hand_eye)
    write_ply(d / "merged_robot.ply", merged.astype(np.float32),
              comments=("sarco_gui merged cloud, robot frame, mm",))
    desc = {"clouds": entries, "merged": {"file": "merged_robot.ply", "frame": "robot",
                                          "n_points": int(len(merged))},
            "hand_eye": {"rotation": [list(r) for r in hand_eye.rotation],
                         "translation_mm": list(hand_eye.translation_mm)}, **(extra or {})}
    (d / "clouds.json").write_text(json.dumps(desc, indent=2))
    return desc
