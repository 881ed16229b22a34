"""Whether a folder can take sessions, asked before anything is recorded in it.

One check for every place a sessions folder is chosen or used — ``sarco scan --out``, the
window at launch, the Settings dialog's Save, Start scan — so that a folder that cannot be
written is a sentence saying which folder and what to do, not a traceback, a silent Start
button or a hung unattended run. The check really writes: it creates the folder if it is
missing, then creates, writes and deletes a small probe file in it (permissions, read-only
mounts, ACLs and full disks all show up the same way), and looks at the free space.
"""

from __future__ import annotations

import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path

__all__ = ["MIN_FREE_BYTES", "FolderCheck", "check_folder"]

MIN_FREE_BYTES = 200 * 2**20  # below this, a warning (a continuous scan writes about 50 MB)
PROBE_PREFIX = ".sarco-write-test-"


@dataclass(frozen=True)
class FolderCheck:
    """The answer of :func:`check_folder`: ``error`` when the folder cannot be used (one line
    that names the folder and the fix), ``warning`` when it can but is nearly full."""

    folder: Path
    error: str | None = None
    warning: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def check_folder(folder: str | Path, *, fix: str = "choose another folder",
                 what: str = "sessions", min_free_bytes: int = MIN_FREE_BYTES) -> FolderCheck:
    """Create ``folder`` if it is missing and make sure this process can write in it.

    ``fix`` ends every error message (``"choose another folder with --out"``); ``what`` names
    what would go there. Never raises for an unusable folder: that is ``error``.
    """
    folder = Path(folder).expanduser()

    def bad(reason: str) -> FolderCheck:
        return FolderCheck(folder, error=f"cannot save {what} in {folder}: {reason}; {fix}")

    if folder.exists() and not folder.is_dir():
        return bad("it is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:  # a file where one of its parent folders should be
        return bad("a file is in the way of its path")
    except OSError as exc:
        if isinstance(exc, NotADirectoryError):
            return bad("a file is in the way of its path")
        return bad(f"it cannot be created ({_why(exc)})")
    probe = folder / f"{PROBE_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        with open(probe, "xb") as f:
            f.write(b"sarco")
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        return bad(f"this user cannot write in it ({_why(exc)})")
    finally:
        try:
            probe.unlink(missing_ok=True)
        except OSError:
            pass
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return FolderCheck(folder)
    if free < min_free_bytes:
        return FolderCheck(folder, warning=f"only {free / 2**20:.0f} MB free for {what} in "
                                           f"{folder} (a scan takes about 50 MB): free some "
                                           f"space or {fix}")
    return FolderCheck(folder)
