"""The B-mode twin v2 against its targets (issue 12, part 5), each measured on its frames:
speckle statistics, speed of sound, attenuation and gain, noise, reverberation, the thigh's
anatomy, the compression of fat and muscle, and reproducible, tissue-anchored frames."""

import dataclasses
import math

import numpy as np
import pytest
from scipy import ndimage

from benchmarks._bmode_stats import (
    RAYLEIGH_LOG_SD_DB,
    RAYLEIGH_MEAN_SD,
    amplitude_mean_sd,
    fat_and_rf_thickness_mm,
    grain_fwhm_px,
    log_sd_db,
)
from sarco_gui.core.kinematics import probe_pose
from sarco_gui.devices.sim.phantoms import (
    BEAN_CURD,
    FAT,
    GELATIN_3PCT,
    MUSCLE_RF,
    MUSCLE_VI,
    SKIN,
    THIGH_FEMUR_S_MM,
    THIGH_RF_CENTRE_MM,
    THIGH_RF_HALF_MM,
    Ellipse,
    Model,
    Tissue,
    get_model,
)
from sarco_gui.devices.sim.ultrasound import (
    ProbeSpec,
    log_compress,
    render_envelope,
    render_frame,
    skin_pose,
)

SPEC = ProbeSpec()
DZ, DX = SPEC.spacing_mm
C = SPEC.columns // 2
THIGH = get_model("thigh")
BEAN = get_model("bean-curd")
# the sweep's probe centres on the thigh (arch θ −41.5 … 30°), as arc positions along its skin
SWEEP_S_MM = (-35.6, 24.4)


def _rows(a_mm: float, b_mm: float) -> slice:
    return slice(int(math.ceil(a_mm / DZ)), int(b_mm / DZ))


def _med(truth: dict, key: str, cols=slice(64, 128)) -> float:
    return float(np.nanmedian(truth[key][cols]))


def _uniform(tissue: Tissue, tgc: float = 0.0) -> Model:
    """A big block of one tissue, no structure, flat under the probe (a 5 m circle)."""
    t = dataclasses.replace(tissue, name="uniform", texture="", interface=0.0)
    return Model("uniform", "one tissue", Ellipse(0.0, -5000.0, 5050.0, 5050.0), t,
                 tgc_db_cm_mhz=tgc)


def _flat_pose(force_mm: float = 0.5):
    return probe_pose(0.0, 50.0 - force_mm, 0.0)  # the block's top is at y = 50 mm


@pytest.fixture(scope="module")
def bean_frame():
    s = BEAN.outline.a * math.radians(-10.0)  # the block's middle
    return render_envelope(BEAN, skin_pose(BEAN, s))


@pytest.fixture(scope="module")
def thigh_frame():
    return render_envelope(THIGH, skin_pose(THIGH, THIGH_RF_CENTRE_MM))


# --- speckle ---------------------------------------------------------------------------------

def _homogeneous_region():
    """The envelope of a uniform bean-curd block (no structure: fully developed speckle),
    with the TGC set to its attenuation (a flat mean), 10 … 40 mm deep, 160 columns."""
    m = _uniform(BEAN_CURD, tgc=BEAN_CURD.atten_db_cm_mhz)
    env, _, _ = render_envelope(m, _flat_pose())
    return env[_rows(10.0, 40.0), 16:176]


def test_the_envelope_is_rayleigh_in_a_homogeneous_region():
    reg = _homogeneous_region()
    assert amplitude_mean_sd(reg) == pytest.approx(RAYLEIGH_MEAN_SD, abs=0.2)  # 1.91
    assert log_sd_db(reg) == pytest.approx(RAYLEIGH_LOG_SD_DB, abs=0.5)  # 5.57 dB


def test_speckle_grains_are_elongated_across_the_beam():
    ax, lat = grain_fwhm_px(_homogeneous_region())
    assert 0.2 <= ax * DZ <= 0.4
    assert 0.5 <= lat * DX <= 1.0
    assert lat * DX > 1.8 * ax * DZ


def test_the_bean_curd_is_fully_developed_speckle_too(bean_frame):
    env, truth, _ = bean_frame
    reg = env[_rows(_med(truth, "bean curd top") + 1.0, _med(truth, "bean curd bottom") - 1.0),
              48:144]
    assert amplitude_mean_sd(reg) == pytest.approx(RAYLEIGH_MEAN_SD, abs=0.2)
    assert log_sd_db(reg) == pytest.approx(RAYLEIGH_LOG_SD_DB, abs=0.5)


