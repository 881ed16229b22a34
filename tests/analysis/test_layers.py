"""The automatic measurement (analysis/layers.py) on real images, on made-up ones, on bad input.

The real images are 11 of the dev set's 192 (every 19th, not chosen by result; Apache-2.0,
tests/data/dltrack-apo/LICENSE), with their manual masks; the whole set is
benchmarks/measure_devset.py.
"""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sarco_gui.analysis import layers
from sarco_gui.analysis.layers import OPERATOR, ImageError, analyse, site_lines
from sarco_gui.analysis.reference import mask_components, reference_thickness

DATA = Path(__file__).resolve().parents[1] / "data" / "dltrack-apo"
REAL = sorted((DATA / "images").glob("*.png"))


def _real(path: Path):
    return np.array(Image.open(path)), np.array(Image.open(DATA / "masks" / path.name))


def test_the_bundled_real_images_are_there():
    assert len(REAL) == 11


def test_muscle_thickness_on_real_images_matches_the_masks():
    """max(5 px, 3 %) of the mask-derived inner-edge distance, as the issue's target; the
    whole dev set passes 90 % with the shipped model (in-sample; 87 % 5-fold), these at least
    9 of 11."""
    passed = []
    for path in REAL:
        img, mask = _real(path)
        ref = reference_thickness(mask)[0]
        m = analyse(img).muscle
        passed.append(m.found and abs(m.thickness_px - ref) <= max(5.0, 0.03 * ref))
        if m.found:  # found or not, never a thickness outside the image
            assert 0 < m.upper_px < m.lower_px < img.shape[0]
            assert 0 <= m.confidence <= 1
    assert sum(passed) >= 9, passed


def test_the_inner_edges_sit_on_the_masks_inner_edges():
    img, mask = _real(REAL[0])
    ref = reference_thickness(mask)
    m = analyse(img).muscle
    assert abs(m.upper_px - ref[3]) <= 5 and abs(m.lower_px - ref[4]) <= 5


def test_a_given_column_is_measured_there():
    img, mask = _real(REAL[1])
    sup, deep = mask_components(mask)[:2]
    col = 400
    m = analyse(img, column=col).muscle
    assert m.column_px == col
    assert abs(m.thickness_px - (deep[0][col] - sup[1][col])) <= 6


def test_spacing_turns_pixels_into_mm_and_the_json_has_the_issue_keys():
    img, _ = _real(REAL[0])
    a = analyse(img, spacing_mm=(0.08, 0.1))
    assert a.muscle.thickness_mm == pytest.approx(a.muscle.thickness_px * 0.08)
    j = a.to_json()
    for k in ("superficial_px", "deep_px", "thickness_px", "thickness_mm", "fat_thickness_px",
              "echo_intensity", "confidence", "column_px"):
        assert k in j
    assert j["thickness_mm"] is not None and 0 < j["echo_intensity"] < 255
    assert analyse(img).to_json()["thickness_mm"] is None  # no spacing: pixels only


def test_scanner_margins_are_left_out():
    """The same image inside a scanner's grey frame with a bright scale bar: same answer."""
    img, _ = _real(REAL[2])
    framed = np.full((img.shape[0] + 120, img.shape[1] + 200), 51, np.uint8)
    framed[60:60 + img.shape[0], 100:100 + img.shape[1]] = img
    framed[80:400, 20:40] = np.linspace(0, 255, 320, dtype=np.uint8)[:, None]  # a grey bar
    a, b = analyse(img).muscle, analyse(framed).muscle
    assert b.found and abs(a.thickness_px - b.thickness_px) <= 2
    assert abs((b.upper_px - 60) - a.upper_px) <= 2


def _speckle_bands(rows=400, cols=300, bands=((60, 8), (250, 10)), seed=0):
    """Rayleigh speckle with bright bands (top row, thickness) and fascicle streaks."""
    rng = np.random.default_rng(seed)
    from scipy.ndimage import gaussian_filter

    field = np.abs(gaussian_filter(rng.normal(size=(rows, cols)), (0.8, 2.5))
                   + 1j * gaussian_filter(rng.normal(size=(rows, cols)), (0.8, 2.5)))
    tissue = np.full((rows, cols), 40.0)
    for top, th in bands:
        tissue[top:top + th] = 200.0
    img = tissue * field / field.mean()
    return np.clip(img, 0, 255).astype(np.uint8)


