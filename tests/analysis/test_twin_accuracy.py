"""The scanner-frame measurement against the B-mode twin v2's displayed truth (issue 12):
a short sweep, a regression guard for benchmarks/measure_twin.py (whose targets are not all
met yet: see its output)."""

import warnings

import numpy as np
import pytest

from sarco_gui.analysis.layers import analyse, site_lines
from sarco_gui.devices.sim.phantoms import get_model
from sarco_gui.devices.sim.ultrasound import ProbeSpec, render_frame, skin_pose

TOL_MM = 0.1


def _sites(phantom, where):
    model, spec = get_model(phantom), ProbeSpec()
    rng = np.random.default_rng(0)
    for s in where:
        img, truth, _ = render_frame(model, skin_pose(model, float(s)), spec, rng)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            a = analyse(img, spec.spacing_mm, scan_subject=phantom)
        yield truth, spec, {sl.site: sl for sl in site_lines(a, phantom)}


def _thickness(sl, spec):
    return (sl.p2_px[1] - sl.p1_px[1]) * spec.spacing_mm[0]


@pytest.mark.parametrize("site", ["bean curd 3 mm", "bean curd 5 mm"])
def test_bean_curd_sites_near_the_corner(site):
    good = 0
    where = (15.0, 20.0, 25.0, 30.0)
    for truth, spec, found in _sites("bean-curd", where):
        sl = found.get(site)
        assert sl is not None, "the corner is in view: the site must be found"
        c = int(round(sl.p1_px[0]))
        t = truth["bean curd bottom"][c] - truth["bean curd top"][c]
        assert np.isfinite(t), "the site lies on the block"
        good += abs(_thickness(sl, spec) - t) <= TOL_MM
    assert good >= 3


def test_bean_curd_corner_found_within_1_5_mm():
    for truth, spec, found in _sites("bean-curd", (12.5, 22.5, 32.5)):
        end = np.flatnonzero(np.isfinite(truth["bean curd top"]))[-1]
        x = found["bean curd 1 mm"].p1_px[0]
        corner = x + 1.0 / spec.spacing_mm[1]
        assert abs(corner - end) <= 1.5 / spec.spacing_mm[1]


def test_thigh_fat_within_tolerance():
    good = n = 0
    for truth, spec, found in _sites("thigh", (-20.0, -8.0, 0.0, 10.0)):
        sl = found.get("subcutaneous fat")
        n += 1
        if sl is None:
            continue
        c = int(round(sl.p1_px[0]))
        t = truth["subcutaneous fat bottom"][c] - truth["subcutaneous fat top"][c]
        good += abs(_thickness(sl, spec) - t) <= TOL_MM
    assert good >= 2, f"{good} of {n}"


def test_the_skin_line_is_followed_wherever_the_face_touches_the_skin():
    """The skin's echo lies under the probe face: it is judged against the tissue below it
    only, so it is kept over the whole contact (the panorama's fat outline needs it across
    the frame), its lower edge where the twin's fat begins."""
    model, spec = get_model("thigh"), ProbeSpec()
    rng = np.random.default_rng(3)
    for s in (-20.0, 5.0, 25.0):
        img, truth, _ = render_frame(model, skin_pose(model, s), spec, rng)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            a = analyse(img, spec.spacing_mm, scan_subject="thigh")
        skin = a.line("skin")
        want = truth["subcutaneous fat top"] / spec.spacing_mm[0] - 0.5  # rows
        contact = np.isfinite(want)
        seen = np.isfinite(skin.bottom) & contact
        assert seen.sum() >= 0.9 * contact.sum(), f"s = {s}: {seen.sum()} of {contact.sum()}"
        err_mm = np.abs(skin.bottom[seen] - want[seen]) * spec.spacing_mm[0]
        assert np.median(err_mm) <= 0.1