def test_frames_are_reproducible_and_the_speckle_stays_with_the_tissue():
    pose = skin_pose(THIGH, 0.0)
    a, _, _ = render_frame(THIGH, pose, rng=np.random.default_rng(3))
    b, _, _ = render_frame(THIGH, pose, rng=np.random.default_rng(3))
    assert np.array_equal(a, b)
    # another noise draw: the same speckle (the scatterers are the tissue's), other noise
    ea, _, _ = render_envelope(THIGH, pose, rng=np.random.default_rng(3))
    eb, _, _ = render_envelope(THIGH, pose, rng=np.random.default_rng(4))
    reg = _rows(12.0, 30.0)
    assert np.corrcoef(ea[reg].ravel(), eb[reg].ravel())[0, 1] > 0.99
    # the speckle moves with the tissue: a probe moved 0.1 mm along the skin sees nearly
    # the same image; moved 1 mm (5 columns), the same speckle 5 columns over
    def moved(ds):
        e, _, _ = render_envelope(THIGH, skin_pose(THIGH, ds))
        return np.log(e[reg, 30:160])
    def corr(a, b):
        return np.corrcoef(a.ravel(), b.ravel())[0, 1]
    here, near, far = moved(0.0), moved(0.1), moved(1.0)
    assert corr(here, near) > 0.8
    aligned, unaligned = corr(here[:, 5:], far[:, :-5]), corr(here, far)
    assert aligned > 0.7 and aligned > unaligned + 0.2


# --- speed of sound --------------------------------------------------------------------------

def test_displayed_depths_follow_each_tissues_speed_of_sound(thigh_frame):
    _, truth, _ = thigh_frame
    def ratio(top, bottom):
        shown = truth[bottom][C] - truth[top][C]
        real = truth[f"{bottom} (physical)"][C] - truth[f"{top} (physical)"][C]
        return shown / real
    assert ratio("subcutaneous fat top", "subcutaneous fat bottom") == pytest.approx(
        1540 / FAT.speed_m_s, rel=0.01)
    assert ratio("rectus femoris top", "central aponeurosis top") == pytest.approx(
        1540 / MUSCLE_RF.speed_m_s, rel=0.01)
    assert ratio("skin top", "subcutaneous fat top") == pytest.approx(
        1540 / SKIN.speed_m_s, rel=0.02)
    # the two scales really differ where they should: fat shown thicker, muscle thinner
    assert truth["subcutaneous fat bottom"][C] > truth["subcutaneous fat bottom (physical)"][C]


def test_the_bean_curd_shows_its_measured_12_7_mm(bean_frame):
    _, truth, _ = bean_frame
    shown = truth["bean curd bottom"][C] - truth["bean curd top"][C]
    real = truth["bean curd bottom (physical)"][C] - truth["bean curd top (physical)"][C]
    assert shown == pytest.approx(12.7, abs=0.2)
    assert shown / real == pytest.approx(1540 / BEAN_CURD.speed_m_s, rel=0.01)
    top = truth["bean curd top"][C] / truth["bean curd top (physical)"][C]
    assert top == pytest.approx(1540 / GELATIN_3PCT.speed_m_s, rel=0.01)


# --- attenuation, gain, noise ----------------------------------------------------------------

@pytest.mark.parametrize("tissue", [MUSCLE_RF, FAT])
def test_attenuation_per_tissue_and_the_time_gain_compensation(tissue):
    depth = (np.arange(SPEC.rows) + 0.5) * DZ
    rows = _rows(5.0, 25.0)

    def slope(tgc):
        env, _, _ = render_envelope(_uniform(tissue, tgc), _flat_pose())
        db = 20 * np.log10(env[rows, 16:176].mean(axis=1))
        return np.polyfit(depth[rows], db, 1)[0]  # dB per mm of displayed depth
    f, k = SPEC.frequency_mhz, 1540.0 / tissue.speed_m_s  # mm of tissue per displayed mm
    assert slope(0.0) == pytest.approx(-2 * tissue.atten_db_cm_mhz * f / 10 / k, rel=0.1)
    assert slope(1.0) == pytest.approx(2 * f / 10 * (1.0 - tissue.atten_db_cm_mhz / k), abs=0.1)


