"""A real full (or read-only) file system for the disk-full tests: a tmpfs mounted for the
length of a ``with``. Root only, as these machines and CI run; skipped otherwise
(STACK-NOTES: ``chmod`` does not stop root, a tmpfs does)."""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path

import pytest

__all__ = ["tmpfs"]


@contextlib.contextmanager
def tmpfs(folder: Path, options: str):
    """A tmpfs mounted on ``folder`` (created) with ``options`` ("size=8k", "ro,size=1m"),
    unmounted (lazily) after."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    folder.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)