def test_the_bone_is_found_down_its_sides():
    """The femur's cortex curves down its sides, steeper than the course a line is followed
    along: it is traced while its echo has a shadow under it, over nearly all of the columns
    that meet the bone (layers 1.1 found it only over the apex), its top edge where the
    twin's bone begins."""
    model, spec = get_model("thigh"), ProbeSpec()
    rng = np.random.default_rng(5)
    for s in (-6.0, 6.0):
        img, truth, _ = render_frame(model, skin_pose(model, s), spec, rng)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            a = analyse(img, spec.spacing_mm, scan_subject="thigh")
        bone = a.line("bone")
        assert bone is not None
        want = truth["femur top"] / spec.spacing_mm[0] - 0.5  # rows
        meets = np.isfinite(want)
        found = np.isfinite(bone.top)
        assert (found & ~meets).sum() <= 2  # not beyond the bone
        assert (found & meets).sum() >= 0.85 * meets.sum()
        err = (bone.top - want)[found & meets] * spec.spacing_mm[0]
        assert abs(np.median(err)) <= 0.05 and np.percentile(np.abs(err), 90) <= 0.5


def test_no_rectus_femoris_site_where_the_vasti_lie_under_the_fascia():
    """Beside the rectus femoris's lens the vasti lie under the fascia: the twin has no rectus
    femoris there, and the site is not found (it was the fascia → deep aponeurosis)."""
    for truth, _spec, found in _sites("thigh", (36.0, 40.0, 44.0)):
        assert "rectus femoris top" not in truth  # (the sweep's end: no lens in view)
        assert "rectus femoris" not in found


def test_rectus_femoris_site_where_it_lies_on_the_aponeurosis():
    """Between its own borders the rectus femoris lies on the deep aponeurosis: measured
    there, fascia → aponeurosis, against the twin's rectus femoris at that column. (layers
    1.5: all within 0.2 mm, 1.4 within 0.3; ≥ 3 of the 5 within 0.1 mm, 1.4 4 — at s = 1.5 mm
    it reads 0.11 mm thin instead of 0.01 thick, across the 61-frame sweep 24 of 41 instead of
    17 of 40.)"""
    good = 0
    where = (-1.5, 1.5, 4.5, 7.5, 10.5)
    for truth, spec, found in _sites("thigh", where):
        sl = found.get("rectus femoris")
        assert sl is not None, "the lens's border and its thickest part are in view"
        c = int(round(sl.p1_px[0]))
        t = truth["rectus femoris bottom"][c] - truth["rectus femoris top"][c]
        assert np.isfinite(t), "the site lies on the rectus femoris"
        assert abs(_thickness(sl, spec) - t) <= 0.2
        good += abs(_thickness(sl, spec) - t) <= TOL_MM
    assert good >= 3, f"{good} of {len(where)}"


def test_fat_where_a_straight_line_runs_from_the_skin_to_the_fascia():
    """Near the sweep's start the projection finds a straight line from the skin's echo at one
    end of the frame to the fascia at the other; it is not the fascia (it was taken for it,
    and the fat measured as 0.01 mm)."""
    for truth, spec, found in _sites("thigh", (-38.6, -43.5, -40.5, -33.0)):
        sl = found.get("subcutaneous fat")
        assert sl is not None
        c = int(round(sl.p1_px[0]))
        t = truth["subcutaneous fat bottom"][c] - truth["subcutaneous fat top"][c]
        assert abs(_thickness(sl, spec) - t) <= TOL_MM


def test_bean_curd_1_mm_site_ends_on_the_blocks_end_face():
    """1 mm from the corner a column leaves the block through its leaning end face, above its
    lower surface: the site ends there (it ended on the lower surface, 2 – 3 mm too long)."""
    for truth, spec, found in _sites("bean-curd", (7.5, 10.0, 12.5, 15.0)):
        sl = found["bean curd 1 mm"]
        c = int(round(sl.p1_px[0]))
        t = truth["bean curd bottom"][c] - truth["bean curd top"][c]
        assert abs(_thickness(sl, spec) - t) <= 0.5