def test_below_the_femur_only_the_noise_floor_rises_with_the_gain(thigh_frame):
    env, truth, _ = thigh_frame
    femur = truth["femur top"][C]
    assert 30.0 <= femur <= 45.0  # the cortex's displayed depth at the sweep's middle
    cols = slice(C - 8, C + 8)
    shadow = env[_rows(femur + 6.0, 59.0), cols]
    depth = (np.arange(SPEC.rows) + 0.5) * DZ
    gain = np.minimum(2 * THIGH.tgc_db_cm_mhz * SPEC.frequency_mhz * depth / 10,
                      SPEC.tgc_max_db)
    noise = 10 ** ((SPEC.noise_db + gain[_rows(femur + 6.0, 59.0)]) / 20)
    ratio = shadow.mean(axis=1) / noise  # a Rayleigh noise envelope: 0.886 × its rms
    assert np.median(ratio) == pytest.approx(math.sqrt(math.pi) / 2, rel=0.25)
    img = log_compress(env)
    above = img[_rows(femur - 8.0, femur - 2.0), cols].mean()
    below = img[_rows(femur + 3.0, femur + 10.0), cols].mean()
    cortex = img[_rows(femur - 1.0, femur + 1.0), cols].max(axis=0)
    assert np.median(cortex) >= 200  # the cortex: the brightest echo of the frame
    assert below < above - 25  # the acoustic shadow (25 grey levels ≈ 5 dB … the floor)


def test_reverberation_where_the_face_touches_no_skin():
    # the probe turned 8° on the thigh: one end of the face lifts off the skin
    env, truth, ind = render_envelope(THIGH, skin_pose(THIGH, 0.0, force_n=1.0, tilt_deg=8.0))
    air = np.flatnonzero(ind == 0)
    assert 10 < len(air) < SPEC.columns - 10
    assert np.isnan(truth["subcutaneous fat top"][air]).all()
    prof = 20 * np.log10(env[: _rows(0, 15.0).stop, air].mean(axis=1))
    assert prof.max() > -30  # bright bands, not a black column
    spec = np.abs(np.fft.rfft(prof - prof.mean()))
    freq = np.fft.rfftfreq(len(prof), DZ)
    assert freq[np.argmax(spec[1:]) + 1] == pytest.approx(1 / 1.5, rel=0.1)  # 1.5 mm apart


# --- the thigh's anatomy ---------------------------------------------------------------------

def test_the_thigh_has_its_layers_in_order(thigh_frame):
    _, truth, _ = thigh_frame
    keys = ["skin top", "subcutaneous fat top", "fascia lata top", "rectus femoris top",
            "central aponeurosis top", "central aponeurosis bottom", "deep aponeurosis top",
            "vastus intermedius top", "femur top"]
    depths = [truth[k][C] for k in keys]
    assert depths == sorted(depths) and np.isfinite(depths).all()
    # the rectus femoris ends at the deep aponeurosis, not at its central one
    assert truth["rectus femoris bottom"][C] == pytest.approx(truth["deep aponeurosis top"][C])
    # the vastus intermedius lies on the femur
    assert truth["vastus intermedius bottom"][C] == pytest.approx(truth["femur top"][C])
    assert "femur bottom" not in truth  # nothing behind the bone is seen


@pytest.mark.parametrize("s", [-30.0, 20.0])
def test_the_vastus_intermedius_lies_on_the_femur_and_ends_beside_it(s):
    """Anatomy: the VI arises from the femoral shaft and lies on it; beside the bone the
    vastus lateralis and medialis lie deep to the aponeurosis. Probe over either side of the
    femur: wherever a column meets the bone, the VI reaches it (its bottom is the bone's
    surface) from the deep aponeurosis; a column that misses the bone by more than a few mm
    has no VI (the old twin's VI was a 30 mm slab across the whole image, ending in plain
    muscle)."""
    _, truth, _ = render_envelope(THIGH, skin_pose(THIGH, s))
    femur = truth["femur top"]
    top, bottom = truth["vastus intermedius top"], truth["vastus intermedius bottom"]
    on_bone = np.flatnonzero(np.isfinite(femur))
    assert on_bone.size > 60
    # (a column that meets the bone below its widest point meets the vastus lying there)
    inner = on_bone[(on_bone >= on_bone[0] + int(2.0 / DX)) | (on_bone[0] == 0)]
    inner = inner[(inner <= on_bone[-1] - int(2.0 / DX)) | (on_bone[-1] == SPEC.columns - 1)]
    assert np.allclose(bottom[inner], femur[inner])
    vi = on_bone[np.isfinite(bottom[on_bone])]
    assert np.allclose(bottom[vi], femur[vi])
    apo = truth["deep aponeurosis bottom"]
    assert (top[inner] >= apo[inner] - 1e-9).all()
    apex = on_bone[np.argmin(femur[on_bone])]
    assert top[apex] == pytest.approx(apo[apex])
    # beside the bone: VI only within a few mm of its side (the septum), none beyond
    side = on_bone[0] if on_bone[0] > 0 else on_bone[-1]
    step = -1 if on_bone[0] > 0 else 1
    far = np.arange(side + step * int(8.0 / DX), -1 if step < 0 else SPEC.columns, step)
    assert far.size > 10 and np.isnan(top[far]).all()


