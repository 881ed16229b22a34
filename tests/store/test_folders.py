"""The one check of a sessions folder: created if missing, a folder, really writable, room."""

import os

import pytest

from sarco_gui.store.folders import check_folder


def test_a_missing_folder_is_created_and_left_empty(tmp_path):
    folder = tmp_path / "a" / "b"
    chk = check_folder(folder)
    assert chk.ok and chk.warning is None and folder.is_dir()
    assert list(folder.iterdir()) == []  # the probe file is gone


def test_a_file_in_the_way_is_one_line_naming_the_folder_and_the_fix(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    under = tmp_path / "file.txt" / "sessions"
    chk = check_folder(under, fix="choose another folder with --out")
    assert not chk.ok
    assert chk.error == (f"cannot save sessions in {under}: a file is in the way of its path; "
                         "choose another folder with --out")
    chk = check_folder(tmp_path / "file.txt")
    assert not chk.ok and "it is a file, not a folder" in chk.error and "\n" not in chk.error


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in a read-only folder")
def test_a_read_only_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        chk = check_folder(ro)
        assert not chk.ok and "cannot write in it" in chk.error and str(ro) in chk.error
        chk = check_folder(ro / "new")
        assert not chk.ok and "cannot be created" in chk.error
    finally:
        ro.chmod(0o700)


def test_little_free_space_is_a_warning_not_an_error(tmp_path):
    chk = check_folder(tmp_path, min_free_bytes=1 << 62)
    assert chk.ok and "MB free for sessions in" in chk.warning and str(tmp_path) in chk.warning