def test_bean_curd_corner_found_within_a_column():
    """The block's end (its upper surface's): within a column of the twin's on most frames
    (it was 4 – 7 columns short where the end face leans)."""
    n = good = 0
    for truth, spec, found in _sites("bean-curd", (7.5, 10.0, 12.5, 15.0, 20.0, 25.0)):
        end = np.flatnonzero(np.isfinite(truth["bean curd top"]))[-1]
        corner = found["bean curd 1 mm"].p1_px[0] + 1.0 / spec.spacing_mm[1]
        n += 1
        good += abs(corner - end) <= 1.5
    assert good >= n - 1, f"{good} of {n}"


def test_the_fascia_is_followed_where_it_tilts_past_the_frame():
    """Poses of a thigh sweep (θ 4.5 and 7°: the fascia descends across the frame): the
    projections find a fan of straight lines through its left end, and the strongest is the
    fascia — taken first, a shallower one rising across it was trimmed to where it lay on the
    fascia (58 – 104 of 176 columns), and the panorama's fat outline ended there."""
    from sarco_gui.devices.sim.ultrasound import probe_pose

    model, spec = get_model("thigh"), ProbeSpec()
    for k, (th, r, psi) in enumerate(((4.5034, 44.0818, -10.9644), (7.0034, 44.3287, -12.0764))):
        img, truth, _ = render_frame(model, probe_pose(th, r, psi), spec,
                                     np.random.default_rng(11 + k))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            a = analyse(img, spec.spacing_mm, scan_subject="thigh")
        fascia = a.line("superficial aponeurosis")
        assert fascia is not None
        want = truth["fascia lata top"] / spec.spacing_mm[0] - 0.5
        meets = np.isfinite(want)
        found = np.isfinite(fascia.top) & meets
        assert found.sum() >= 0.85 * meets.sum(), (found.sum(), meets.sum())
        err = np.abs(fascia.top - want)[found] * spec.spacing_mm[0]
        assert np.median(err) <= 0.2


def test_the_rectus_femoris_is_found_where_its_borders_flatten_onto_a_tilted_aponeurosis():
    """layers 1.4: where the rectus femoris lies on the deep aponeurosis in the middle of the
    frame, its borders flatten onto the aponeurosis where it tilts up to the vasti's; the
    border's path (never flatter than atan(axial / lateral spacing), 37° here) met the tilted
    line more steeply than 45°, and 1.3 reported no site in these frames."""
    found = good = 0
    for truth, spec, sites in _sites("thigh", (-9.0, -3.0)):
        sl = sites.get("rectus femoris")
        if sl is None:
            continue
        found += 1
        c = int(round(sl.p1_px[0]))
        t = truth["rectus femoris bottom"][c] - truth["rectus femoris top"][c]
        good += abs(_thickness(sl, spec) - t) <= TOL_MM
    assert found == 2
    assert good >= 1


def test_vastus_intermedius_where_the_aponeurosis_descends_steeply_over_it():
    """layers 1.4: at the sweep's ends the VI is measured where the deep aponeurosis descends
    steeply (up to a row per column) toward the frame's side. Its edges smoothed along the
    rows mixed columns where it lies at other depths (the band widened, its lower edge deep);
    read along its own course, and its step edges halfway in intensity, the VI is within
    tolerance (1.3: 0.18 – 0.62 mm thin on every one of these frames)."""
    good = 0
    where = (-39.0, -36.0, -33.0, -27.0, -24.0, 9.0, 12.0, 15.0)
    for truth, spec, found in _sites("thigh", where):
        sl = found.get("vastus intermedius")
        assert sl is not None
        c = int(round(sl.p1_px[0]))
        t = truth["vastus intermedius bottom"][c] - truth["vastus intermedius top"][c]
        assert abs(_thickness(sl, spec) - t) <= 0.2
        good += abs(_thickness(sl, spec) - t) <= TOL_MM
    assert good >= 6, f"{good} of {len(where)}"