def test_beside_the_femur_the_vastus_intermedius_ends_in_a_septum():
    """Probe over the femur's top: beside each side of the bone the VI's deep border is a
    septum rising from the bone's side to the deep aponeurosis — columns just beside the bone
    see the VI end against muscle, the nearer the bone the deeper."""
    _, truth, _ = render_envelope(THIGH, skin_pose(THIGH, THIGH_FEMUR_S_MM))
    femur, bottom = truth["femur top"], truth["vastus intermedius bottom"]
    apo = truth["deep aponeurosis bottom"]
    on_bone = np.flatnonzero(np.isfinite(femur))
    for side, step in ((on_bone[0], -1), (on_bone[-1], 1)):
        beside = side + step * np.arange(1, int(2.0 / DX))
        assert np.isfinite(bottom[beside]).all()
        assert (bottom[beside] > apo[beside] + 10.0).all()  # deep: the septum's foot
        assert (bottom[beside] < femur[side] + 1.0).all()
        assert np.all(np.diff(bottom[beside]) < 0)  # rising away from the bone


def test_along_the_sweep_the_rectus_femoris_is_a_spindle_that_ends_inside_it():
    ss = np.linspace(*SWEEP_S_MM, 13)
    rf, fat = [], []
    for s in ss:
        _, truth, _ = render_envelope(THIGH, skin_pose(THIGH, float(s)))
        top, bot = truth["rectus femoris top"][C], truth.get("rectus femoris bottom")
        rf.append(bot[C] - top if bot is not None and np.isfinite(top) else 0.0)
        fat.append(truth["subcutaneous fat bottom"][C] - truth["subcutaneous fat top"][C])
    rf = np.nan_to_num(np.array(rf))
    assert rf[0] == 0.0 and rf[-1] == 0.0  # beyond both of its ends
    inside = (ss > THIGH_RF_CENTRE_MM - THIGH_RF_HALF_MM) & (ss < THIGH_RF_CENTRE_MM
                                                             + THIGH_RF_HALF_MM)
    assert (rf[inside] > 2.0).all()
    peak = int(np.argmax(rf))
    assert 0 < peak < len(ss) - 1 and rf.max() > 12.0
    assert np.ptp(fat) > 3.0  # the fat's thickness varies along the thigh


def test_the_fascia_is_bright_only_where_the_beam_meets_it_square_on():
    """Anisotropy: the probe rocked on the skin; the fascia's echo at the frame's centre is
    brightest where the fascia runs square to the beam (level in the image) and at least
    6 dB dimmer 8° and more off that."""
    seen = []
    for tilt in np.arange(-14.0, 14.1, 2.0):
        env, truth, _ = render_envelope(THIGH, skin_pose(THIGH, THIGH_RF_CENTRE_MM,
                                                         tilt_deg=float(tilt)))
        cols = slice(C - 6, C + 6)
        top = truth["fascia lata top"]
        f = _med(truth, "fascia lata top", cols)
        level = math.degrees(math.atan(np.polyfit(np.arange(C - 10, C + 10) * DX,
                                                  top[C - 10:C + 10], 1)[0]))
        band = env[_rows(f - 0.6, f + 1.6), cols]
        seen.append((abs(level), 20 * np.log10(band.mean(axis=1).max())))
    off, db = np.array(seen).T
    assert off.min() < 2.0 and (off >= 8.0).any()
    assert db[off < 2.0].min() > db[off >= 8.0].max() + 6.0


def _orientation_deg(img: np.ndarray) -> float:
    """The dominant direction of the streaks in an image region (degrees from the rows, +
    going deeper to the right), from the structure tensor of the region smoothed over the
    speckle's grain (2 px), in physical units."""
    g = ndimage.gaussian_filter(img.astype(float), 2.0)
    gy, gx = np.gradient(g, DZ, DX)
    jxx, jyy, jxy = (gx * gx).mean(), (gy * gy).mean(), (gx * gy).mean()
    across = math.degrees(0.5 * math.atan2(2 * jxy, jxx - jyy))  # the gradients' direction
    return across - 90.0 if across > 0 else across + 90.0