def test_two_bands_in_speckle_are_found_to_a_few_pixels():
    img = _speckle_bands()
    m = analyse(img).muscle
    assert m.found
    assert abs(m.upper_px - 68) <= 3 and abs(m.lower_px - 250) <= 3


def test_one_band_only_is_not_found_rather_than_a_guess():
    m = analyse(_speckle_bands(bands=((60, 8),))).muscle
    assert not m.found and m.thickness_px is None and m.reason


def test_a_band_on_the_region_s_first_rows_is_not_taken_for_an_aponeurosis():
    """layers 1.4: an export cropped at the skin has a bright band on its first rows; it is
    a candidate line (the skin) but not the superficial aponeurosis (BORDER_ROWS)."""
    img = _speckle_bands(bands=((0, 6), (60, 8), (250, 10)))
    box = layers.content_box(layers._as_grey(img))
    cands = layers.candidates(layers._as_grey(img), box)
    border = [c for c in cands.lines if c.features["margin"] < layers.BORDER_ROWS]
    assert border and all(not layers.aponeurosis_candidate(c.features) for c in border)
    m = analyse(img).muscle
    assert m.found and abs(m.upper_px - 68) <= 3 and abs(m.lower_px - 250) <= 3


def test_the_pair_is_chosen_jointly_but_not_found_stays_not_found(monkeypatch):
    """layers 1.4 (pick_pair): of the two likeliest superficial lines the one whose deep line
    is the likelier pair is taken; when the likeliest superficial line has no deep line at
    all, the deep aponeurosis is not found (no other pair is guessed instead)."""
    feats = [{k: 0.5 for k in layers.FEATURES} | {"margin": 50.0} for _ in range(4)]
    probs = {}

    def fake(part, X):
        return np.asarray(probs[part["name"]][: len(X)], float)

    monkeypatch.setattr(layers, "_ensemble", fake)
    model = {"superficial": {"name": "sup"}, "deep": {"name": "deep"}}
    # superficial: line 0 likeliest (0.6), line 1 next (0.5); deep under 0 (lines 1–3), then
    # under 1 (lines 2–3)
    probs.update(sup=[0.6, 0.5, 0.0, 0.0], deep=[0.1, 0.2, 0.3, 0.9, 0.1])
    assert layers.pick_pair(feats, model)[:2] == (1, 2)  # 0.5 × 0.9 > 0.6 × 0.3
    probs.update(deep=[0.1, 0.2, 0.6, 0.7, 0.1])
    assert layers.pick_pair(feats, model)[:2] == (0, 3)  # 0.6 × 0.6 > 0.5 × 0.7
    probs.update(deep=[0.01, 0.02, 0.03, 0.9, 0.1])
    assert layers.pick_pair(feats, model)[:2] == (0, None)


@pytest.mark.parametrize("image, says", [
    (np.zeros((0, 0)), "too small"),
    (np.zeros((3, 3), np.uint8), "too small"),
    (np.array([["a", "b"]] * 40), "not an image"),
    (np.zeros((40, 40, 5)), "not a grey image"),
    (np.full((64, 64), np.nan), "NaN"),
])
def test_bad_images_get_one_line(image, says):
    with pytest.raises(ImageError, match=says) as e:
        analyse(image)
    assert "\n" not in str(e.value)


def test_all_black_is_not_found():
    a = analyse(np.zeros((200, 200), np.uint8))
    assert not a.muscle.found and "no tissue texture" in a.muscle.reason


def test_colour_and_16_bit_images_give_the_grey_answer():
    img, _ = _real(REAL[0])
    grey = analyse(img).muscle.thickness_px
    assert analyse(np.stack([img] * 3, -1)).muscle.thickness_px == grey
    assert abs(analyse(img.astype(np.uint16) * 257).muscle.thickness_px - grey) <= 1


