"""PLY point-cloud files, read and written with ``plyfile``.

open3d also reads PLY, but on a truncated or damaged file it prints to stderr from C and hands
back zero-filled points without an error; plyfile raises with the element and row that failed,
which is what a user needs to hear. Lengths are whatever the caller stores (mm in sessions).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import plyfile

from sarco_gui.errors import InputFileError

__all__ = ["read_ply", "write_ply"]


def read_ply(path: str | os.PathLike) -> np.ndarray:
    """The vertices' x, y, z as an (N, 3) float64 array.

    Raises
    ------
    InputFileError
        Not a PLY file, no vertex element or no x/y/z, truncated or damaged data.
    """
    try:
        data = plyfile.PlyData.read(str(path))
    except plyfile.PlyHeaderParseError as exc:
        msg = str(exc)
        raise InputFileError("not a PLY file (it does not start with 'ply')" if "expected 'ply'"
                             in msg else f"bad PLY header: {msg}") from None
    except plyfile.PlyElementParseError as exc:
        raise InputFileError(f"truncated or damaged PLY data: {exc}") from None
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise InputFileError(f"could not read PLY: {exc}") from None
    if "vertex" not in data:
        raise InputFileError("PLY file has no vertex element")
    v = data["vertex"]
    missing = [c for c in "xyz" if c not in v.data.dtype.names]
    if missing:
        raise InputFileError(f"PLY vertices have no {missing[0]!r} property")
    if len(v) == 0:
        raise InputFileError("PLY file has no vertices")
    return np.column_stack([np.asarray(v[c], dtype=np.float64) for c in "xyz"])


def write_ply(path: str | os.PathLike, points: np.ndarray, colors: np.ndarray | None = None,
              *, binary: bool = True, comments: tuple[str, ...] = ()) -> None:
    """Write (N, 3) points, with optional (N, 3) colours in 0 – 1, as a PLY file.

    Points are stored as float32 (enough for 0.1 µm in a 1 m cloud) unless they are float64.
    The file is written to a temporary name and renamed, so a crash never leaves half a file.
    """
    pts = np.asarray(points)
    ftype = "f8" if pts.dtype == np.float64 else "f4"
    fields = [("x", ftype), ("y", ftype), ("z", ftype)]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    rows = np.empty(len(pts), dtype=fields)
    for i, c in enumerate("xyz"):
        rows[c] = pts[:, i]
    if colors is not None:
        rgb = np.clip(np.round(np.asarray(colors) * 255), 0, 255).astype(np.uint8)
        for i, c in enumerate(("red", "green", "blue")):
            rows[c] = rgb[:, i]
    el = plyfile.PlyElement.describe(rows, "vertex")
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    plyfile.PlyData([el], text=not binary, comments=list(comments)).write(str(tmp))
    os.replace(tmp, path)