def test_muscles_carry_oblique_striations(thigh_frame):
    env, truth, _ = thigh_frame
    img = 20 * np.log10(env)
    cols = slice(48, 144)
    rf = img[_rows(_med(truth, "rectus femoris top") + 0.6,
                   _med(truth, "central aponeurosis top") - 0.6), cols]
    vi = img[_rows(_med(truth, "vastus intermedius top") + 0.6,
                   _med(truth, "vastus intermedius top") + 9.0), cols]
    # textured muscle: more spread than plain speckle, and streaks at each muscle's angle
    assert log_sd_db(10 ** (rf / 20)) > RAYLEIGH_LOG_SD_DB + 0.4
    assert _orientation_deg(rf) == pytest.approx(MUSCLE_RF.streak_deg, abs=6.0)
    assert _orientation_deg(vi) == pytest.approx(MUSCLE_VI.streak_deg, abs=6.0)


# --- compression -----------------------------------------------------------------------------

def test_fat_strains_at_least_twice_as_much_as_muscle_at_the_same_force():
    (f1, m1), (f5, m5) = (fat_and_rf_thickness_mm(THIGH, f, C) for f in (1.0, 5.0))
    fat_strain, muscle_strain = (f1 - f5) / f1, (m1 - m5) / m1
    assert muscle_strain > 0.005
    assert fat_strain >= 2.0 * muscle_strain


def test_a_steep_layer_is_left_by_whichever_edge_the_line_crosses():
    """A layer whose top rises steeply along the skin (a septum) is left through its top by a
    line running toward the rise: the renderer paints the line's first stay in it (a plain
    layer's rule, its first crossing of the top and of the bottom, would run on to the
    bottom)."""
    from sarco_gui.devices.sim.phantoms import Layer, Profile  # noqa: PLC0415
    from sarco_gui.devices.sim.ultrasound import _layer_run, _layer_span  # noqa: PLC0415

    top = Profile((-10.0, 0.0, 4.0, 10.0), (5.0, 5.0, 30.0, 30.0))
    t = np.arange(0.0, 51.0)[None, :]  # knots 1 mm apart along one line
    s_k, n_k = -10.0 + 0.5 * t, t
    steep = Layer(MUSCLE_VI, top, 40.0, steep=True)
    t_in, t_out, k_in, k_out = (v[0] for v in _layer_run(steep, s_k, n_k, 1.0))
    assert t_in == pytest.approx(5.0) and k_in == 0
    assert 20.0 < t_out < 28.0 and k_out == 0  # out through the top, before it reaches 30
    plain = _layer_span(dataclasses.replace(steep, steep=False), s_k, n_k, 1.0)
    assert plain[1][0] == pytest.approx(40.0)  # the plain rule: on to the bottom


def test_beside_the_femur_each_septum_is_a_thin_sheet_of_fascia_seen_along_the_beam():
    """Anatomy: the VI is wrapped in its epimysium and the vasti are separated from it by
    fascial planes, hyperechoic lines in transverse images. Each septum is a 0.3 mm sheet of
    the RF's epimysium's tissue (no brighter) just outside the VI: probe over either side of
    the femur, a few columns pass it nearly along it, for mm, ending where the VI starts;
    and it echoes more than the vastus beside it."""
    from sarco_gui.devices.sim.phantoms import EPIMYSIUM, SEPTUM  # noqa: PLC0415

    assert (SEPTUM.echo, SEPTUM.interface, SEPTUM.speed_m_s) == (
        EPIMYSIUM.echo, EPIMYSIUM.interface, EPIMYSIUM.speed_m_s)
    bright = []
    for s, step in ((-20.0, -1), (8.0, 1)):  # medial: the vastus at lower columns
        env, truth, _ = render_envelope(THIGH, skin_pose(THIGH, s))
        top, bot = truth["intermuscular septum top"], truth["intermuscular septum bottom"]
        vi_top = truth["vastus intermedius top"]
        seen = np.flatnonzero(np.isfinite(top) & np.isfinite(bot))
        assert 2 <= seen.size <= 12  # a thin sheet: ≤ 2.4 mm of columns
        assert (bot[seen] - top[seen]).max() > 5.0  # passed nearly along its length
        both = seen[np.isfinite(vi_top[seen])]  # it lies outside the VI, ending at its edge
        assert both.size and np.allclose(bot[both], vi_top[both], atol=0.1)
        c = seen[np.argmax(bot[seen] - top[seen])]
        rows = _rows(top[c] + 0.5, bot[c] - 0.5)
        away = c + step * int(3.0 / DX)  # the vastus beside it, at the same depths
        bright.append(float(np.mean(env[rows, c])) / float(np.mean(env[rows, away])))
    assert min(bright) > 1.3, bright