@pytest.mark.parametrize("spacing", [float("nan"), (0.1, float("nan")), (0, 0.1), "x",
                                     (1, 2, 3)])
def test_bad_spacing_gets_one_line(spacing):
    with pytest.raises(ImageError, match="spacing"):
        analyse(_speckle_bands(), spacing_mm=spacing)


def test_site_lines_are_vertical_segments_between_the_inner_edges():
    img = _speckle_bands(bands=((60, 8), (250, 10)))
    a = analyse(img, spacing_mm=(0.15, 0.2))
    sites = {s.site: s for s in site_lines(a)}
    rf = sites["rectus femoris"]
    assert rf.p1_px[0] == rf.p2_px[0] == a.muscle.column_px
    assert rf.p1_px[1] == pytest.approx(a.muscle.upper_px, abs=1.5)
    assert "vastus intermedius" not in sites  # no intermediate aponeurosis: not guessed
    assert OPERATOR.startswith("auto (")


def test_dark_rows_between_textured_ones_stay_in_the_region_but_a_flat_margin_cuts_it():
    """Dark tissue (fat) is textured in fewer rows than speckle: it links the rows above and
    below; a scanner's flat margin (no texture) does not."""
    f = np.array([0, 0, 0.9, 0.9, 0.3, 0.2, 0.9, 0.9, 0.9, 0.05, 0.9, 0])
    assert layers._hysteresis_run(f) == (2, 9)
    assert layers._hysteresis_run(np.array([0.9, 0.9, 0.0, 0.9, 0.9, 0.9])) == (3, 6)
    assert layers._hysteresis_run(np.zeros(5)) == (0, 0)


def test_the_model_carries_its_edge_rule_and_the_scanner_frames_keep_their_classifier():
    m = layers.load_model()
    for side in ("top", "bottom"):
        kind, param, reach = m["edges"][side]
        assert kind in ("steep", "level") and 0 < param <= 1 and reach > 0
    # the scanner-frame path's deep classifier reads the first 35 pair numbers only
    assert len(m["scan_deep"]["trees"]) > 0
    assert max(max(t["feature"]) for t in m["scan_deep"]["trees"]) < 35


def test_the_edge_rules_place_a_band_s_edges_where_its_grey_falls():
    """A bright band of rows 60–67 (a blurred step profile): every rule puts its edges at
    the band's sides, within a pixel."""
    img = np.full((200, 120), 30.0)
    img[60:68] = 200.0
    from scipy.ndimage import gaussian_filter1d

    S = gaussian_filter1d(img, 1.0, axis=0)
    crest = np.full(120, 63.5)
    for rule in (layers.EDGE_RULE, layers.load_model()["edges"],
                 {"top": ["level", 0.5, 6.0], "bottom": ["steep", 0.8, 8.0]}):
        _, top, bot = layers._edges(S, crest, 0.5, rule)
        assert abs(np.nanmedian(top) - 59.5) <= 1.0, rule
        assert abs(np.nanmedian(bot) - 67.5) <= 1.0, rule


def test_the_model_carries_an_inner_edge_classifier_for_the_generic_path_only():
    """layers 1.5: the aponeuroses' inner edges are learned from the dev set's masks (a
    per-pixel classifier of the band's grey profile, benchmarks/train_layers.py)."""
    m = layers.load_model()
    ie = m["inner_edge"]
    assert len(ie["trees"]) > 0
    assert m["features"]["inner_edge"] == list(layers.INNER_FEATURES)
    assert max(max(t["feature"]) for t in ie["trees"]) < len(layers.INNER_FEATURES)
    # the scanner's own frames do not use it: the same lines with it or without it
    img, _ = _real(REAL[0])
    plain = {k: v for k, v in m.items() if k != "inner_edge"}
    a = analyse(img, (0.08, 0.1), model=m, scan_subject="thigh")
    b = analyse(img, (0.08, 0.1), model=plain, scan_subject="thigh")
    assert a.muscle.thickness_px == b.muscle.thickness_px
    for x, y in zip(a.lines, b.lines, strict=True):
        np.testing.assert_array_equal(x.top, y.top)
        np.testing.assert_array_equal(x.bottom, y.bottom)


