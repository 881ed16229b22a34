"""Read 2D/3D point files given by users: CSV, NPY and PLY.

Every problem is raised as :class:`InputFileError` with a message that says what is wrong and
where (line, column, shape); the caller adds the file name.
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path

import numpy as np

from sarco_gui.errors import InputFileError
from sarco_gui.store.ply import read_ply

__all__ = ["SUPPORTED", "read_points"]

SUPPORTED = (".csv", ".txt", ".npy", ".ply")
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf|infinity)$", re.I)


def read_points(path: str | os.PathLike) -> np.ndarray:
    """Read points from a file as an (N, 2) or (N, 3) float64 array (x, y[, z] in mm).

    CSV (``.csv``/``.txt``): comma, semicolon, tab or space separated; an optional header row
    naming the columns (``x``, ``y`` and ``z`` are then taken by name, in any order); lines
    starting with ``#`` are comments. NPY: an (N, 2) or (N, 3) numeric array, or a structured
    array with fields x, y[, z]. PLY: the vertices' x, y, z.

    Raises
    ------
    InputFileError
        Missing or unreadable file, unknown type, bad content.
    """
    path = Path(path)
    if not path.exists():
        raise InputFileError("no such file")
    if path.is_dir():
        raise InputFileError("is a directory, not a point file")
    ext = path.suffix.lower()
    if ext in (".csv", ".txt"):
        pts = _read_csv(path)
    elif ext == ".npy":
        pts = _read_npy(path)
    elif ext == ".ply":
        pts = read_ply(path)
    else:
        raise InputFileError(f"unsupported file type {ext or '(none)'!r}: "
                             f"use one of {', '.join(SUPPORTED)}")
    if pts.shape[0] == 0:
        raise InputFileError("contains no points")
    return pts


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"not a text file (byte {exc.start} is not UTF-8)") from None
    except OSError as exc:
        raise InputFileError(exc.strerror or str(exc)) from None


def _split(line: str, delim: str | None) -> list[str]:
    return [t.strip() for t in (line.split(delim) if delim else line.split())]


def _read_csv(path: Path) -> np.ndarray:
    lines = [(i + 1, ln) for i, ln in enumerate(_read_text(path).splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputFileError("contains no points")
    first = lines[0][1]
    delim = next((d for d in (",", ";", "\t") if d in first), None)
    tokens = _split(first, delim)
    header = None
    if not all(_NUMBER.match(t) for t in tokens):
        header = [t.strip().strip('"').lower() for t in tokens]
        lines = lines[1:]
        if not lines:
            raise InputFileError("has a header but no data rows")
    cols = _columns(header, len(_split(lines[0][1], delim)))
    body = "\n".join(ln for _, ln in lines)
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=delim, ndmin=2, usecols=cols)
    except ValueError:
        raise InputFileError(_find_bad_row(lines, delim, cols)) from None
    return data


def _columns(header: list[str] | None, n_cols: int) -> tuple[int, ...]:
    if header is None:
        if n_cols < 2:
            raise InputFileError("line 1: need at least 2 columns (x, y)")
        return tuple(range(min(n_cols, 3)))
    if "x" in header and "y" in header:
        names = ["x", "y"] + (["z"] if "z" in header else [])
        return tuple(header.index(c) for c in names)
    if len(header) < 2:
        raise InputFileError("header names fewer than 2 columns (need x, y)")
    return tuple(range(min(len(header), 3)))


def _find_bad_row(lines: list[tuple[int, str]], delim: str | None, cols) -> str:
    for lineno, ln in lines:
        tokens = _split(ln, delim)
        if len(tokens) <= max(cols):
            return f"line {lineno}: expected at least {max(cols) + 1} columns, got {len(tokens)}"
        for c in cols:
            if not _NUMBER.match(tokens[c]):
                return f"line {lineno}, column {c + 1}: {tokens[c]!r} is not a number"
    return "could not parse the numbers (inconsistent columns)"


def _read_npy(path: Path) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise InputFileError(f"not a plain numeric NPY array ({exc})") from None
    except (OSError, EOFError) as exc:
        raise InputFileError(f"not a readable NPY file ({exc})") from None
    if arr.dtype.names:
        missing = [f for f in ("x", "y") if f not in arr.dtype.names]
        if missing:
            raise InputFileError(f"structured array has no field {missing[0]!r}")
        fields = ["x", "y"] + (["z"] if "z" in arr.dtype.names else [])
        arr = np.column_stack([arr[f] for f in fields])
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise InputFileError(f"array must be (N, 2) or (N, 3), got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise InputFileError(f"array must hold real numbers, got dtype {arr.dtype}")
    return arr.astype(np.float64)
