"""The rectus femoris's deep border found in one frame (sarco_gui/analysis/rf_frame.py), on a
synthetic band of speckle between two lines, with and without a faint oblique border."""

import numpy as np

from sarco_gui.analysis.rf_frame import rf_borders

SPACING = (0.15, 0.198)
H, W = 260, 192
FASCIA, DEEP = 60.0, 160.0


def _frame(border: bool, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    amp = rng.rayleigh(1.0, (H, W)) * 0.01
    rows = np.arange(H)[:, None] * np.ones((1, W))
    for r in (FASCIA - 3, DEEP + 3):  # the fascia and the aponeurosis: bright bands
        amp += 0.08 * np.exp(-0.5 * ((rows - r) / 2.5) ** 2) * rng.rayleigh(1.0, (H, W))
    if border:  # 60° from the rows, from the fascia at column 60 down to the aponeurosis
        c0, slope = 60.0, np.tan(np.radians(60.0)) * SPACING[1] / SPACING[0]
        d = (rows - FASCIA) - slope * (np.arange(W)[None, :] - c0)
        inside = (rows > FASCIA) & (rows < DEEP)
        amp += inside * 0.02 * np.exp(-0.5 * (d / 2.5) ** 2) * rng.rayleigh(1.0, (H, W))
    grey = 255.0 * (20 * np.log10(np.maximum(amp, 1e-7)) + 50.0) / 50.0
    return np.clip(grey, 0, 255).astype(np.uint8)


def _lines():
    return np.full(W, FASCIA), np.full(W, DEEP)


def test_an_oblique_faint_border_is_found_descending_where_it_is():
    f, d = _lines()
    found = rf_borders(_frame(True), f, d, SPACING)
    desc = [b for b in found if b.descending]
    assert len(desc) == 1
    b = desc[0]
    slope = np.tan(np.radians(60.0)) * SPACING[1] / SPACING[0]
    cols = np.flatnonzero(np.isfinite(b.rows))
    want = 60.0 + (b.rows[cols] - FASCIA) / slope
    assert np.median(np.abs(cols - want)) <= 2.0  # columns
    assert b.bottom_column > 60


def test_no_border_in_speckle_alone():
    f, d = _lines()
    for seed in range(3):
        assert rf_borders(_frame(False, seed), f, d, SPACING) == []