def test_the_aponeuroses_inner_edges_are_the_learned_ones_on_real_images():
    """layers 1.5: where the classifier finds the band's end, the superficial aponeurosis's
    lower edge and the deep one's upper edge are its, not the edge rule's (1.4); their
    outer edges stay the rule's."""
    m = layers.load_model()
    plain = {k: v for k, v in m.items() if k != "inner_edge"}
    changed = 0
    for path in REAL[:4]:
        img, _ = _real(path)
        a = analyse(img)
        r = analyse(img, model=plain)
        S = layers.edge_image(layers._as_grey(img), a.region)
        scale = layers.work_scale(a.region)
        by = {ln.kind: ln for ln in a.lines}
        rule = {ln.kind: ln for ln in r.lines}
        for kind, side, edge, outer in (("superficial aponeurosis", 1, "bottom", "top"),
                                        ("deep aponeurosis", -1, "top", "bottom")):
            ln = by[kind]
            e = layers.learned_inner_edge(S, ln.crest, scale, side, m["inner_edge"])
            ok = np.isfinite(e)
            assert ok.mean() > 0.5
            np.testing.assert_allclose(getattr(ln, edge)[ok], e[ok])
            np.testing.assert_array_equal(getattr(ln, outer), getattr(rule[kind], outer))
            changed += not np.allclose(getattr(ln, edge), getattr(rule[kind], edge),
                                       equal_nan=True)
    assert changed >= 4


def test_the_learned_inner_edge_ends_a_plain_band_where_its_grey_falls():
    """A bright band of rows 60–67 or 60–71 (a blurred step profile), at two working
    scales: the learned inner edge is the band's last row below it (superficial side) and
    its first row above it (deep side), within a pixel."""
    from scipy.ndimage import gaussian_filter1d

    m = layers.load_model()["inner_edge"]
    for scale in (0.5, 0.25):
        for th in (8, 12):
            img = np.full((300, 120), 30.0)
            img[60:60 + th] = 200.0
            S = gaussian_filter1d(img, 1.0, axis=0)
            crest = np.full(120, 60 + th / 2 - 0.5)
            bot = layers.learned_inner_edge(S, crest, scale, +1, m)
            top = layers.learned_inner_edge(S, crest, scale, -1, m)
            assert np.isfinite(bot).all() and np.isfinite(top).all()
            assert abs(np.median(bot) - (60 + th - 1)) <= 1.0, (scale, th)
            assert abs(np.median(top) - 60) <= 1.0, (scale, th)


def _texture_of(img: np.ndarray, lines: list[float]):
    """layers.Texture of a 256-column image whose candidates are straight lines at these rows
    (a stand-in for layers.candidates, so the texture numbers are tested on their own)."""
    work = img.astype(np.float32)
    cands = [layers.Candidate(np.full(work.shape[1], float(r)), np.ones(work.shape[1]), 1.0,
                              0.0, float(r)) for r in lines]
    return layers.texture(layers.Candidates(work, work, 1.0, cands))


