"""The thigh's automatic outlines on a twin sweep, against the twin's truth (issue 13's
targets, in the suite): the fast twin (in-memory link, 5 fps B-mode) over θ −30 … 12° — the
rectus femoris's lens and the vastus intermedius's septa in view — compounded and outlined by
``make_panorama``, each region's area within 5 % of the truth over the swept range
(``benchmarks/_panorama_truth.py``: the twin's displayed boundaries placed by the true poses
and the device's true image-to-probe transform). The paper's whole sweep on the faithful twin
is ``benchmarks/panorama_bench.py``'s."""

import dataclasses
import json

import pytest

from benchmarks._panorama_truth import truth_outlines
from sarco_gui.analysis.layers import ALGORITHM
from sarco_gui.config import Config
from sarco_gui.devices.factory import open_configured
from sarco_gui.runner import run_scan
from sarco_gui.store.catalog import open_session
from sarco_gui.store.panorama_file import OUTLINE_ALGORITHM, make_panorama, session_poses
from tests.conftest import fast_twin

THETA_DEG = (-30.0, 12.0)


@pytest.fixture(scope="module")
def thigh_panorama(tmp_path_factory):
    cfg = fast_twin(Config())
    cfg = dataclasses.replace(cfg, scan=dataclasses.replace(
        cfg.scan, theta_start_deg=THETA_DEG[0], theta_end_deg=THETA_DEG[1]))
    folder = tmp_path_factory.mktemp("thigh") / "session"
    devs = open_configured(cfg, speed=None, phantom="thigh")
    try:
        engine = run_scan(devs, cfg, folder, subject="thigh", operator="test")
    finally:
        devs.close()
    assert engine.outcome[0] == "done", engine.outcome
    make_panorama(folder)
    meta = json.loads((folder / "panorama.json").read_text())
    data = open_session(folder)
    truth, _ = truth_outlines(data, "thigh", meta["outline_centre_mm"], session_poses(data).z_mm)
    return meta, truth


@pytest.mark.parametrize("region", ["subcutaneous fat", "rectus femoris", "vastus intermedius"])
def test_each_thigh_layers_area_is_within_5_percent_of_the_truth(thigh_panorama, region):
    meta, truth = thigh_panorama
    assert region in meta["areas_cm2"], f"no {region} outline: {meta['areas_cm2']}"
    auto, true = meta["areas_cm2"][region], truth[region].area_cm2
    assert abs(auto - true) <= 0.05 * true, f"{region}: {auto:.2f} vs {true:.2f} cm²"
    if region != "vastus intermedius":  # (its truth is the plane's cells, its septa spread
        # out with depth: its angles are not an outline's)
        lo, hi = meta["outline_angles_deg"][region]
        t_lo, t_hi = truth[region].angle_range_deg
        assert abs(lo - t_lo) <= 2.0 and abs(hi - t_hi) <= 2.0, ((lo, hi), (t_lo, t_hi))


def test_the_outlines_name_the_analysis_they_were_drawn_on(thigh_panorama):
    meta, _ = thigh_panorama
    assert meta["outline_algorithm"] == OUTLINE_ALGORITHM
    assert meta["layers_algorithm"] == ALGORITHM
