"""The ultrasound twin: B-mode frames of the phantom's cross-section under the probe.

A 38 mm linear array at 7.5 MHz, image depth configurable (default 60 mm, 192 columns × 400
rows). Each column is an A-line along the probe axis into the tissue (docs/devices.md, "The
B-mode twin", has the physics, every number and its source):

- **Anatomy** comes from the model's layers, parallel to the skin (depths along its normal,
  :meth:`~sarco_gui.devices.sim.phantoms.Ellipse.surface_coords`), painted in order, and its
  bones; each A-line is cut into intervals of one tissue (:func:`_paint`).
- **Compression**: the probe's indentation (the force twin's contact law) is shared out as
  strain = stress / E, the stress falling with depth as under a strip load on a half-space:
  soft fat compresses 2.4 × as much as muscle at the same force (their moduli under a probe).
- **Speed of sound**: each tissue's own; the scanner maps echo time to depth at 1540 m/s, so
  the *displayed* depths differ from the physical ones (fat shows 6 % thicker, muscle 3 %
  thinner).
- **Speckle**: tissue-anchored scatterers (complex Gaussian, on cells of the skin
  coordinates: the same tissue gives the same speckle in every frame, and it moves with the
  tissue), each carried to its displayed depth, through the pulse's point-spread function
  (the analytic — baseband — form of a Gaussian-enveloped pulse: Gaussian along and across
  the beam), envelope detected: Rayleigh in a homogeneous region. Muscle and fat add their
  structure (fascicle bundles, lobules) and septa that echo coherently (oblique striations).
- **Specular echoes** at every boundary, their strength falling with the angle between the
  beam and the boundary's normal (anisotropy), beaded along the skin; the probe face's
  multiple of the strong ones at twice their depth.
- **Attenuation** per tissue (two-way, α · f), **time-gain compensation** (the model's
  setting, capped), the receiver's **noise floor** (amplified by the TGC: it fills the bone's
  acoustic shadow), and log compression to 8 bits.
- Columns of the face that touch no skin show the lens's **reverberation** (equally spaced,
  fading bands) while the rest is in contact; a probe wholly in air gives a black frame.

Every frame carries the ground truth per column: each tissue's boundaries at their displayed
depth and at their physical depth (:func:`render_frame`).

A target in a bath (a model with a ``medium``: the reference cylinder in water) is imaged across
the liquid instead (:func:`_render_bath`): anechoic water with the scanner's electronic noise,
the target's surface a specular echo whose strength falls with the angle between the beam and
the surface normal, ring-down and a probe–surface multiple below it, and the acoustic shadow
of a strongly attenuating solid.

The image sits where the device's *true* image-to-probe transform puts it
(``image_to_probe``, ``T_probe_image``, :mod:`sarco_gui.core.calibration`): each column is the
A-line through the pixel positions that transform gives, so its in-plane part (an offset along
the array or the axis, a turn about the image normal) moves and turns the A-lines. Its
out-of-plane part (an elevation offset, the two tilts) would only show on a target that varies
along z: every model here is extruded along z, so it changes nothing but a cos(tilt) of scale
(1.5 × 10⁻⁴ at 1°). The contact and the compression stay those of the real probe face: each
A-line is compressed by the indentation where it leaves the face.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter, gaussian_filter1d
from scipy.special import erf

from sarco_gui.config import SimUltrasoundConfig, UltrasoundConfig
from sarco_gui.core.calibration import NOMINAL_IMAGE_TO_PROBE, Rigid
from sarco_gui.core.kinematics import ProbePose, probe_pose
from sarco_gui.devices.sim.clock import SimClock
from sarco_gui.devices.sim.phantoms import Ellipse, Layer, Model, Profile, Tissue
from sarco_gui.devices.sim.tissue import ContactModel
from sarco_gui.devices.ultrasound import Delivery, StreamIn, UltrasoundFrame
from sarco_gui.vocabulary import DeviceKind

__all__ = ["ProbeSpec", "SimulatedUltrasound", "log_compress", "render_envelope", "render_frame",
           "skin_pose"]


@dataclass(frozen=True)
class ProbeSpec:
    """The linear array and the scanner's settings (docs/devices.md, "The B-mode twin", has
    the sources of the numbers).

    The pulse-echo point-spread function is a Gaussian-enveloped ``frequency_mhz`` pulse:
    its envelope has σ ``axial_sigma_mm`` along the beam and ``lateral_sigma_mm`` across it;
    the scanner converts echo time to depth at ``assumed_speed_m_s``; time-gain compensation
    adds 2 · (``tgc_db_cm_mhz``, or the model's own when None) · f dB per cm of displayed
    depth up to ``tgc_max_db``; the receiver's electronic noise is ``noise_db`` (rms, of full
    scale) before it; ``dynamic_range_db`` of log compression map to the 8-bit grey.
    """

    width_mm: float = 38.0
    depth_mm: float = 60.0
    columns: int = 192
    rows: int = 400
    fps: float = 30.0
    dynamic_range_db: float = 50.0
    # the slice's thickness: a Gaussian elevation profile, σ 0.6 mm (1.4 mm FWHM: a linear
    # array's lens focus); only a target that varies along z (a groove) sees it
    elevation_sigma_mm: float = 0.6
    frequency_mhz: float = 7.5
    axial_sigma_mm: float = 0.12
    lateral_sigma_mm: float = 0.36
    assumed_speed_m_s: float = 1540.0
    tgc_db_cm_mhz: float | None = None
    tgc_max_db: float = 80.0
    noise_db: float = -131.0

    @property
    def spacing_mm(self) -> tuple[float, float]:
        return self.depth_mm / self.rows, self.width_mm / self.columns


_STEP = 0.1  # mm: sampling of the undeformed A-lines (and the scatterers along them)
_KNOT = 20  # samples between the knots where the skin coordinates are computed exactly (2 mm)
_OVERSAMPLE = 3  # fine rows per image row, where the scatterers land before the pulse
_EPOCH_S = 1.7e9  # the twin's clock reads seconds since 1970, like a scanner's PC
# The compression: the stress under the probe's face (a strip load of the face's half-width
# on an elastic half-space) falls with depth z as (2β + sin 2β)/π, β = atan(a / z)
_HALF_FACE_MM = 19.0
_MAX_STRAIN = 0.7
# The reverberation of an A-line whose face touches no skin (the lens ringing against air):
# bands every 1.5 mm of displayed depth, the first −12 dB of full scale, −6 dB each
_AIR_REVERB = (1.5, 0.25, 0.5)
_FACE_REFLECTION = 0.3  # what the probe face sends back of a strong echo (its multiples)
_DIFFUSE = 0.08  # the specular echo's share that does not depend on the angle


@dataclass(frozen=True)
class _ALines:
    """Each column's A-line in the scan plane (robot mm): it crosses the probe face's line at
    (fx, fy), ``y0`` image mm down the column, and runs into the scene along the unit vector
    −(ax, ay); one image mm down the column is ``k`` mm of the scene (cos of the tilts). Its
    pixel at image depth y is at robot z = ``z0 + dz_dy · y`` (the out-of-plane part)."""

    fx: np.ndarray
    fy: np.ndarray
    ax: float
    ay: float
    y0: np.ndarray
    k: float
    z0: np.ndarray
    dz_dy: float

    def scene_depth(self, rows_mm: np.ndarray) -> np.ndarray:
        """(rows, columns): how far beyond the face, along the A-line, each pixel looks."""
        return (rows_mm[:, None] - self.y0[None, :]) * self.k


def _a_lines(pose: ProbePose, spec: ProbeSpec, image_to_probe: Rigid, shift_xy) -> _ALines:
    """The columns' A-lines for the image at ``image_to_probe`` (in the probe's x–y plane:
    the scene is uniform along z). The nominal transform gives the lines of the face points,
    along the probe axis, exactly (the same floating-point numbers)."""
    T = image_to_probe.matrix()
    (r00, r01, t0), (r10, r11, t1) = T[0, [0, 1, 3]], T[1, [0, 1, 3]]
    ax, ay = pose.axis
    ux, uy = pose.across
    lat = (np.arange(spec.columns) + 0.5 - spec.columns / 2) * spec.spacing_mm[1]
    y0 = -(r10 * lat + t1) / r11  # image depth where each column crosses the face's line
    u = r00 * lat + r01 * y0 + t0  # there, the position along the array
    k = math.hypot(r01, r11)
    dx, dy = (r01 * ux + r11 * ax) / k, (r01 * uy + r11 * ay) / k  # into the scene
    (r20, r21, t2) = T[2, [0, 1, 3]]
    return _ALines(pose.x_mm + u * ux - shift_xy[0], pose.y_mm + u * uy - shift_xy[1],
                   -dx, -dy, y0, k, pose.z_mm + r20 * lat + t2, float(r21))


def skin_pose(model: Model, s_mm: float, force_n: float = 2.5, tilt_deg: float = 0.0
              ) -> ProbePose:
    """The probe's pose normal to the skin at arc position ``s_mm`` along the outline
    (:meth:`~sarco_gui.devices.sim.phantoms.Ellipse.surface_coords`), turned by
    ``tilt_deg`` about the image normal, pressed in as far as the contact law gives
    ``force_n`` at rest (:class:`~sarco_gui.devices.sim.tissue.ContactModel`)."""
    x, y, nx, ny = model.outline.surface_point(s_mm)
    d = ContactModel(model.surface).indentation_for(force_n)
    fx, fy = float(x - d * nx), float(y - d * ny)
    axis = math.degrees(math.atan2(nx, ny)) + tilt_deg
    th = math.degrees(math.atan2(fx, fy))
    return probe_pose(th, math.hypot(fx, fy), axis - th)


def render_frame(model: Model, pose: ProbePose, spec: ProbeSpec = ProbeSpec(), rng=None,
                 shift_xy=(0.0, 0.0), image_to_probe: Rigid = NOMINAL_IMAGE_TO_PROBE
                 ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """Render one frame with the image at ``image_to_probe`` (``T_probe_image``: the
    device's true one). Returns (uint8 image rows × columns, truth boundaries in image mm
    per column, indentation per column in mm).

    The truth maps ``"<tissue> top"`` / ``"<tissue> bottom"`` to the *displayed* depth of
    the first boundary into / out of that tissue in each column (where an image
    measurement should find it: echo time at the scanner's 1540 m/s), NaN where the column
    does not cross it; ``"<tissue> top (physical)"`` / ``"... bottom (physical)"`` to where
    the boundary physically is along the column (image mm), under the probe's compression.
    """
    if model.medium is not None:
        rng = np.random.default_rng(0) if rng is None else rng
        return _render_bath(model, _a_lines(pose, spec, image_to_probe, shift_xy), spec, rng)
    env, truth, delta = render_envelope(model, pose, spec, rng, shift_xy, image_to_probe)
    return log_compress(env, spec), truth, delta


def log_compress(envelope: np.ndarray, spec: ProbeSpec = ProbeSpec()) -> np.ndarray:
    """The scanner's display: ``dynamic_range_db`` of 20 log10(envelope) (full scale 1)
    mapped to 0 … 255."""
    db = 20.0 * np.log10(np.maximum(envelope, 1e-7))
    return np.clip(255.0 * (db + spec.dynamic_range_db) / spec.dynamic_range_db + 0.5,
                   0, 255).astype(np.uint8)


def render_envelope(model: Model, pose: ProbePose, spec: ProbeSpec = ProbeSpec(), rng=None,
                    shift_xy=(0.0, 0.0), image_to_probe: Rigid = NOMINAL_IMAGE_TO_PROBE
                    ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """:func:`render_frame` before log compression: the detected envelope after time-gain
    compensation (float32, full scale 1), the truth and the indentation. ``rng`` draws the
    receiver's noise (the tissue's scatterers are its own: the same tissue gives the same
    speckle from frame to frame)."""
    rng = np.random.default_rng(0) if rng is None else rng
    lines = _a_lines(pose, spec, image_to_probe, shift_xy)
    if model.medium is not None:  # the bath's frame is its own (8-bit): its envelope back
        img, truth, delta = _render_bath(model, lines, spec, rng)
        env = 10.0 ** ((img.astype(np.float32) * spec.dynamic_range_db / 255.0
                        - spec.dynamic_range_db) / 20.0)
        return np.where(img > 0, env, 0.0).astype(np.float32), truth, delta
    ax, ay = lines.ax, lines.ay
    fx, fy = lines.fx, lines.fy
    ol = model.outline
    inside = ol.inside(fx, fy)
    out_s = ol.ray_hit(fx, fy, ax, ay)  # from inside: distance out to the surface
    in_s = ol.ray_hit(fx, fy, -ax, -ay)  # from outside: gap down to the surface
    delta = np.where(inside, out_s, -in_s)  # local indentation (negative: air gap)
    contact = np.isfinite(delta) & (delta > 0)
    delta = np.where(contact, delta, 0.0)
    if not contact.any():  # probe in the air: nothing comes back
        return np.zeros((spec.rows, spec.columns), np.float32), {}, delta
    env, truth = _render_tissue(model, lines, spec, rng, delta, contact)
    return env, truth, delta


# --- the tissue's B-mode ---------------------------------------------------------------------

@dataclass
class _Paint:
    """Each column's A-line cut into intervals of one tissue: ``edges`` (C, M + 1) their
    distances along the undeformed A-line (mm, sorted, the last the A-line's end), ``label``
    (C, M) the tissue index of each, and for each inner edge what made it: ``kind`` 0 the
    layer's top, 1 its bottom, 2 the end of its range along the skin, 3 a bone's surface,
    ``owner`` the layer or bone index (−1: none)."""

    edges: np.ndarray
    label: np.ndarray
    kind: np.ndarray
    owner: np.ndarray


def _is_bone(tissues: list[Tissue], model: Model) -> np.ndarray:
    bones = {id(t) for _, t in model.bones}
    return np.array([id(t) in bones for t in tissues])


def _tissue_list(model: Model) -> tuple[list[Tissue], list[Layer]]:
    layers = list(model.all_layers())
    return [model.surface] + [la.tissue for la in layers] + [t for _, t in model.bones], layers


def _render_tissue(model: Model, lines: _ALines, spec: ProbeSpec, rng, delta: np.ndarray,
                   contact: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Scatterers along each A-line through the compressed, speed-of-sound-mapped tissue,
    the pulse's point-spread function, specular echoes at the boundaries, attenuation,
    noise and time-gain compensation: see the module docstring.

    The A-lines are cut into intervals of one tissue (:func:`_paint`); what is constant in
    an interval (its compliance, slowness, attenuation) is integrated there in closed form
    — the compressed length of [a, ℓ) is (ℓ − a) − σ κ (W(ℓ) − W(a)), W the integral of the
    stress's fall with depth — and only the samples the image shows are made: not beyond
    the image's depth, a bone's first 3 mm or an air gap, nor where the face touches no skin.
    """
    C, R = spec.columns, spec.rows
    dz = spec.spacing_mm[0]
    f = spec.frequency_mhz
    tissues, layers = _tissue_list(model)
    prop = _properties(tuple(tissues), spec.assumed_speed_m_s)
    ax, ay = lines.ax, lines.ay
    sx, sy = lines.fx + delta * ax, lines.fy + delta * ay  # undeformed surface point
    # the A-lines' length: the deepest displayed depth, with room for slower tissue
    y_need = (spec.depth_mm - float(lines.y0.min())) * lines.k
    n0 = int(math.ceil((y_need * 1.12 + 2.0) / _STEP / _KNOT)) * _KNOT
    nk = n0 // _KNOT + 1
    length = n0 * _STEP
    lk = np.arange(nk) * (_KNOT * _STEP)
    kx, ky = sx[:, None] - lk[None, :] * ax, sy[:, None] - lk[None, :] * ay
    s_k, n_k = model.outline.surface_coords(kx, ky)  # (C, nk) skin coordinates at the knots
    paint = _paint(model, layers, len(tissues), s_k, n_k, sx, sy, ax, ay, length)
    lab = paint.label
    M = lab.shape[1]
    # the intervals' compressed lengths, displayed depths and two-way losses
    wgrid = _stress_integral(n0)
    ea, eb = paint.edges[:, :-1], paint.edges[:, 1:]
    wa = np.interp(ea, np.arange(n0 + 1) * _STEP, wgrid)
    wb = np.interp(eb, np.arange(n0 + 1) * _STEP, wgrid)
    kap = prop.compliance[lab]
    sigma = delta / np.maximum((kap * (wb - wa)).sum(axis=1), 1e-12)  # kPa at the face
    sk = np.minimum(sigma[:, None] * kap, _MAX_STRAIN)  # strain per unit of the stress's fall
    plen = (eb - ea) - sk * (wb - wa)
    q = prop.slowness[lab]
    al = prop.atten[lab] * (2.0 * f / 10.0)  # two-way dB per mm: dB/cm/MHz × MHz / 10
    p_a = np.cumsum(plen, axis=1) - plen
    y_a = np.cumsum(q * plen, axis=1) - q * plen
    l_a = np.cumsum(al * plen, axis=1) - al * plen
    opaque = (prop.air > 0) | _is_bone(tissues, model)
    truth = _truth(tissues, paint, (y_a, y_a + q * plen), (p_a, p_a + plen), lines, contact,
                   opaque)
    # the samples: ℓ_i = i · step in each interval, up to the image's depth
    va = ea - sk * wa  # v = ℓ − sk W(ℓ): compressed length = v − v_a
    k1, k2 = y_a - q * va, l_a - al * va
    y_max = (spec.depth_mm + 4 * spec.axial_sigma_mm - lines.y0) * lines.k
    stop = np.where(y_a + q * plen > y_max[:, None],
                    ea + (eb - ea) * np.clip((y_max[:, None] - y_a) / np.maximum(
                        q * plen, 1e-9), 0.0, 1.0), eb)
    after = np.cumsum(opaque[lab], axis=1) - opaque[lab] > 0  # past the first opaque one
    stop = np.where(opaque[lab], np.minimum(stop, ea + 3.0), stop)
    stop = np.where(after | (prop.air[lab] > 0) | ~contact[:, None], ea, stop)
    i0 = np.ceil(ea / _STEP - 1e-9).astype(np.int64)
    counts = np.maximum(np.ceil(stop / _STEP - 1e-9).astype(np.int64) - i0, 0).ravel()
    f32 = np.float32

    def per_sample(x):  # an interval's value at each of its samples
        return np.repeat(np.ascontiguousarray(x, dtype=f32).ravel(), counts)
    first = np.cumsum(counts) - counts
    li = (np.repeat(i0.ravel() - first, counts) + np.arange(counts.sum())).astype(np.int32)
    v = li.astype(f32) * f32(_STEP) - per_sample(sk) * wgrid.astype(f32)[li]
    # the amplitude: echo × e^(−two-way loss) (× √(fine rows per sample): the unit-energy
    # pulse keeps E|field|² = echo²); the fine row: the displayed depth in the image
    nf = R * _OVERSAMPLE
    inv = _OVERSAMPLE / dz
    ln = math.log(10.0) / 20.0
    with np.errstate(divide="ignore"):
        log_echo = np.log(prop.echo[lab] * math.sqrt(_STEP * _OVERSAMPLE / dz))
    amp = np.exp(per_sample(log_echo - ln * k2) - per_sample(ln * al) * v)
    rowf = per_sample((k1 / lines.k + lines.y0[:, None]) * inv) + per_sample(
        q * (inv / lines.k)) * v
    labv = np.repeat(lab.ravel(), counts)
    col = np.repeat(np.repeat(np.arange(C, dtype=np.int32), M), counts)
    kb = col * nk + li // _KNOT
    fr = (li % _KNOT).astype(f32) * f32(1.0 / _KNOT)
    sf, nf_ = s_k.astype(f32).ravel(), n_k.astype(f32).ravel()
    dsf = np.diff(sf, append=sf[-1:])
    dnf = np.diff(nf_, append=nf_[-1:])
    s_v = sf[kb] + dsf[kb] * fr
    n_v = nf_[kb] + dnf[kb] * fr
    scat = _scatter_amplitude(prop, labv, s_v, n_v) * amp
    # onto the fine rows at their displayed depth
    row = np.floor(rowf).astype(np.int32)
    ok = (row >= 0) & (row < nf)
    flat = (col * nf + row)[ok]
    sc = scat[ok]
    fine = (np.bincount(flat, sc.real, C * nf) + 1j * np.bincount(flat, sc.imag, C * nf))
    field = _axial_psf(fine.reshape(C, nf).astype(np.complex64), spec)  # (C, R)
    # specular echoes at the boundaries (and the face's multiples of them), reverberation
    # where the face touches no skin
    _specular(field, model, tissues, layers, prop, paint, s_k, n_k, y_a, l_a, lines,
              (sx, sy), contact, spec)
    if not contact.all():
        _air_reverb(field, ~contact, spec)
    field = _lateral_psf(field, spec)
    field += _noise(rng, spec)
    rows_mm = (np.arange(R) + 0.5) * dz
    tgc = spec.tgc_db_cm_mhz if spec.tgc_db_cm_mhz is not None else model.tgc_db_cm_mhz
    gain_db = np.minimum(2.0 * tgc * f * rows_mm / 10.0, spec.tgc_max_db)
    env = np.abs(field).T * (10.0 ** (gain_db / 20.0)).astype(np.float32)[:, None]
    return env.astype(np.float32), truth


@functools.lru_cache(maxsize=8)
def _stress_integral(n0: int) -> np.ndarray:
    """W(ℓ) = ∫₀^ℓ w, at ℓ = i · step (i = 0 … n0): w(z) = (2β + sin 2β)/π, β = atan(a/z),
    the vertical stress under the middle of a uniform strip load of half-width a on an
    elastic half-space, relative to the load (``_HALF_FACE_MM``)."""
    z = (np.arange(n0) + 0.5) * _STEP
    beta = np.arctan(_HALF_FACE_MM / z)
    w = (2 * beta + np.sin(2 * beta)) / math.pi
    return np.concatenate([[0.0], np.cumsum(w) * _STEP])


@dataclass(frozen=True)
class _Props:
    """The tissues' properties as arrays indexed by tissue index (float32)."""

    compliance: np.ndarray  # 1 / E (1/kPa), 0 for the rigid
    slowness: np.ndarray  # c0 / c
    atten: np.ndarray  # dB/cm/MHz, one way
    echo: np.ndarray
    air: np.ndarray  # 1 where nothing passes
    tex_base: np.ndarray  # where its structure starts in the tables (the neutral row: none)
    tex_row: np.ndarray  # a table row's length, 0 for the neutral row
    shear: np.ndarray  # tan of the striations' angle to the skin
    interface: np.ndarray
    specular_deg: np.ndarray


_FAMILIES = {"": 0, "muscle": 1, "fat": 2}


@functools.lru_cache(maxsize=32)
def _properties(tissues: tuple, c0: float) -> _Props:
    f32 = functools.partial(np.array, dtype=np.float32)
    return _Props(
        compliance=f32([0.0 if (t.air or not math.isfinite(t.youngs_kpa)) else 1.0 / t.youngs_kpa
                        for t in tissues]),
        slowness=f32([1.0 if t.air else c0 / t.speed_m_s for t in tissues]),
        atten=f32([0.0 if t.air else t.atten_db_cm_mhz for t in tissues]),
        echo=f32([0.0 if t.air else t.echo for t in tissues]),
        air=np.array([1 if t.air else 0 for t in tissues], np.int8),
        tex_base=np.array([(_FAMILIES[t.texture] - 1) * _TEX_W * _CELL_H if t.texture
                           else 2 * _TEX_W * _CELL_H for t in tissues], np.int32),
        tex_row=np.array([_CELL_H if t.texture else 0 for t in tissues], np.int32),
        shear=f32([math.tan(math.radians(t.streak_deg)) for t in tissues]),
        interface=f32([t.interface for t in tissues]),
        specular_deg=f32([t.specular_deg for t in tissues]))


def _first_up(f: np.ndarray, h: float) -> np.ndarray:
    """Where along each row the knot values ``f`` (spaced ``h``) first reach 0 from below,
    linearly between knots; 0 where they start at or above it, inf where they never do."""
    up = f >= 0.0
    i = np.argmax(up, axis=1)
    rows = np.arange(f.shape[0])
    a, b = f[rows, np.maximum(i - 1, 0)], f[rows, i]
    t = np.where(i > 0, (i - 1) + a / np.where(a != b, a - b, 1.0), 0.0)
    return np.where(up.any(axis=1), t * h, np.inf)


def _paint(model: Model, layers: list[Layer], n_tissues: int, s_k, n_k, sx, sy, ax, ay,
           length: float) -> _Paint:
    """The A-lines cut at every layer's and bone's edges, later layers painted over earlier
    ones (see :class:`_Paint`)."""
    C = s_k.shape[0]
    h = _KNOT * _STEP
    starts, ends, kinds_in, kinds_out = [], [], [], []
    for la in layers:
        t_in, t_out, k_in, k_out = (_layer_run if la.steep else _layer_span)(la, s_k, n_k, h)
        starts.append(t_in)
        ends.append(t_out)
        kinds_in.append(k_in)
        kinds_out.append(k_out)
    for e, _ in model.bones:
        near, far = _ray_ellipse(e, sx, sy, -ax, -ay)
        starts.append(near)
        ends.append(far)
        kinds_in.append(np.full(C, 3, np.int8))
        kinds_out.append(np.full(C, 3, np.int8))
    if not starts:  # one tissue: the A-line is the surface tissue throughout
        return _Paint(np.array([[0.0, length]] * C), np.zeros((C, 1), np.int64),
                      np.zeros((C, 0), np.int8), np.zeros((C, 0), np.int64))
    start = np.array(starts).T  # (C, P): P paintable things, in painting order
    end = np.array(ends).T
    start = np.where(end > start, start, np.inf)  # empty intervals
    end = np.where(np.isfinite(start), np.minimum(end, length), np.inf)
    P = start.shape[1]
    cand = np.concatenate([start, end], axis=1)  # (C, 2P)
    kind = np.concatenate([np.array(kinds_in).T, np.array(kinds_out).T], axis=1)
    owner = np.concatenate([np.arange(P)] * 2)[None, :].repeat(C, axis=0)
    cand = np.where((cand > 0) & (cand < length), cand, np.inf)
    order = np.argsort(cand, axis=1, kind="stable")
    cand = np.take_along_axis(cand, order, axis=1)
    kind = np.take_along_axis(kind, order, axis=1)
    owner = np.take_along_axis(owner, order, axis=1)
    fin = np.isfinite(cand)
    m = int(fin.sum(axis=1).max())
    cand, kind, owner = cand[:, :m], kind[:, :m], owner[:, :m]
    fin = fin[:, :m]
    cand = np.where(fin, cand, length)
    kind = np.where(fin, kind, -1)
    owner = np.where(fin, owner, -1)
    edges = np.concatenate([np.zeros((C, 1)), cand, np.full((C, 1), length)], axis=1)
    mid = 0.5 * (edges[:, 1:] + edges[:, :-1])  # (C, m + 1)
    cover = (start[:, None, :] <= mid[:, :, None]) & (mid[:, :, None] < end[:, None, :])
    top = P - 1 - np.argmax(cover[:, :, ::-1], axis=2)  # the last painted thing covering it
    label = np.where(cover.any(axis=2), top + 1, 0)  # tissue index: 0 the surface tissue
    return _Paint(edges, label.astype(np.int64), kind.astype(np.int8), owner.astype(np.int64))


def _layer_span(la: Layer, s_k: np.ndarray, n_k: np.ndarray, h: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where each A-line (knots ``h`` apart, skin coordinates ``s_k``, ``n_k``) enters and
    leaves a layer whose edges it crosses once, downward: its first crossing of the top and of
    the bottom, within the range along the skin (enter, leave, the edge it enters by, the
    edge it leaves by: 0 top, 1 bottom, 2 the end of its range)."""
    C = s_k.shape[0]
    t_top = _first_up(n_k - la.top(s_k), h)
    t_bot = _first_up(n_k - la.bottom(s_k), h)
    k_in, k_out = np.zeros(C, np.int8), np.ones(C, np.int8)
    if la.s_range_mm is not None:
        lo, hi = la.s_range_mm
        g = np.minimum(s_k - lo, hi - s_k)  # ≥ 0 within the range: unimodal along a line
        pos = g >= 0.0
        anyp = pos.any(axis=1)
        i0 = np.argmax(pos, axis=1)
        i1 = g.shape[1] - 1 - np.argmax(pos[:, ::-1], axis=1)
        rows = np.arange(C)
        a0, b0 = g[rows, np.maximum(i0 - 1, 0)], g[rows, i0]
        s_in = np.where(i0 > 0, (i0 - 1) + a0 / np.where(a0 != b0, a0 - b0, 1.0), 0.0) * h
        last = i1 >= g.shape[1] - 1
        a1, b1 = g[rows, i1], g[rows, np.minimum(i1 + 1, g.shape[1] - 1)]
        s_out = np.where(last, np.inf, (i1 + a1 / np.where(a1 != b1, a1 - b1, 1.0)) * h)
        s_in, s_out = np.where(anyp, s_in, np.inf), np.where(anyp, s_out, np.inf)
        k_in = np.where(s_in > t_top, 2, 0).astype(np.int8)
        k_out = np.where(s_out < t_bot, 2, 1).astype(np.int8)
        t_top, t_bot = np.maximum(t_top, s_in), np.minimum(t_bot, s_out)
    return t_top, t_bot, k_in, k_out


def _layer_run(la: Layer, s_k: np.ndarray, n_k: np.ndarray, h: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where each A-line (knots ``h`` apart, skin coordinates ``s_k``, ``n_k``) first is in
    the layer — at or below its top, above its bottom, within its range along the skin —
    and where it next leaves it: (enter, leave (inf: it does not), the edge it enters by,
    the edge it leaves by: 0 top, 1 bottom, 2 the end of its range); inf, inf where it never
    is. Each edge is crossed where its depth, linear between the knots, meets the line's; a
    line may enter or leave by any edge, any number of times (a steep edge, such as a
    septum, crossed from its side), the first stay is the layer's."""
    C, K = s_k.shape
    t_in, t_out = np.full(C, np.inf), np.full(C, np.inf)
    k_in, k_out = np.zeros(C, np.int8), np.ones(C, np.int8)
    f = [n_k - la.top(s_k), n_k - la.bottom(s_k)]  # inside: ≥ 0, < 0
    if la.s_range_mm is not None:
        lo, hi = la.s_range_mm
        f.append(np.minimum(s_k - lo, hi - s_k))  # inside: ≥ 0
    F = np.array(f)  # (E, C, K)
    # only the lines that are ever below its top, above its bottom and in its range
    live = np.flatnonzero((F[0] >= 0).any(axis=1) & (F[1] < 0).any(axis=1)
                          & ((F[2] >= 0).any(axis=1) if len(f) > 2 else True))
    if live.size == 0:
        return t_in, t_out, k_in, k_out
    F = F[:, live]
    E, L = F.shape[0], live.size
    a, b = F[:, :, :-1], F[:, :, 1:]
    change = (a < 0) != (b < 0)
    seg = np.arange(K - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        tc = np.where(change, (seg + a / np.where(a != b, a - b, 1.0)) * h, np.inf)
    # the events along each line: its start, then every edge's crossings, in order; each
    # crossing flips its edge's side
    ev = np.concatenate([np.zeros((L, 1)), tc.transpose(1, 0, 2).reshape(L, E * (K - 1))],
                        axis=1)
    who = np.concatenate([np.zeros(1, np.int8),
                          np.repeat(np.arange(E, dtype=np.int8), K - 1)])
    order = np.argsort(ev, axis=1, kind="stable")
    ev = np.take_along_axis(ev, order, axis=1)
    who = who[order]
    start = F[:, :, 0] < 0  # (E, L): each edge's side at the line's start (True: negative)
    flips = np.zeros((E,) + ev.shape, bool)
    fin = np.isfinite(ev)
    fin[:, 0] = False  # the start is no crossing
    for e in range(E):
        flips[e] = fin & (who == e)
    neg = start[:, :, None] ^ (np.cumsum(flips, axis=2) % 2 == 1)  # (E, L, events)
    inside = ~neg[0] & neg[1]
    if E > 2:
        inside &= ~neg[2]
    end = (K - 1) * h
    inside &= np.isfinite(ev) & (ev < end)
    any_in = inside.any(axis=1)
    j0 = np.argmax(inside, axis=1)
    r = np.arange(L)
    later = ~inside & (np.arange(ev.shape[1])[None, :] > j0[:, None]) & np.isfinite(ev)
    any_out = later.any(axis=1)
    j1 = np.argmax(later, axis=1)
    t_in[live] = np.where(any_in, ev[r, j0], np.inf)
    t_out[live] = np.where(any_in & any_out, ev[r, j1], np.inf)
    k_in[live] = np.where(any_in, who[r, j0], 0)
    k_out[live] = np.where(any_in & any_out, who[r, j1], 1)
    return t_in, t_out, k_in, k_out


def _ray_ellipse(e: Ellipse, ox, oy, dx, dy) -> tuple[np.ndarray, np.ndarray]:
    """Where the rays (ox, oy) + ℓ (dx, dy) enter and leave the ellipse (inf: they miss;
    the entry clipped at 0 for a ray that starts inside)."""
    c, s = math.cos(math.radians(e.rotation_deg)), math.sin(math.radians(e.rotation_deg))
    px, py = (c * (ox - e.cx) + s * (oy - e.cy)) / e.a, (-s * (ox - e.cx) + c * (oy - e.cy)) / e.b
    ux, uy = (c * dx + s * dy) / e.a, (-s * dx + c * dy) / e.b
    A = ux * ux + uy * uy
    B = 2 * (px * ux + py * uy)
    Cq = px * px + py * py - 1.0
    disc = B * B - 4 * A * Cq
    sq = np.sqrt(np.maximum(disc, 0.0))
    near, far = (-B - sq) / (2 * A), (-B + sq) / (2 * A)
    hit = (disc > 0) & (far > 0)
    return np.where(hit, np.maximum(near, 0.0), np.inf), np.where(hit, far, np.inf)


def _knot_at(arr: np.ndarray, cols: np.ndarray, ell: np.ndarray) -> np.ndarray:
    x = np.clip(ell / (_KNOT * _STEP), 0.0, arr.shape[1] - 1.000001)
    i = x.astype(np.int64)
    t = x - i
    return arr[cols, i] * (1.0 - t) + arr[cols, i + 1] * t


def _interfaces(tissues: list[Tissue], paint: _Paint):
    """The inner edges where the tissue changes: (column, edge index) arrays, the tissue
    above and below."""
    lab = paint.label
    names = np.array([id(t) for t in tissues])
    above, below = lab[:, :-1], lab[:, 1:]
    change = names[above] != names[below]
    cols, j = np.nonzero(change)
    return cols, j, above[cols, j], below[cols, j]


def _truth(tissues: list[Tissue], paint: _Paint, disp, phys, lines: _ALines,
           contact: np.ndarray, opaque: np.ndarray) -> dict[str, np.ndarray]:
    """Displayed and physical image depth (mm) of each tissue's boundaries per column (see
    :func:`render_frame`): its top where the column first enters it, its bottom where the
    column last leaves it (a muscle's internal aponeurosis does not end it) before the first
    ``opaque`` tissue (bone, air: nothing beyond it is seen; it has a top only). The surface
    tissue has no bottom, air neither. ``disp`` and ``phys`` are (start, end) depths along
    the A-line of each of ``paint``'s intervals."""
    C, M = paint.label.shape
    lab = paint.label
    ident = np.array([id(t) for t in tissues])[lab]
    op = opaque[lab]
    first_op = np.where(op.any(axis=1), np.argmax(op, axis=1), M)  # interval index
    run = np.ones((C, M), bool)
    run[:, 1:] = ident[:, 1:] != ident[:, :-1]
    j_all = np.arange(M)[None, :]
    visible = (j_all <= first_op[:, None]) & contact[:, None]
    cols, j = np.nonzero(run & visible)  # row-major: each column shallow to deep
    # a run's last interval: the one before the next run's start
    marker = np.where(run, j_all, M)
    nxt = np.minimum.accumulate(marker[:, ::-1], axis=1)[:, ::-1]
    nxt = np.concatenate([nxt[:, 1:], np.full((C, 1), M)], axis=1)
    last = nxt[cols, j] - 1
    stop = paint.edges[cols, last + 1]
    is_op = op[cols, j]
    length = paint.edges[0, -1]
    who = ident[cols, j]
    depth = {}
    for name, (a, b) in (("disp", disp), ("phys", phys)):
        depth[name] = (a[cols, j] / lines.k + lines.y0[cols],
                       b[cols, last] / lines.k + lines.y0[cols])
    out: dict[str, np.ndarray] = {}
    surface = id(tissues[0])
    done = set()
    for n in lab[cols, j]:
        t = tissues[n]
        if id(t) in done or t.air:
            continue
        done.add(id(t))
        sel = np.flatnonzero(who == id(t))
        c, first = np.unique(cols[sel], return_index=True)  # its shallowest run per column
        last = np.unique(cols[sel][::-1], return_index=True)[1]  # … and its deepest
        k_top, k_bot = sel[first], sel[::-1][last]
        keep_bot = (stop[k_bot] < length - 1e-9) & ~is_op[k_bot] & (id(t) != surface)
        for side, k, keep, i in (("top", k_top, np.ones(len(c), bool), 0),
                                 ("bottom", k_bot, keep_bot, 1)):
            if not keep.any():
                continue
            for suffix, key in (("", "disp"), (" (physical)", "phys")):
                arr = np.full(C, np.nan)
                arr[c[keep]] = depth[key][i][k[keep]]
                out[f"{t.name} {side}{suffix}"] = arr
    return out


# --- the speckle: tissue-anchored scatterers and the tissues' structure ----------------------
# Scatterer cells along the skin (s) and down its normal (n): 0.2 × 0.1 mm (the columns are
# 0.198 mm apart, the A-line samples 0.1 mm), interpolated along the skin; the structure
# tables hold, per textured
# family (muscle, fat), an amplitude factor of the speckle and a coherent reflectivity (the
# septa) on 0.2 × 0.1 mm cells, and a neutral row (factor 1, no septa) for the rest. All wrap
# every 102.4 mm.
_SCAT_DS, _SCAT_W = 0.2, 512
_TEX_DS, _TEX_W = 0.2, 512
_CELL_DN, _CELL_H = 0.1, 1024
_BEAD_DS, _BEAD_N = 0.1, 8192
_WRAP = 1 << 16  # added before truncating a cell index: positive, a multiple of the sizes


@dataclass(frozen=True)
class _Tables:
    scat: np.ndarray  # complex64 (W·H): the scatterers, E|·|² = 1
    speckle: np.ndarray  # float32 (2·W·H + H): the speckle's amplitude factor (muscle, fat, 1)
    septa: np.ndarray  # complex64 (2·W·H + H): the coherent reflectivity of their septa
    bead: np.ndarray  # float32 (N): the specular echoes' strength along the skin
    phase: np.ndarray  # float32 (N): … and their phase (rad)


@functools.lru_cache(maxsize=1)
def _tables() -> _Tables:
    """Drawn once per process from a fixed seed: the same tissue shows the same speckle in
    every frame and every run (0.3 s, 22 MB)."""
    rng = np.random.default_rng(20240611)
    scat = ((rng.standard_normal((_SCAT_W, _CELL_H), np.float32)
             + 1j * rng.standard_normal((_SCAT_W, _CELL_H), np.float32)) / math.sqrt(2.0))
    n = _TEX_W * _CELL_H
    speckle = np.ones(2 * n + _CELL_H, np.float32)
    septa = np.zeros(2 * n + _CELL_H, np.complex64)
    m_sp, m_se = _muscle_structure(rng)
    f_sp, f_se = _fat_structure(rng)
    speckle[:n], septa[:n] = m_sp.ravel(), m_se.ravel()
    speckle[n:2 * n], septa[n:2 * n] = f_sp.ravel(), f_se.ravel()
    bead = gaussian_filter1d(rng.standard_normal(_BEAD_N), 0.6 / _BEAD_DS, mode="wrap")
    bead = np.exp(0.45 * bead / bead.std() - 0.5 * 0.45**2).astype(np.float32)
    phase = gaussian_filter1d(rng.standard_normal(_BEAD_N), 1.5 / _BEAD_DS, mode="wrap")
    phase = (2.0 * phase / phase.std()).astype(np.float32)
    return _Tables(scat.astype(np.complex64).ravel(), speckle, septa, bead, phase)


def _streaks(rng, density_per_mm2: float, length_mm: float, width_mm: float,
             angles_deg=(0.0,), wobble_mm: float = 0.0) -> np.ndarray:
    """Thin streaks on the structure grid (s × n), their cores ≈ 1: sparse impulses of
    log-normal strength smeared by an anisotropic Gaussian (σ ``length_mm`` along, σ
    ``width_mm`` across), at each of ``angles_deg`` to the skin (sheared grids), bent by a
    wave of ``wobble_mm`` amplitude (9 mm long), periodic."""
    W, H = _TEX_W, _CELL_H
    cells_per_mm2 = 1.0 / (_TEX_DS * _CELL_DN)
    out = np.zeros((W, H), np.float32)
    for ang in angles_deg:
        imp = (rng.random((W, H)) < density_per_mm2 / cells_per_mm2 / len(angles_deg))
        field = imp * rng.lognormal(0.0, 0.5, (W, H)).astype(np.float32)
        field = gaussian_filter(field, (length_mm / _TEX_DS, width_mm / _CELL_DN), mode="wrap")
        shift = np.arange(W) * _TEX_DS * math.tan(math.radians(ang))
        if wobble_mm:  # bent, not straight: a slow wave across the grid
            shift = shift + wobble_mm * np.sin(2 * np.pi * np.arange(W) * _TEX_DS / 9.0
                                               + rng.uniform(0, 2 * np.pi))
        shift = np.round(shift / _CELL_DN).astype(np.int64)
        if shift.any():
            field = field[np.arange(W)[:, None], (np.arange(H)[None, :] - shift[:, None]) % H]
        out += field
    core = np.percentile(out[out > 0.05 * out.max()], 90)
    return out / core


def _slow_phase(rng, sigma_mm: float) -> np.ndarray:
    """A phase (rad) that varies smoothly over ``sigma_mm``: one septum echoes coherently."""
    p = gaussian_filter(rng.standard_normal((_TEX_W, _CELL_H)).astype(np.float32),
                        (sigma_mm / _TEX_DS, sigma_mm / _CELL_DN), mode="wrap")
    return 3.0 * p / p.std()


def _muscle_structure(rng) -> tuple[np.ndarray, np.ndarray]:
    """Muscle: the speckle of the fascicles over a slowly varying fascicle-bundle brightness
    (±2.5 dB over ~3 mm), and the perimysial septa between them: thin sheets that echo
    coherently, streaks ~4 mm long (σ 1.5 mm) and ~0.1 mm thick (the renderer turns them to
    each muscle's ``streak_deg``)."""
    bundles = gaussian_filter(rng.standard_normal((_TEX_W, _CELL_H)).astype(np.float32),
                              (3.0 / _TEX_DS, 1.5 / _CELL_DN), mode="wrap")
    bundles = np.exp(0.3 * bundles / bundles.std())
    bundles /= np.sqrt((bundles * bundles).mean())
    septa = _streaks(rng, 0.15, 1.5, 0.06)
    coh = 1.0 * np.minimum(septa, 2.5) * np.exp(1j * _slow_phase(rng, 1.0))
    return bundles.astype(np.float32), coh.astype(np.complex64)


def _fat_structure(rng) -> tuple[np.ndarray, np.ndarray]:
    """Subcutaneous fat: hypoechoic lobules (±3 dB over ~2 mm) between connective-tissue
    septa that echo coherently, running roughly along the skin and obliquely between it and
    the fascia (−30°, 0°, +25°)."""
    lobules = gaussian_filter(rng.standard_normal((_TEX_W, _CELL_H)).astype(np.float32),
                              (2.0 / _TEX_DS, 1.0 / _CELL_DN), mode="wrap")
    lobules = np.exp(0.35 * lobules / lobules.std())
    lobules /= np.sqrt((lobules * lobules).mean())
    septa = _streaks(rng, 0.035, 2.0, 0.06, angles_deg=(-30.0, 0.0, 25.0), wobble_mm=0.8)
    coh = 2.2 * np.minimum(septa, 2.5) * np.exp(1j * _slow_phase(rng, 1.0))
    return lobules.astype(np.float32), coh.astype(np.complex64)


def _scatter_amplitude(prop: _Props, lab: np.ndarray, s: np.ndarray, n: np.ndarray
                       ) -> np.ndarray:
    """Each sample's complex scattering amplitude (flat arrays), relative to its tissue's
    ``echo``: the scatterers × the speckle's factor, plus the septa's coherent echo (the
    structure at the tissue's striation angle to the skin; none for the untextured)."""
    tb = _tables()
    w = np.float32(_WRAP)
    # between two columns of scatterers, weighted √(1 − t), √t (the variance kept): a probe
    # moved by less than a cell sees nearly the same speckle, as through a real beam
    x = s * np.float32(1.0 / _SCAT_DS) + w
    i0 = x.astype(np.int32)
    t = x - i0
    i_n = ((n * np.float32(1.0 / _CELL_DN) + w).astype(np.int32)) & (_CELL_H - 1)
    i = (i0 & (_SCAT_W - 1)) * _CELL_H + i_n
    i1 = ((i0 + 1) & (_SCAT_W - 1)) * _CELL_H + i_n
    z = tb.scat[i] * np.sqrt(1.0 - t) + tb.scat[i1] * np.sqrt(t)
    nn = n - s * prop.shear[lab]
    j = (((s * np.float32(1.0 / _TEX_DS) + w).astype(np.int32)) & (_TEX_W - 1)) \
        * prop.tex_row[lab] + prop.tex_base[lab]
    j += ((nn * np.float32(1.0 / _CELL_DN) + w).astype(np.int32)) & (_CELL_H - 1)
    return z * tb.speckle[j] + tb.septa[j]


# --- the pulse -------------------------------------------------------------------------------

@functools.lru_cache(maxsize=8)
def _axial_kernel(sigma_fine: float) -> np.ndarray:
    m = int(math.ceil(4.0 * sigma_fine))
    h = np.exp(-0.5 * (np.arange(-m, m + 1) / sigma_fine) ** 2)
    return (h / np.sqrt((h * h).sum())).astype(np.float32)  # unit energy: E|field|² kept


def _axial_psf(fine: np.ndarray, spec: ProbeSpec) -> np.ndarray:
    """The pulse's envelope along the beam (Gaussian, σ ``axial_sigma_mm``), evaluated only
    on the image rows: row r is fine row 3 r + 1 (its centre)."""
    C, nf = fine.shape
    R = spec.rows
    h = _axial_kernel(spec.axial_sigma_mm / (spec.spacing_mm[0] / _OVERSAMPLE))
    m = len(h) // 2
    pad = np.zeros((C, nf + 2 * m + _OVERSAMPLE), np.complex64)
    pad[:, m:m + nf] = fine
    out = np.zeros((C, R), np.complex64)
    o = _OVERSAMPLE // 2
    for i, hi in enumerate(h):
        out += hi * pad[:, o + i:o + i + _OVERSAMPLE * R:_OVERSAMPLE]
    return out


def _lateral_gain(spec: ProbeSpec) -> tuple[float, float]:
    """(σ in columns, the unit-energy kernel's gain on a laterally uniform echo)."""
    sig = spec.lateral_sigma_mm / spec.spacing_mm[1]
    m = np.arange(-int(4 * sig) - 1, int(4 * sig) + 2)
    k = np.exp(-0.5 * (m / sig) ** 2)
    k /= k.sum()
    return sig, float(1.0 / np.sqrt((k * k).sum()))


def _lateral_psf(field: np.ndarray, spec: ProbeSpec) -> np.ndarray:
    """The beam's width across the array (Gaussian, σ ``lateral_sigma_mm``, unit energy)."""
    sig, g = _lateral_gain(spec)
    re = gaussian_filter1d(field.real, sig, axis=0, mode="nearest")
    im = gaussian_filter1d(field.imag, sig, axis=0, mode="nearest")
    return (re + 1j * im).astype(np.complex64) * np.float32(g)


_NOISE_BANK_ROWS = 4096


@functools.lru_cache(maxsize=4)
def _noise_bank(columns: int, sigma_rows: float) -> np.ndarray:
    """Unit-rms complex noise, band-limited like the echoes (correlated along an A-line over
    the pulse's length, and a little across neighbouring A-lines, which share elements):
    (columns, 4096) complex64, periodic, drawn once from a fixed seed."""
    z = np.random.default_rng(77).standard_normal((2, columns, _NOISE_BANK_ROWS), np.float32)
    z = gaussian_filter(z, (0.0, 0.7, sigma_rows), mode="wrap")
    z = z[0] + 1j * z[1]
    return (z / np.sqrt((np.abs(z) ** 2).mean())).astype(np.complex64)


def _noise(rng, spec: ProbeSpec) -> np.ndarray:
    """The receiver's electronic noise (C, R), rms ``noise_db`` of full scale: a window of
    the noise bank at an offset (rows, and a turn of the columns) drawn from ``rng`` — a
    new realisation in each frame, at the cost of a copy."""
    C, R = spec.columns, spec.rows
    bank = _noise_bank(C, spec.axial_sigma_mm / spec.spacing_mm[0])
    r0 = int(rng.integers(0, _NOISE_BANK_ROWS - R))
    c0 = int(rng.integers(0, C))
    win = np.roll(bank[:, r0:r0 + R], c0, axis=0)
    if rng.random() < 0.5:
        win = win[::-1]
    return win * np.complex64(10.0 ** (spec.noise_db / 20.0))


def _add_echoes(field: np.ndarray, cols: np.ndarray, y_mm: np.ndarray, amp: np.ndarray,
                phase: np.ndarray, spec: ProbeSpec) -> None:
    """Add point echoes (envelope Gaussian σ ``axial_sigma_mm``) of complex amplitude
    amp·e^{iφ} at image depth ``y_mm`` in columns ``cols`` to ``field`` (C, R), before the
    lateral PSF (amp is the echo's peak after it, for a laterally uniform reflector)."""
    if not len(cols):
        return
    C, R = field.shape
    dz = spec.spacing_mm[0]
    sz = spec.axial_sigma_mm
    reach = int(math.ceil(4.0 * sz / dz))
    r0 = np.round(y_mm / dz - 0.5).astype(np.int64)
    off = np.arange(-reach, reach + 1)
    r = r0[:, None] + off[None, :]
    g = np.exp(-0.5 * (((r + 0.5) * dz - y_mm[:, None]) / sz) ** 2)
    val = (amp / _lateral_gain(spec)[1])[:, None] * g
    ok = (r >= 0) & (r < R)
    flat = (cols[:, None] * R + r)[ok]
    re = (val * np.cos(phase)[:, None])[ok]
    im = (val * np.sin(phase)[:, None])[ok]
    add = np.bincount(flat, re, C * R) + 1j * np.bincount(flat, im, C * R)
    field += add.reshape(C, R).astype(np.complex64)


_BONE_BEAD_KEY = 13  # the key the thigh's femur had behind its 12 layers


def _specular(field, model: Model, tissues, layers, prop: _Props, paint: _Paint, s_k, n_k,
              y_a, l_a, lines: _ALines, origin, contact: np.ndarray, spec: ProbeSpec) -> None:
    """The specular echo of every boundary where the tissue changes (and at the skin under
    the face), its amplitude the brighter side's ``interface`` × the anisotropy factor of
    the angle between the beam and the boundary's normal × a beading along the skin × the
    two-way attenuation to it; plus the probe face's multiple of it at twice its depth."""
    cols, j, above, below = _interfaces(tissues, paint)
    edge = paint.edges[cols, j + 1]
    kind, owner = paint.kind[cols, j], paint.owner[cols, j]
    # the skin's own echo under the face
    face = np.flatnonzero(contact)
    iv = np.concatenate([j + 1, np.zeros(len(face), np.int64)])  # the interval below it
    cols = np.concatenate([cols, face])
    edge = np.concatenate([edge, np.zeros(len(face))])
    kind = np.concatenate([kind, np.zeros(len(face), np.int8)])
    owner = np.concatenate([owner, np.full(len(face), -1)])
    below = np.concatenate([below, paint.label[face, 0]])
    above = np.concatenate([above, paint.label[face, 0]])
    keep = contact[cols]
    # nothing beyond the first air
    air_at = np.where(prop.air[paint.label].any(axis=1),
                      paint.edges[np.arange(len(paint.label)),
                                  np.argmax(prop.air[paint.label], axis=1)], np.inf)
    keep &= edge <= air_at[cols] + 1e-9
    cols, edge, kind, owner, above, below, iv = (v[keep] for v in
                                                 (cols, edge, kind, owner, above, below, iv))
    if not len(cols):
        return
    bright = np.where(prop.interface[below] >= prop.interface[above], below, above)
    refl = prop.interface[bright]
    sigma = prop.specular_deg[bright]
    # the boundary's normal
    s_b = _knot_at(s_k, cols, edge)
    n_b = _knot_at(n_k, cols, edge)
    ol = model.outline
    _, _, nx, ny = ol.surface_point(s_b)
    normal = np.degrees(np.arctan2(nx, ny))
    tilt = np.zeros(len(cols))
    n_layers = len(layers)
    for i, la in enumerate(layers):
        for k_side, edge_v in ((0, la.top_mm), (1, la.bottom_mm)):
            if not isinstance(edge_v, Profile):
                continue
            m = (owner == i) & (kind == k_side)
            if m.any():
                slope = edge_v.slope(s_b[m])
                tilt[m] = np.degrees(np.arctan(slope / np.maximum(
                    1.0 - n_b[m] * ol.curvature(s_b[m]), 0.2)))
    normal = normal + tilt  # a boundary deepening along +s faces toward +s
    side = kind == 2
    bone = kind == 3
    if bone.any():
        ee = [model.bones[o - n_layers][0] for o in owner[bone]]
        hx = origin[0][cols[bone]] - edge[bone] * lines.ax
        hy = origin[1][cols[bone]] - edge[bone] * lines.ay
        normal[bone] = np.degrees(np.arctan2(hx - np.array([e.cx for e in ee]),
                                             hy - np.array([e.cy for e in ee])))
    beam = math.degrees(math.atan2(lines.ax, lines.ay))  # toward the probe
    inc = np.abs((normal - beam + 180.0) % 360.0 - 180.0)
    inc = np.where(side, 90.0 - inc, inc)
    factor = _DIFFUSE + (1.0 - _DIFFUSE) * np.exp(-0.5 * (inc / sigma) ** 2)
    bead, bead_phase = _tables().bead, _tables().phase
    # each boundary's own stretch of the beading: a layer's by its place in the list, a
    # bone's by its own (not after however many layers the model has: a layer added to a
    # model leaves its bones' echoes as they were; _BONE_BEAD_KEY keeps the thigh's femur's)
    key = np.where(owner >= n_layers, _BONE_BEAD_KEY + owner - n_layers, owner + 1)
    bi = (np.floor(s_b / _BEAD_DS).astype(np.int64) + 977 * key) % _BEAD_N
    amp = refl * factor * bead[bi] * 10.0 ** (-l_a[cols, iv] / 20.0)
    y_disp = y_a[cols, iv]
    y_img = y_disp / lines.k + lines.y0[cols]
    # the echo's phase: the boundary's own along the skin (its roughness), not the carrier's
    # progression across the columns — the beam's width already averages that into the
    # anisotropy factor
    phase = bead_phase[bi]
    _add_echoes(field, cols, y_img, amp, phase, spec)
    strong = amp > 0.02
    mult = _FACE_REFLECTION * amp[strong] ** 2
    _add_echoes(field, cols[strong], 2.0 * y_disp[strong] / lines.k + lines.y0[cols[strong]],
                mult, 2.0 * phase[strong], spec)


def _air_reverb(field: np.ndarray, columns: np.ndarray, spec: ProbeSpec) -> None:
    """The lens ringing against air under the face's columns that touch no skin: equally
    spaced horizontal bands, fading (``_AIR_REVERB``)."""
    step, first, ratio = _AIR_REVERB
    cols = np.flatnonzero(columns)
    n = int(math.log(1e-4 / first) / math.log(ratio)) + 1
    ys = step * np.arange(1, n + 1)
    ys = ys[ys < spec.depth_mm]
    amp = first * ratio ** np.arange(len(ys))
    cc = np.repeat(cols, len(ys))
    _add_echoes(field, cc, np.tile(ys, len(cols)), np.tile(amp, len(cols)),
                np.zeros(len(cc)), spec)


# The bath's acoustics (docs/calibration.md): a 5 – 7 MHz pulse (envelope σ 0.2 mm, 0.47 mm
# FWHM), a machined surface whose specular echo falls to 1/e^½ at 12° off the normal above a
# diffuse floor of its roughness (−30 dB), ring-down repeats 0.7 mm apart at −7 dB each (the
# lens and matching layers ringing after a strong echo), the probe–surface multiple at twice
# the depth, −16 dB, and the scanner's electronic noise ~ −47 dB of full scale.
_PULSE_SIGMA_MM = 0.2
_SPECULAR_WIDTH_DEG = 12.0
_DIFFUSE = 0.03
_RING = (0.7, 0.45, 5)  # spacing mm, amplitude ratio per repeat, repeats
_MULTIPLE = 0.16
_NOISE = 0.0045


def _render_bath(model: Model, lines: _ALines, spec: ProbeSpec, rng
                 ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """A hard target seen across the water of its bath (the probe stands off it): see the
    constants above. A groove (:class:`~sarco_gui.devices.sim.phantoms.Groove`) takes the
    share of the beam's elevation profile (Gaussian, ``spec.elevation_sigma_mm``) that falls
    in it from the surface's echo and gives it to the groove's bottom. Returns what
    :func:`render_frame` does (no indentation: no contact)."""
    rows = (np.arange(spec.rows) + 0.5) * spec.spacing_mm[0]
    ol = model.outline
    surface, y_hit, hit = _surface_echo(ol, lines, spec, rng, rows, model.grooves, None)
    amp = surface
    for g in model.grooves:  # the bottom of each groove: a circle g.depth_mm smaller
        inner = Ellipse(ol.cx, ol.cy, ol.a - g.depth_mm, ol.b - g.depth_mm, ol.rotation_deg)
        amp = amp + _surface_echo(inner, lines, spec, rng, rows, (g,), g)[0]
    amp = gaussian_filter(amp, sigma=(0.0, 0.7))  # the beam's width across the array
    amp = amp * (0.92 + 0.16 * rng.random(amp.shape))  # the echoes' own fluctuation
    amp = amp + _NOISE * gaussian_filter(rng.rayleigh(1.0, amp.shape), 0.6) / 0.7
    db = 20.0 * np.log10(amp + 1e-6)
    img = np.clip(255.0 * (db + spec.dynamic_range_db) / spec.dynamic_range_db, 0, 255)
    truth = {f"{model.surface.name} top": np.where(hit & (y_hit >= 0), y_hit, np.nan)}
    return img.astype(np.uint8), truth, np.zeros(spec.columns)


def _surface_echo(ol: Ellipse, lines: _ALines, spec: ProbeSpec, rng, rows, grooves, inside):
    """The echo train (the echo, its ring-down, the probe–surface multiple) of the outline
    ``ol``, weighted by the share of the elevation profile on it: outside ``grooves`` (the
    outline's own surface, ``inside`` None) or inside the groove ``inside`` (its bottom).
    Returns (amplitude rows × columns, the echo's image depth per column, columns hit)."""
    dx, dy = -lines.ax, -lines.ay
    gap = np.where(ol.inside(lines.fx, lines.fy), 0.0,
                   ol.ray_hit(lines.fx, lines.fy, dx, dy))  # face to the surface, along the beam
    hit = np.isfinite(gap)
    g = np.where(hit, gap, 0.0)
    nx, ny = ol.normal(lines.fx + g * dx, lines.fy + g * dy)
    off_normal = np.degrees(np.arccos(np.clip(np.abs(dx * nx + dy * ny), 0.0, 1.0)))
    a = (0.9 * np.exp(-0.5 * (off_normal / _SPECULAR_WIDTH_DEG) ** 2) + _DIFFUSE)
    a = np.where(hit, a * (1.0 + 0.06 * rng.standard_normal(a.shape)), 0.0)
    y_hit = lines.y0 + g / lines.k  # the surface's image depth in each column
    if grooves:
        z = lines.z0 + lines.dz_dy * y_hit  # where the beam's elevation centre meets it
        sig = spec.elevation_sigma_mm
        share = sum(_normal_cdf((z - gr.z_mm + gr.width_mm / 2) / sig)
                    - _normal_cdf((z - gr.z_mm - gr.width_mm / 2) / sig) for gr in grooves)
        a = a * (share if inside is not None else 1.0 - share)
    if not (a > 1e-4).any():  # e.g. a groove's bottom, the beam far from the groove
        return np.zeros((len(rows), len(a))), y_hit, hit
    step, ratio, n = _RING
    out = np.zeros((len(rows), len(a)))
    _train(out, rows, y_hit, a, step, ratio, n + 1)
    _train(out, rows, lines.y0 + 2.0 * g / lines.k, _MULTIPLE * a**2, step, ratio, n // 2 + 1)
    return out, y_hit, hit


def _train(out: np.ndarray, rows: np.ndarray, y_mm: np.ndarray, amp: np.ndarray, step: float,
           ratio: float, count: int) -> None:
    """Add ``count`` pulses per column at ``y_mm + i·step``, of amplitude ``amp·ratioⁱ``, to
    ``out`` — evaluated only on the rows within 6 σ of them (the rest is below 1e-8)."""
    on = amp > 0
    if not on.any():
        return
    reach = 6.0 * _PULSE_SIGMA_MM
    lo = np.searchsorted(rows, np.min(y_mm[on]) - reach)
    hi = np.searchsorted(rows, np.max(y_mm[on]) + (count - 1) * step + reach)
    if hi <= lo:
        return
    e = rows[lo:hi, None] - y_mm[None, :]  # image mm below the first pulse
    for i in range(count):
        out[lo:hi] += (amp * ratio**i)[None, :] * np.exp(
            -0.5 * ((e - i * step) / _PULSE_SIGMA_MM) ** 2)


def _normal_cdf(u):
    return 0.5 * (1.0 + erf(np.asarray(u) / math.sqrt(2.0)))


class SimulatedUltrasound:
    """Acquires frames at ``spec.fps`` of simulated time and sends them as a scanner does.

    Each frame is acquired (the probe's pose and the device's true state taken) on the
    frame clock, and sent ``timing.latency_ms`` ± ``timing.jitter_ms`` later, stamped with the
    twin's own clock (``timing.clock_offset_s`` ahead of the host's, or 0 with
    ``timing.zero_timestamps``), into the same host-side :class:`StreamIn` an OpenIGTLink
    stream feeds, arriving at the moment it was sent. The image is rendered from the pose at
    acquisition, but only when the host takes the frame (frames before the sweep are
    discarded unrendered).
    """

    kind = DeviceKind.ULTRASOUND
    driver = "simulated linear array (B-mode twin)"
    port = "in-process"

    def __init__(self, clock: SimClock, model: Model, pose: Callable[[], ProbePose],
                 spec: ProbeSpec = ProbeSpec(), seed: int = 3, queue: int = 256,
                 timing: SimUltrasoundConfig | None = None,
                 host: UltrasoundConfig | None = None,
                 truth: Callable[[], tuple[float, float, float, float]] | None = None,
                 image_to_probe: Rigid = NOMINAL_IMAGE_TO_PROBE) -> None:
        self.clock, self.model, self.pose, self.spec = clock, model, pose, spec
        self.image_to_probe = image_to_probe  # the device's true T_probe_image
        self.timing = timing or SimUltrasoundConfig()
        self.truth = truth
        self.rng = np.random.default_rng(seed)
        self._jitter_rng = np.random.default_rng(seed + 100)
        self.subject_shift_xy = (0.0, 0.0)
        self.lost = False  # fault: the stream stops
        self.streaming = False
        self.stream = StreamIn(host or UltrasoundConfig(), clock.now, "the ultrasound twin",
                               queue)
        self._in_flight: deque[tuple[float, Delivery]] = deque()  # (send time, delivery)
        self._next = 0.0
        self._last_send = -math.inf

    def open(self) -> None:
        self.streaming = True
        self._next = self.clock.now()
        self.clock.register(self._step)

    def _step(self, t: float, dt: float) -> None:
        if not self.streaming:
            return
        if t + 1e-9 >= self._next:
            self._next += 1.0 / self.spec.fps
            if not self.lost:
                self._acquire(t)
        while self._in_flight and self._in_flight[0][0] <= t + 1e-9:
            t_send, d = self._in_flight.popleft()
            d.arrival_s = t  # the step the send falls in: what a host reading then would see
            self.stream.take(d)

    def _acquire(self, t: float) -> None:
        tm = self.timing
        jitter = self._jitter_rng.uniform(-tm.jitter_ms, tm.jitter_ms)
        # sent in order, never before it was acquired (a latency under the jitter)
        t_send = max(t + max(tm.latency_ms + jitter, 0.0) / 1000.0, self._last_send)
        self._last_send = t_send
        pose, shift, model = self.pose(), self.subject_shift_xy, self.model
        stamp = 0.0 if tm.zero_timestamps else t_send + tm.clock_offset_s + _EPOCH_S

        def render():  # the scanner's work, not the host's: simulated time stands still
            with self.clock.paused():
                img, truth, _ = render_frame(model, pose, self.spec, self.rng, shift,
                                             self.image_to_probe)
            return img, truth

        true_pose = None if self.truth is None else (t, *(float(v) for v in self.truth()))
        self._in_flight.append((t_send, Delivery(render, self.spec.spacing_mm, stamp, t_send,
                                                 true_pose)))

    def frames(self) -> list[UltrasoundFrame]:
        return self.stream.frames()

    def discard(self) -> None:
        self.stream.discard()

    def age_s(self) -> float:
        return self.stream.age_s()

    def close(self) -> None:
        self.streaming = False
        self.clock.unregister(self._step)