def test_the_texture_across_a_line_tells_an_aponeurosis_from_a_septum():
    """layers 1.3: a muscle of oblique streaks (fascicles rising to the right) from row 40 to
    row 200 over tissue of streaks sloping the other way: the texture changes across the line
    at 200 (an aponeurosis), not across one at 120 inside the muscle (a septum)."""
    rng = np.random.default_rng(3)
    from scipy.ndimage import gaussian_filter

    y, x = np.mgrid[0:300, 0:256]
    up = np.sin((x - 0.6 * y) * 0.5 + rng.uniform(0, 6))  # streaks rising to the right
    down = np.sin((x + 0.6 * y) * 0.5 + rng.uniform(0, 6))
    img = np.where(y < 200, up, down) * 40 + 100 + gaussian_filter(rng.normal(size=y.shape), 1)
    img[38:42] = img[118:122] = img[198:202] = 230.0  # the lines
    t = _texture_of(img, [40, 120, 200])
    names = layers.TEXTURE_FEATURES
    septum = dict(zip(names, t.pair(0, 1), strict=True))
    apo = dict(zip(names, t.pair(0, 2), strict=True))
    assert apo["orientation_change"] > 0.5 > septum["orientation_change"] + 0.3
    assert np.sign(apo["tilt_between"]) == -np.sign(apo["tilt_below"])  # streaks mirrored
    # the generic model reads these numbers; the scanner frames' classifier does not
    m = layers.load_model()
    n = len(layers.DEEP_FEATURES)
    assert max(max(tr["feature"]) for tr in m["deep"]["trees"]) < n
    assert m["features"]["deep"][-len(names):] == names
    assert len(layers.deep_features([{k: 0.5 for k in layers.FEATURES}] * 2, 0, 1)) == 35
    assert len(layers.deep_features([{k: 0.5 for k in layers.FEATURES}] * 2, 0, 1, t)) == n


def test_the_tissue_below_a_line_stops_at_the_next_line():
    """layers 1.6: the tissue "below" a candidate deep aponeurosis is the tissue just under it,
    not past the next line: a faint line at row 80 inside uniform tissue (a septum), a bright
    band at row 100 (the deep aponeurosis) 20 rows under it. Under 1.5 the septum's tissue
    below ran 30 rows deep, through the band, and read it as brighter tissue below (the
    grey ratio about 1.2); the band's own numbers are unchanged (no line under it)."""
    rng = np.random.default_rng(5)
    img = 100.0 + rng.normal(0.0, 5.0, (200, 256))
    img[98:103] = 250.0  # the bright band
    t = _texture_of(img, [20, 80, 100])
    names = layers.TEXTURE_FEATURES
    septum = dict(zip(names, t.pair(0, 1), strict=True))
    assert septum["grey_below"] == pytest.approx(1.0, abs=0.05)
    # the band, deepest of the lines: as far below it as before (TEXTURE_REACH of the height)
    band = dict(zip(names, t.pair(0, 2), strict=True))
    last = _texture_of(img, [20, 100])
    assert band == dict(zip(names, last.pair(0, 1), strict=True))
    assert band["grey_below"] == pytest.approx(1.0, abs=0.05)
    assert layers.ALGORITHM == "layers 1.6"


def test_a_band_without_an_end_echo_ends_where_its_intensity_falls_halfway():
    """layers 1.4, the scanner's frames: a bright scattering band (amplitude 8 over the
    tissue's 1) from an interface echo at row 40 to a boundary at row 69.5 with no echo of its
    own (tilted past its specular angle), blurred by a σ of 4 rows (the beam's width × the
    band's slope). Its lower edge is where the intensity falls halfway from the band's level to
    the tissue's — the boundary — not where the log-compressed grey does (1.3: outward, toward
    the darker tissue)."""
    from scipy.ndimage import gaussian_filter1d

    H, W = 140, 40
    r = np.arange(H, dtype=float)[:, None]
    # the scatterers' intensities add: the mean intensity is the blurred step's
    power = np.where((r > 40) & (r < 69.5), 64.0, 1.0) + \
        1600.0 * np.exp(-((r - 40) / 1.0) ** 2)
    amp = np.sqrt(gaussian_filter1d(np.repeat(power, W, axis=1), 4.0, axis=0))
    grey = np.log(amp) / layers.LOG_PER_GREY
    grey = grey - grey.min() + 20.0
    env = np.exp(grey * layers.LOG_PER_GREY)
    crest = np.full(W, 40.0)
    _, _, bot = layers._echo_edges(grey, env, crest, 1.0, 45, trim=False, pulse_sigma=1.0,
                                   step_gap=layers.STEP_GAP_PULSES * 1.0)
    assert abs(np.nanmedian(bot) - 69.5) <= 0.3, np.nanmedian(bot)
