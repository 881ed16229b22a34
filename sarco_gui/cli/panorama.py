"""``sarco panorama``: a session's sweep compounded into one image of the scan plane.

    sarco panorama SESSION [--out FILE.png] [--pixel MM] [--no-outlines] [--json]
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_parser", "cmd_panorama"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "panorama", help="compound a session's frames into a panorama and outline its layers",
        description="Place every frame of the session's sweep by its pose and the calibration "
        "the session recorded, compound them into one image of the scan plane in robot "
        "coordinates (mm), outline the layers the automatic measurement finds (fat, rectus "
        "femoris, vastus intermedius; a phantom's block) and print their cross-sectional "
        "areas. Writes panorama.png and panorama.json into the session (or --out). "
        "docs/panorama.md has the geometry and the rules.")
    p.add_argument("session", metavar="SESSION", type=Path, help="session folder")
    p.add_argument("--out", type=Path, metavar="FILE.png",
                   help="write the panorama here (its JSON beside it) instead of into the "
                        "session folder")
    p.add_argument("--pixel", type=float, metavar="MM",
                   help="panorama pixel size in mm (default: the finer of the frames' "
                        "spacings)")
    p.add_argument("--no-outlines", action="store_true",
                   help="compound only; do not outline the layers")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_panorama)


def cmd_panorama(args) -> int:
    from sarco_gui.cli.common import _progress_printer  # noqa: PLC0415
    from sarco_gui.store.panorama_file import make_panorama  # noqa: PLC0415

    show = _progress_printer(True)
    info, png = make_panorama(args.session, out=args.out, pixel_mm=args.pixel,
                              outlines=not args.no_outlines, progress=show)
    import sys  # noqa: PLC0415

    if sys.stderr.isatty():
        print(file=sys.stderr)
    m = info.meta
    if args.json:
        print(json.dumps({"session": str(args.session), "file": str(png),
                          "json": str(png.with_suffix(".json")),
                          "pixel_mm": m["pixel_mm"], "origin_mm": m["origin_mm"],
                          "shape": m["shape"], "z_mm": m["z_mm"],
                          "n_frames": m["n_frames"], "n_frames_used": m["n_frames_used"],
                          "frames_left_out": m["frames_left_out"],
                          "calibration": m["calibration"]["source"],
                          "areas_cm2": m.get("areas_cm2")}, indent=2))
        return 0
    rows, cols = m["shape"]
    left = ", ".join(f"{n} {why}" for why, n in m["frames_left_out"].items()) or "none"
    print(f"{png}: {cols} × {rows} px at {m['pixel_mm']:.3f} mm "
          f"({cols * m['pixel_mm']:.0f} × {rows * m['pixel_mm']:.0f} mm of the plane at "
          f"z = {m['z_mm']:.1f} mm)")
    print(f"  frames used: {m['n_frames_used']} of {m['n_frames']}; left out: {left}")
    cal = m["calibration"]
    print(f"  image-to-probe calibration: {cal['source']}"
          + (f" ({cal['note']})" if cal.get("note") else ""))
    if "areas_cm2" in m:
        if m["areas_cm2"]:
            for name, a in m["areas_cm2"].items():
                lo, hi = m["outline_angles_deg"][name]
                print(f"  {name}: {a:.2f} cm² (automatic outline, {lo:.1f}° … {hi:.1f}° about "
                      "the section's centre)")
        else:
            print(f"  no layer outlined automatically (subject: {m.get('subject')})")
    return 0
