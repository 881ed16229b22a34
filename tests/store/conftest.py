"""Store tests share the session-wide ``scanned_session`` of tests/conftest.py."""

import shutil

import pytest


@pytest.fixture()
def session_copy(scanned_session, tmp_path):
    """A private copy of the scanned session (without its large camera clouds)."""
    dst = tmp_path / scanned_session.name
    shutil.copytree(scanned_session, dst, ignore=shutil.ignore_patterns("theta_*.ply"))
    return dst
