"""What makes a write survive a power cut and a kill: a folder's entry of a file written and
renamed into it is only on the disk once the folder itself is flushed; JSON Lines logs get
whole lines, appended with one write each time."""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["append_json_lines", "fsync_dir"]


def fsync_dir(folder: str | Path) -> None:
    """Flush ``folder``'s entries to the disk (a file renamed into it, one created); quietly
    nothing where the file system cannot (some do not let a folder be opened or synced)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def append_json_lines(path: str | Path, objs) -> None:
    """Append ``objs`` to the JSON Lines file ``path`` (created if need be), one line each, all
    with one ``write`` (lines of two processes never interleave; an edit of several lines is
    in the file whole or, cut by a kill, only up to a line a reader skips), then fsync it (and
    its folder when the file is new). A last line a killed program left half-written is ended
    first. Raises OSError."""
    path = Path(path)
    data = "".join(json.dumps(o, ensure_ascii=False, separators=(",", ":")) + "\n"
                   for o in objs).encode("utf-8")
    if not data:
        return
    new = not path.exists()
    fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(fd).st_size
        if size and os.pread(fd, 1, size - 1) != b"\n":
            data = b"\n" + data
        written = os.write(fd, data)
        while written < len(data):
            written += os.write(fd, data[written:])
        os.fsync(fd)
    finally:
        os.close(fd)
    if new:
        fsync_dir(path.parent)

