import numpy as np
import pytest

from sarco_gui.errors import InputFileError
from sarco_gui.store.pointfiles import read_points


@pytest.mark.parametrize("text", [
    "1,2\n3,4\n5,6\n",
    "x,y\n1,2\n3,4\n5,6\n",
    "# exported\nX;Y\n1;2\n3;4\n5;6\n",
    "1 2\n3 4\n\n5 6\n",
    "1\t2\n3\t4\n5\t6\n",
    "\ufeffx,y\n1,2\n3,4\n5,6\n",
])
def test_csv_variants(tmp_path, text):
    f = tmp_path / "p.csv"
    f.write_text(text, encoding="utf-8")
    np.testing.assert_array_equal(read_points(f), [[1, 2], [3, 4], [5, 6]])


def test_csv_columns_by_name_and_with_z(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("id,z,y,x\n0,9,2,1\n1,9,4,3\n")
    np.testing.assert_array_equal(read_points(f), [[1, 2, 9], [3, 4, 9]])
    f.write_text("1,2,3,4\n5,6,7,8\n")
    np.testing.assert_array_equal(read_points(f), [[1, 2, 3], [5, 6, 7]])


def test_npy_plain_and_structured(tmp_path):
    np.save(tmp_path / "a.npy", np.arange(6, dtype=np.int32).reshape(3, 2))
    assert read_points(tmp_path / "a.npy").dtype == np.float64
    s = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("q", "f4")])
    s["x"], s["y"] = [1, 2, 3], [4, 5, 6]
    np.save(tmp_path / "s.npy", s)
    np.testing.assert_array_equal(read_points(tmp_path / "s.npy"), [[1, 4], [2, 5], [3, 6]])
    np.save(tmp_path / "c.npy", np.zeros((3, 2), complex))
    with pytest.raises(InputFileError, match="real numbers"):
        read_points(tmp_path / "c.npy")


def test_ply_round_trip_and_damage(tmp_path):
    from sarco_gui.store.ply import write_ply

    pts = np.random.default_rng(0).normal(size=(100, 3))
    write_ply(tmp_path / "a.ply", pts)
    np.testing.assert_allclose(read_points(tmp_path / "a.ply"), pts, atol=1e-12)
    data = (tmp_path / "a.ply").read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[: len(data) - 500])
    with pytest.raises(InputFileError, match="truncated"):
        read_points(tmp_path / "cut.ply")
    (tmp_path / "empty.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\n"
                                        "property float x\nproperty float y\nproperty float z\n"
                                        "end_header\n")
    with pytest.raises(InputFileError, match="no vertices"):
        read_points(tmp_path / "empty.ply")


def test_directory_is_an_error(tmp_path):
    with pytest.raises(InputFileError, match="directory"):
        read_points(tmp_path)


def test_ply_without_xyz_and_write_with_colors(tmp_path):
    from sarco_gui.store.ply import read_ply, write_ply

    (tmp_path / "nox.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\n"
                                      "property float a\nend_header\n1\n")
    with pytest.raises(InputFileError, match="no 'x'"):
        read_points(tmp_path / "nox.ply")
    pts = np.ones((5, 3), np.float32)
    write_ply(tmp_path / "c.ply", pts, colors=np.full((5, 3), 0.5))
    np.testing.assert_array_equal(read_ply(tmp_path / "c.ply"), pts)
    assert not (tmp_path / "c.ply.part").exists()
