"""What makes a write survive a power cut: a folder's entry of a file written and renamed into
it is only on the disk once the folder itself is flushed."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["fsync_dir"]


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