def test_bean_curd_surfaces_are_interfaces_where_their_echo_fades():
    """layers 1.4: a block's surface is an interface (the gel against the block), its edges
    both its echo's crest. Read as a band's outer echoes, where the surface's echo fades (the
    frame's far side, the block a short stretch beside the corner at the sweep's ends) the upper
    surface's lower edge ran on into the block's own bright scatter (1.3: the 3 mm site 0.43
    and 1.15 mm thin at s = −35 and 36.5 mm, the 5 mm site 0.65 and 2.6 mm thin at 35.3 and
    36.5 mm)."""
    where = (-35.0, -33.0, 35.3, 36.5)
    for truth, spec, found in _sites("bean-curd", where):
        for site, tol in (("bean curd 3 mm", TOL_MM), ("bean curd 5 mm", 0.3)):
            sl = found[site]
            c = int(round(sl.p1_px[0]))
            t = truth["bean curd bottom"][c] - truth["bean curd top"][c]
            assert abs(_thickness(sl, spec) - t) <= tol, site


def test_bean_curd_surfaces_at_their_step_where_the_crest_is_speckle():
    """layers 1.5: at the sweep's end (the block a short stretch at the frame's side, both
    surfaces tilted from the beam) neither surface's echo stands out, and each was followed
    along the brightest speckle near its course, 1 – 1.5 mm inside the block (1.4: the 5 mm
    site 1.3 – 2.5 mm thin at s = 37 – 40 mm, the 3 mm site 0.2 – 2.2 mm); now at the step of
    the block's scatter, or at the faint echo on the step."""
    where = (37.0, 38.0, 39.0, 40.0)
    good = 0
    for truth, spec, found in _sites("bean-curd", where):
        for site, tol in (("bean curd 3 mm", 0.2), ("bean curd 5 mm", 0.15)):
            sl = found[site]
            c = int(round(sl.p1_px[0]))
            t = truth["bean curd bottom"][c] - truth["bean curd top"][c]
            err = abs(_thickness(sl, spec) - t)
            assert err <= tol, (site, err)
            good += site == "bean curd 5 mm" and err <= TOL_MM
    assert good >= 3, f"{good} of {len(where)}"


def test_deep_aponeurosis_edges_at_its_steps_where_it_is_one_hump():
    """layers 1.5: where the deep aponeurosis runs level its scatter is one blurred hump with
    no echo at its interfaces, and both its edges were read on the crest — its lower edge (the
    VI's upper end) 0.15 – 0.3 mm shallow, its upper edge (the rectus femoris's lower end) deep
    (1.4: VI 0.13 – 0.23 mm thick at s = −7.5, 0, 3, 25.5 mm; rectus femoris 0.21 and 0.13 mm
    thick at −7.5 and 3 mm). Now each edge on the crest is the band's step."""
    where = (-7.5, 0.0, 3.0, 25.5)
    for s, (truth, spec, found) in zip(where, _sites("thigh", where), strict=True):
        for site in ("vastus intermedius", "rectus femoris"):
            sl = found.get(site)
            if site == "rectus femoris" and s > 20:
                continue  # (no lens over the aponeurosis there)
            assert sl is not None, (s, site)
            c = int(round(sl.p1_px[0]))
            t = truth[f"{site} bottom"][c] - truth[f"{site} top"][c]
            assert abs(_thickness(sl, spec) - t) <= TOL_MM, (s, site)


def test_the_fascia_is_not_a_straight_line_crossing_it():
    """layers 1.6: at the thigh's sweep's end (s = −45 mm) the first strong, long line below
    the skin was a straight line of another slope crossing the fascia (through it at one end,
    rising toward the skin at the other: not through the same end, so not taken for one of
    the fascia's fan), and the fascia itself, stronger, was picked as the deep aponeurosis —
    the VI measured from it, 11 mm thick. A line crossing the first one inside the frame is
    now one of its fan too: the strongest of them is the fascia."""
    (truth, spec, found), = _sites("thigh", (-45.0,))
    sl = found["vastus intermedius"]
    c = int(round(sl.p1_px[0]))
    t = truth["vastus intermedius bottom"][c] - truth["vastus intermedius top"][c]
    assert abs(_thickness(sl, spec) - t) <= TOL_MM
    fat = found["subcutaneous fat"]
    c = int(round(fat.p1_px[0]))
    t = truth["subcutaneous fat bottom"][c] - truth["subcutaneous fat top"][c]
    assert abs(_thickness(fat, spec) - t) <= TOL_MM
