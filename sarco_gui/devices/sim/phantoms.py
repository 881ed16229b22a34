"""Phantom and anatomy models for the simulated devices: geometry plus material.

A model is data (frozen dataclasses with documented parameters), selected by name with
:func:`get_model`. Its cross-section at the scan plane is an *outline* — a circle or an ellipse,
both with exact ray intersection and exact skin coordinates (:meth:`Ellipse.surface_coords`:
the arc position ``s`` along the outline and the depth ``n`` along its normal) — extruded
along z; *layers* parallel to the skin (depth ranges along the inward normal, constants or
:class:`Profile` s of ``s``, over a range of ``s``, painted in order) and bones, each with its
material (:class:`Tissue`: how it echoes, its speed of sound, attenuation and stiffness),
which the ultrasound and force twins read. docs/devices.md ("Models", "The B-mode twin") has
the numbers and their sources.

Robot frame, mm (see docs/frames.md).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from sarco_gui.errors import ConfigError

__all__ = ["MODELS", "Ellipse", "Groove", "Layer", "Model", "Profile", "Slab", "Tissue",
           "get_model"]


@dataclass(frozen=True)
class Ellipse:
    """Outline of the cross-section: an ellipse (a circle when a == b) centred at (cx, cy).

    ``a`` is the semi-axis along x and ``b`` along y before rotating by ``rotation_deg``
    (counter-clockwise as seen from the front).
    """

    cx: float
    cy: float
    a: float
    b: float
    rotation_deg: float = 0.0

    def _to_local(self, x, y):
        c, s = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        dx, dy = np.asarray(x) - self.cx, np.asarray(y) - self.cy
        return (c * dx + s * dy) / self.a, (-s * dx + c * dy) / self.b

    def ray_hit(self, ox, oy, dx, dy) -> np.ndarray:
        """Smallest s ≥ 0 with (ox, oy) + s (dx, dy) on the outline (NaN where the ray misses).

        Vectorised over rays. In coordinates scaled to the unit circle the ray stays a ray, so
        this is a quadratic.
        """
        px, py = self._to_local(ox, oy)
        c, s = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        ux = (c * np.asarray(dx) + s * np.asarray(dy)) / self.a
        uy = (-s * np.asarray(dx) + c * np.asarray(dy)) / self.b
        A = ux * ux + uy * uy
        B = 2 * (px * ux + py * uy)
        C = px * px + py * py - 1.0
        disc = B * B - 4 * A * C
        with np.errstate(invalid="ignore", divide="ignore"):
            sq = np.sqrt(disc)
            s1 = (-B - sq) / (2 * A)
            s2 = (-B + sq) / (2 * A)
        out = np.where(s1 >= 0, s1, np.where(s2 >= 0, s2, np.nan))
        return np.where(disc >= 0, out, np.nan)

    def centre_ray(self, dx, dy) -> np.ndarray:
        """``ray_hit`` for rays from the centre (unit or not): the same arithmetic, without the
        cases such a ray cannot have (it always leaves the outline once). The force twin asks
        this 1 000 times a simulated second."""
        c, s = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        ux = (c * dx + s * dy) / self.a
        uy = (-s * dx + c * dy) / self.b
        A = ux * ux + uy * uy
        return np.sqrt(4 * A) / (2 * A)  # ray_hit's root with B = 0, C = −1

    def inside(self, x, y) -> np.ndarray:
        u, v = self._to_local(x, y)
        return u * u + v * v <= 1.0

    def normal(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Outward unit normal of the level set through (x, y)."""
        u, v = self._to_local(x, y)
        c, s = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        gu, gv = u / self.a, v / self.b
        nx, ny = c * gu - s * gv, s * gu + c * gv
        n = np.hypot(nx, ny)
        return nx / n, ny / n

    def surface_coords(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Skin coordinates of points (x, y): ``(s, n)``, the arc length (mm) along the outline
        from its top (the local +y vertex, s > 0 clockwise: toward local +x) to the point's
        *foot* (the nearest outline point), and the depth below the outline along its normal
        there (mm, negative outside). Layers parallel to the skin are ``n`` = const.

        The foot of an ellipse is the root of Eberly's monotone, convex function of the
        Lagrange parameter ("Distance from a point to an ellipse", 2013), found by Newton's
        method from its lower bound (monotone convergence; 10 steps reach 1e-13 mm at the
        thigh's 60 mm depths); for a circle it is the radial point. Exact for points closer to
        the outline than its evolute (the thigh's 82 × 66 mm ellipse: 53 mm at the flanks).
        """
        u, v = self._to_local(x, y)
        u, v = u * self.a, v * self.b  # _to_local scales to the unit circle: undo it
        a, b = self.a, self.b
        if a == b:
            t = np.arctan2(v, u)
            n = a - np.hypot(u, v)
        else:
            flip = a < b  # Eberly's form wants the larger semi-axis first
            e0, e1, y0, y1 = (b, a, np.abs(v), np.abs(u)) if flip else (a, b, np.abs(u), np.abs(v))
            y1 = np.maximum(y1, 1e-9)
            lam = -e1 * e1 + e1 * y1
            for _ in range(10):
                p, q = e0 * y0 / (lam + e0 * e0), e1 * y1 / (lam + e1 * e1)
                g = p * p + q * q - 1.0
                dg = -2.0 * (p * p / (lam + e0 * e0) + q * q / (lam + e1 * e1))
                lam = lam - g / dg
            x0, x1 = e0 * e0 * y0 / (lam + e0 * e0), e1 * e1 * y1 / (lam + e1 * e1)
            dist = np.hypot(x0 - y0, x1 - y1)
            fu, fv = (x1, x0) if flip else (x0, x1)
            fu, fv = np.copysign(fu, u), np.copysign(fv, v)
            t = np.arctan2(fv / b, fu / a)
            n = np.where(u * u / (a * a) + v * v / (b * b) <= 1.0, dist, -dist)
        tt, ss = _arc_table(a, b)
        return np.interp(t, tt, ss), n

    def surface_point(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The outline point at arc length ``s`` (see :meth:`surface_coords`) and its outward
        unit normal: (x, y, nx, ny)."""
        tt, ss = _arc_table(self.a, self.b)
        t = np.interp(-np.asarray(s, dtype=float), -ss, tt)  # ss falls as t rises
        u, v = self.a * np.cos(t), self.b * np.sin(t)
        gu, gv = self.b * np.cos(t), self.a * np.sin(t)  # ∝ (u/a², v/b²)
        c, sn = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        gn = np.hypot(gu, gv)
        nx, ny = (c * gu - sn * gv) / gn, (sn * gu + c * gv) / gn
        return self.cx + c * u - sn * v, self.cy + sn * u + c * v, nx, ny

    def curvature(self, s) -> np.ndarray:
        """Curvature (1/mm) of the outline at arc length ``s``."""
        tt, ss = _arc_table(self.a, self.b)
        t = np.interp(-np.asarray(s, dtype=float), -ss, tt)
        a, b = self.a, self.b
        return a * b / (a * a * np.sin(t) ** 2 + b * b * np.cos(t) ** 2) ** 1.5


@functools.lru_cache(maxsize=16)
def _arc_table(a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """The ellipse's parameter t (−π … π) and the arc length s from the top (t = π/2),
    positive toward t < π/2 (clockwise), on a 20 001-point grid (trapezoid rule: the
    thigh's arc to 1e-5 mm)."""
    t = np.linspace(-math.pi, math.pi, 20001)
    speed = np.sqrt(a * a * np.sin(t) ** 2 + b * b * np.cos(t) ** 2)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
    s = np.interp(math.pi / 2, t, s) - s
    return t, s


@dataclass(frozen=True)
class Tissue:
    """Material: how it echoes and how it resists the probe.

    Contact stiffness follows a Hertz-like law F = k δ^1.5 (N, mm) with a standard-linear-solid
    relaxation: after a step in indentation the force relaxes by ``relax_fraction`` with time
    constant ``relax_tau_s`` (the force twin, :mod:`sarco_gui.devices.sim.tissue`).

    What the ultrasound twin reads (docs/devices.md, "The B-mode twin", has every number's
    source): ``echo`` the rms amplitude of its speckle (fraction of the scanner's full scale,
    before attenuation); ``interface`` the amplitude of the specular echo at its boundary
    with a neighbour (the brighter side's counts), falling off with the angle between the
    beam and the boundary's normal as a Gaussian of σ ``specular_deg`` (anisotropy);
    ``speed_m_s`` its speed of sound (the scanner assumes 1540 m/s); ``atten_db_cm_mhz`` its
    attenuation slope (one way); ``youngs_kpa`` its Young's modulus, which sets its share of
    the probe's compression (strain = stress / E: the stiffer tissue compresses less);
    ``texture`` the structure its echo carries (``"muscle"``: fascicle and septum
    striations running at ``streak_deg`` to the skin; ``"fat"``: connective-tissue septa
    around hypoechoic lobules; ``""``: none, fully developed speckle only); ``air``: nothing
    passes it (a total reflector: the A-line ends there, with reverberation).
    """

    name: str
    echo: float
    interface: float = 0.0
    k_n_per_mm15: float = 0.6
    relax_fraction: float = 0.15
    relax_tau_s: float = 1.5
    damping_ns_per_mm: float = 0.05
    speed_m_s: float = 1540.0
    atten_db_cm_mhz: float = 0.5
    youngs_kpa: float = 30.0
    specular_deg: float = 5.0
    texture: str = ""
    streak_deg: float = 0.0
    air: bool = False


# The phantom's materials. Gelatin and bean curd are water-based gels: their speed of sound is
# water's (1482 m/s at 20 °C) plus a little (an agar gel's is indistinguishable from water's,
# 1500 m/s; gelatin's rises slowly with concentration): 1495 and 1505 m/s here, estimates (no
# published value for tofu was found). Gelatin barely scatters or attenuates; the bean curd's
# protein network scatters more. Young's moduli: 3 % gelatin ~3 kPa (below the 4.3 kPa of a
# 20:1 water–gelatin gel), bean curd ten times stiffer (the contact model's ratio).
GELATIN_3PCT = Tissue("3 % gelatin", echo=0.0035, interface=0.0, k_n_per_mm15=0.6,
                      relax_fraction=0.2, relax_tau_s=2.0, speed_m_s=1495.0,
                      atten_db_cm_mhz=0.15, youngs_kpa=3.0)
BEAN_CURD = Tissue("bean curd", echo=0.016, interface=0.16, k_n_per_mm15=6.0,
                   speed_m_s=1505.0, atten_db_cm_mhz=0.5, youngs_kpa=30.0, specular_deg=8.0)
# The thigh: speeds of sound (skin 1700, fat 1450, muscle 1580 m/s, dense connective tissue
# 1660 m/s, cortical bone 3200 m/s), attenuation slopes (skin 0.35, fat 0.6, muscle 1.1,
# connective tissue 1.57, bone 15 dB/cm/MHz) and the moduli of subcutaneous tissue (26 kPa)
# and muscle (62 kPa) under an ultrasound probe: docs/devices.md gives the sources.
SKIN = Tissue("skin", echo=0.05, interface=0.3, k_n_per_mm15=0.9, speed_m_s=1700.0,
              atten_db_cm_mhz=0.35, youngs_kpa=300.0, specular_deg=12.0)
FAT = Tissue("subcutaneous fat", echo=0.0045, interface=0.05, speed_m_s=1450.0,
             atten_db_cm_mhz=0.6, youngs_kpa=26.1, texture="fat", specular_deg=6.0)
FASCIA = Tissue("fascia lata", echo=0.05, interface=0.3, speed_m_s=1660.0,
                atten_db_cm_mhz=1.57, youngs_kpa=1000.0, specular_deg=5.0)
APONEUROSIS = Tissue("deep aponeurosis", echo=0.045, interface=0.26, speed_m_s=1660.0,
                     atten_db_cm_mhz=1.57, youngs_kpa=1000.0, specular_deg=5.0)
CENTRAL_APONEUROSIS = Tissue("central aponeurosis", echo=0.035, interface=0.14,
                             speed_m_s=1660.0, atten_db_cm_mhz=1.57, youngs_kpa=1000.0,
                             specular_deg=5.0)
# The rectus femoris's epimysium: the thin sheet of connective tissue that wraps it, a
# hyperechoic border in a transverse image (why its outline is the standard panoramic CSA),
# seen at any angle because it scatters (its echo), not only as a specular interface.
EPIMYSIUM = Tissue("epimysium", echo=0.025, interface=0.1, speed_m_s=1600.0,
                   atten_db_cm_mhz=1.3, youngs_kpa=500.0, specular_deg=5.0)
# The intermuscular septa between the vastus intermedius and the vastus lateralis / medialis:
# the same connective tissue (their epimysia), no brighter; its own name in the truth.
SEPTUM = dataclasses.replace(EPIMYSIUM, name="intermuscular septum")
MUSCLE_RF = Tissue("rectus femoris", echo=0.0056, interface=0.06, speed_m_s=1580.0,
                   atten_db_cm_mhz=1.1, youngs_kpa=62.2, texture="muscle", streak_deg=14.0)
MUSCLE_VL = Tissue("vastus lateralis", echo=0.0053, interface=0.06, speed_m_s=1580.0,
                   atten_db_cm_mhz=1.1, youngs_kpa=62.2, texture="muscle", streak_deg=-18.0)
MUSCLE_VM = Tissue("vastus medialis", echo=0.0053, interface=0.06, speed_m_s=1580.0,
                   atten_db_cm_mhz=1.1, youngs_kpa=62.2, texture="muscle", streak_deg=20.0)
MUSCLE_VI = Tissue("vastus intermedius", echo=0.005, interface=0.06, speed_m_s=1580.0,
                   atten_db_cm_mhz=1.1, youngs_kpa=62.2, texture="muscle", streak_deg=-8.0)
BONE = Tissue("femur", echo=0.08, interface=0.9, k_n_per_mm15=50.0, speed_m_s=3200.0,
              atten_db_cm_mhz=15.0, youngs_kpa=math.inf, specular_deg=25.0)
# The piggy bank: a 2 mm shell of a hard plastic (ABS-like: 16 dB/cm at 1 MHz; its speed of
# sound, ~2200 m/s, is an assumption), air inside.
PLASTIC = Tissue("plastic (piggy bank)", echo=0.01, interface=0.7, k_n_per_mm15=200.0,
                 speed_m_s=2200.0, atten_db_cm_mhz=16.0, youngs_kpa=math.inf,
                 specular_deg=10.0)
AIR = Tissue("air", echo=0.0, interface=0.9, k_n_per_mm15=0.0, speed_m_s=343.0,
             atten_db_cm_mhz=0.0, youngs_kpa=math.inf, specular_deg=30.0, air=True)
ACETAL = Tissue("acetal (POM) cylinder", echo=0.02, interface=1.0, k_n_per_mm15=200.0,
                relax_fraction=0.02, relax_tau_s=0.5, youngs_kpa=math.inf)
# Water with 9.5 % glycerol: no scatterers (anechoic), ~0.002 dB/mm at a few MHz, and it
# offers no resistance to the probe (a bath, not a tissue: k is never used for contact).
WATER_GLYCEROL = Tissue("water–glycerol bath", echo=0.0, interface=0.0, k_n_per_mm15=0.0,
                        atten_db_cm_mhz=0.002)


@dataclass(frozen=True)
class Profile:
    """A depth below the skin (mm, along the skin's inward normal) as a function of the arc
    position ``s`` along the skin (mm, :meth:`Ellipse.surface_coords`): a monotone cubic
    (PCHIP) through the knots ``(s_mm[i], depth_mm[i])``, constant beyond the end knots.

    Evaluated through a 0.05 mm table (:meth:`table`): the renderer asks it for every column
    of every frame."""

    s_mm: tuple[float, ...]
    depth_mm: tuple[float, ...]

    @staticmethod
    def of(f, s_lo: float = -120.0, s_hi: float = 120.0, step: float = 0.5) -> Profile:
        """The profile through ``f(s)`` sampled every ``step`` mm over [s_lo, s_hi]."""
        s = np.arange(s_lo, s_hi + step / 2, step)
        return Profile(tuple(float(v) for v in s), tuple(float(v) for v in f(s)))

    def table(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        """(s of the first entry, step, depth, slope d depth / d s) on a 0.05 mm grid."""
        return self._table

    @functools.cached_property
    def _table(self):
        return _profile_table(self.s_mm, self.depth_mm)

    def __call__(self, s) -> np.ndarray:
        s0, h, d, _ = self.table()
        return _on_grid(s, s0, h, d)

    def slope(self, s) -> np.ndarray:
        s0, h, _, g = self.table()
        return _on_grid(s, s0, h, g)

    def shifted(self, dz: float) -> Profile:
        return Profile(self.s_mm, tuple(v + dz for v in self.depth_mm))


@functools.lru_cache(maxsize=256)
def _profile_table(s_mm: tuple, depth_mm: tuple):
    from scipy.interpolate import PchipInterpolator  # noqa: PLC0415  (once per profile)

    if len(s_mm) == 1:
        s = np.array([s_mm[0] - 1.0, s_mm[0] + 1.0])
        return float(s[0]), 2.0, np.full(2, depth_mm[0]), np.zeros(2)
    f = PchipInterpolator(np.asarray(s_mm), np.asarray(depth_mm))
    h = 0.05
    s = np.arange(s_mm[0], s_mm[-1] + h / 2, h)
    return float(s[0]), h, f(s), f(s, 1)


def _on_grid(s, s0: float, h: float, v: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``v`` sampled every ``h`` from ``s0``, constant beyond its
    ends (np.interp without the search: the grid is uniform)."""
    x = np.clip((np.asarray(s, dtype=np.float64) - s0) * (1.0 / h), 0.0, len(v) - 1.000001)
    i = x.astype(np.int64)
    t = x - i
    return v[i] * (1.0 - t) + v[i + 1] * t


def _depth(v, s) -> np.ndarray:
    """A layer edge's depth at ``s``: a constant or a :class:`Profile`."""
    return v(s) if isinstance(v, Profile) else np.full(np.shape(s), float(v))


@dataclass(frozen=True)
class Layer:
    """A tissue occupying depths [top_mm, bottom_mm) below the skin (along the skin's inward
    normal), each a constant or a :class:`Profile` of the position ``s`` along the skin, over
    ``s_range_mm`` (None: all of it). Layers later in a model's list are painted over
    earlier ones, so a muscle of limited extent (a spindle) lies over the layer it sits in.
    The renderer expects each edge to be crossed once by an A-line, downward, unless
    ``steep``: an edge as steep as the A-lines (a septum beside a bone), which a line may
    cross from either side — the line's first stay in the layer is then painted, whichever
    edge it enters and leaves by."""

    tissue: Tissue
    top_mm: float | Profile
    bottom_mm: float | Profile
    s_range_mm: tuple[float, float] | None = None
    steep: bool = False

    def top(self, s) -> np.ndarray:
        return _depth(self.top_mm, s)

    def bottom(self, s) -> np.ndarray:
        return _depth(self.bottom_mm, s)


@dataclass(frozen=True)
class Slab:
    """An inclusion laid in the mould's curve: the annular sector between ``depth_mm`` and
    ``depth_mm + thickness_mm`` below a circle (cx, cy, radius), ``width_mm`` of arc long at its
    middle, centred on the angle ``centre_deg`` (about (cx, cy), clockwise from vertical).

    The bean curd is modelled this way, following the phantom's surface, so that a probe held
    normal to the skin crosses it along its thickness at every angle of the sweep (the paper
    measures 12.7 ± 0.35 mm over 71.5°, which a flat block under a tilting probe would not give).
    """

    tissue: Tissue
    cx: float
    cy: float
    radius: float
    depth_mm: float
    thickness_mm: float
    width_mm: float
    centre_deg: float = 0.0

    @property
    def half_angle_deg(self) -> float:
        mid = self.radius - self.depth_mm - self.thickness_mm / 2
        return math.degrees(self.width_mm / 2 / mid)

    def inside(self, x, y) -> np.ndarray:
        dx, dy = np.asarray(x) - self.cx, np.asarray(y) - self.cy
        outer = self.radius - self.depth_mm
        r2 = dx * dx + dy * dy
        out = (r2 <= outer * outer) & (r2 >= (outer - self.thickness_mm) ** 2)
        sel = np.flatnonzero(out)  # the angle only where the radius already fits (cheaper)
        ang = np.degrees(np.arctan2(dx.reshape(-1)[sel], dy.reshape(-1)[sel])) - self.centre_deg
        ok = np.abs((ang + 180.0) % 360.0 - 180.0) <= self.half_angle_deg
        flat = out.reshape(-1)
        flat[sel] = ok
        return out

    def as_layer(self, outline: Ellipse) -> Layer:
        """The slab as a :class:`Layer` of ``outline`` (a circle with the slab's centre and
        radius, as the bean curd's mould is): its depths below the skin, over the arc of the
        skin its angles span."""
        if not (outline.a == outline.b == self.radius and (outline.cx, outline.cy)
                == (self.cx, self.cy)):
            raise ValueError("a slab is a layer only of the circle it was laid in")
        lo, hi = (math.radians(self.centre_deg + k * self.half_angle_deg) * self.radius
                  for k in (-1, 1))
        return Layer(self.tissue, self.depth_mm, self.depth_mm + self.thickness_mm, (lo, hi))


@dataclass(frozen=True)
class Groove:
    """A groove turned into a cylindrical outline: ``width_mm`` wide along z, centred at
    ``z_mm``, ``depth_mm`` deep (the outline's radius less that, inside it). The ultrasound
    twin sees it (the one feature of a model that varies along z: it shows where the image
    plane is in z); the camera twin does not (a few millimetres of a calibration target)."""

    z_mm: float
    width_mm: float
    depth_mm: float


@dataclass(frozen=True)
class Model:
    """A phantom or a thigh: outline, tissues, and how it looks to the camera.

    ``surface_roughness_mm`` is extra depth scatter of the visible surface (the paper's wet
    tissue on the gelatin scatters points on one side); ``length_mm`` is its extent along z.
    ``medium`` is what surrounds the outline: None for air (an A-line that does not touch the
    skin brings nothing back), or a liquid the probe images through (a calibration target in
    its bath: the ultrasound twin renders it as a hard reflector seen across the water).
    ``tgc_db_cm_mhz`` is the time-gain compensation a sonographer would set for it (two-way
    gain 2 · this · f per cm of displayed depth): about a muscle's attenuation for the thigh,
    less for the weakly attenuating gelatin.
    """

    name: str
    description: str
    outline: Ellipse
    surface: Tissue
    layers: tuple[Layer, ...] = ()
    blocks: tuple[Slab, ...] = ()
    bones: tuple[tuple[Ellipse, Tissue], ...] = ()
    surface_roughness_mm: float = 0.0
    length_mm: float = 300.0
    params: dict = field(default_factory=dict)
    medium: Tissue | None = None
    grooves: tuple[Groove, ...] = ()
    tgc_db_cm_mhz: float = 1.1

    def all_layers(self) -> tuple[Layer, ...]:
        """The layers the ultrasound twin paints, in order: ``layers``, then the ``blocks``
        as layers of the outline."""
        return self.layers + tuple(b.as_layer(self.outline) for b in self.blocks)

def _bean_curd() -> Model:
    # Table 3: algebraic centre (16.932, −33.350), R 67.464 mm. The bean curd: about
    # 60 × 40 × 10 mm nominal, 12.7 mm measured, 8 mm under the gelatin surface, centred
    # under the arc the paper scans (θ −41.5 … 30°, i.e. about −10° about the phantom centre).
    # The 12.7 mm were measured on the scanner's images (1540 m/s): the block is 12.7 × its
    # speed of sound / 1540 thick, so that it shows 12.7 mm (less its slight compression).
    cx, cy, r = 16.932, -33.350, 67.5
    depth_top = 8.0
    shown = 12.7
    thick = shown * BEAN_CURD.speed_m_s / 1540.0
    block = Slab(BEAN_CURD, cx, cy, r, depth_top, thick, 60.0, centre_deg=-10.0)
    return Model("bean-curd", "bean-curd block (60 × 40 × 12.7 mm) in 3 % gelatin cast in the "
                 "piggy-bank mould, wet tissue on top (paper Figure 7, Table 3)",
                 Ellipse(cx, cy, r, r), GELATIN_3PCT, blocks=(block,),
                 surface_roughness_mm=0.8, tgc_db_cm_mhz=0.35,
                 params={"centre_mm": (cx, cy), "radius_mm": r, "block_thickness_mm": shown,
                         "block_physical_thickness_mm": round(thick, 3),
                         "block_width_mm": 60.0, "block_top_depth_mm": depth_top,
                         "speed_of_sound_m_s": {"gelatin": GELATIN_3PCT.speed_m_s,
                                                "bean curd": BEAN_CURD.speed_m_s}})


def _piggy_bank() -> Model:
    cx, cy, r = 17.839, -6.194, 65.5  # Table 1
    return Model("piggy-bank", "the piggy bank used as the phantom's mould (paper Figure 5, "
                 "Table 1): a rigid plastic shell", Ellipse(cx, cy, r, r), PLASTIC,
                 layers=(Layer(PLASTIC, 0.0, 2.0), Layer(AIR, 2.0, 500.0)), tgc_db_cm_mhz=0.5,
                 params={"centre_mm": (cx, cy), "radius_mm": r, "shell_mm": 2.0})


# The thigh's anatomy along the skin: s is the arc length from the outline's top (mm, + toward
# the subject's lateral side here); the sweep's probe centres cover s ≈ −36 … 24 mm and its
# images s ≈ −55 … 43 mm. Depths are along the skin's normal (layers parallel to the skin).
THIGH_RF_CENTRE_MM = -8.0  # the rectus femoris's middle, and its half-width (40 mm wide)
THIGH_RF_HALF_MM = 20.0
THIGH_RF_MAX_MM = 15.0  # its thickness at the middle (older adults: 13.3 ± 4.0 mm)
THIGH_FEMUR_S_MM = -6.0  # the femur's top lies under the sweep's middle …
THIGH_FEMUR_DEPTH_MM = 41.0  # … this deep below the skin, and its radius
THIGH_FEMUR_RADIUS_MM = 13.0
THIGH_FASCIA_MM = 1.0  # the fascia lata's and the deep aponeurosis's thickness
THIGH_APONEUROSIS_MM = 1.0
THIGH_EPIMYSIUM_MM = 0.3  # the rectus femoris's epimysium under it, between it and the vasti
THIGH_SEPTUM_MM = 0.3  # the septa beside it: as thick as the RF's epimysium
THIGH_VI_BEYOND_MM = 3.0  # the vastus intermedius's border meets the deep aponeurosis this far
# beside the femur's side (see _thigh)


def _thigh_profiles() -> dict[str, Profile]:
    """The thigh's layer edges as profiles along the skin (see the constants above)."""
    sc, half = THIGH_RF_CENTRE_MM, THIGH_RF_HALF_MM

    def skin(s):
        return 1.5 + 0.12 * np.sin(2 * np.pi * s / 37.0)

    def fat(s):  # subcutaneous fat 6.2 – 10.5 mm, 9.2 mm under the probe at θ = 0, thickest
        # laterally; its bottom (the fascia) tilts up to 6° from the skin
        return 8.3 + 2.0 * np.cos(2 * np.pi * (s - 25.0) / 150.0) \
            + 0.2 * np.sin(2 * np.pi * s / 40.0 + 1.0)

    def rf(s):  # a spindle (lens) across the thigh, 0 beyond its ends
        u = (s - sc) / half
        return THIGH_RF_MAX_MM * np.clip(1.0 - u * u, 0.0, None)

    def vasti(s):  # vastus medialis / lateralis under the fascia beside the RF (thicker laterally)
        return 9.0 + 5.0 / (1.0 + np.exp(-(s - sc) / 10.0))

    p = {"skin": Profile.of(skin)}
    p["fat"] = Profile.of(lambda s: skin(s) + fat(s))
    def gap(s):  # fascia to deep aponeurosis: the RF or the vasti, a rounded maximum
        a, b = rf(s), vasti(s)
        return 0.5 * (a + b + np.sqrt((a - b) ** 2 + 9.0))

    def rf_depth(s):  # the RF's bottom: its lens, reaching the aponeurosis where it is thick
        h = np.clip(0.5 + (rf(s) - vasti(s)) / 6.0, 0.0, 1.0)
        h = h * h * (3.0 - 2.0 * h)
        return rf(s) + (gap(s) - rf(s)) * h * (rf(s) > 0)

    fascia = THIGH_FASCIA_MM
    p["fascia"] = Profile.of(lambda s: skin(s) + fat(s) + fascia)
    p["rf_bottom"] = Profile.of(lambda s: skin(s) + fat(s) + fascia + rf_depth(s), step=0.25)
    p["central_top"] = Profile.of(lambda s: skin(s) + fat(s) + fascia + 0.45 * rf(s) - 0.3,
                                  step=0.25)
    p["central_bottom"] = p["central_top"].shifted(0.6)
    p["apo_top"] = Profile.of(lambda s: skin(s) + fat(s) + fascia + gap(s), step=0.25)
    p["apo_bottom"] = p["apo_top"].shifted(THIGH_APONEUROSIS_MM)
    return p


def _vi_profiles(outline: Ellipse, apo_bottom: Profile, femur: Ellipse, s_top: float,
                 outward_mm: float = 0.0) -> tuple[Profile, Profile, tuple[float, float]]:
    """The vastus intermedius's edges (see _thigh): its top, the deep aponeurosis or, beside
    the bone, the septum that bounds it; its bottom, where the skin's normal leaves the femur
    (the bone, painted over it, ends it at its surface); and its range of s: the normals
    through the femur's two sides.

    The femur's sides are its widest points across the thigh's anteroposterior axis (the
    skin's normal over the femur's top, ``s_top``); each septum runs from a side straight up
    to the deep aponeurosis, which it meets THIGH_VI_BEYOND_MM beside that axis' line
    through the side. ``outward_mm``: each septum's line moved that far outward (across the
    axis, away from it): the outer face of a septum of that thickness (its top profile)."""
    fx, fy, ux, uy = outline.surface_point(s_top)
    ux, uy = float(ux), float(uy)  # the anteroposterior axis, toward the skin
    vx, vy = uy, -ux  # across it, toward +s
    c = np.array([femur.cx, femur.cy])
    s = np.arange(-120.0, 120.0 + 0.125, 0.25)
    x, y, nx, ny = outline.surface_point(s)
    top = apo_bottom(s).copy()
    ends = []
    for side in (-1.0, 1.0):
        P = c + side * (femur.a + outward_mm) * np.array([vx, vy])
        lo_t, hi_t = 0.0, 80.0  # Q = P + t u + side·beyond v on the aponeurosis' underside
        for _ in range(60):
            tq = 0.5 * (lo_t + hi_t)
            Q = P + tq * np.array([ux, uy]) + side * THIGH_VI_BEYOND_MM * np.array([vx, vy])
            qs, qn = outline.surface_coords(Q[0], Q[1])
            lo_t, hi_t = (tq, hi_t) if qn > float(apo_bottom(qs)) else (lo_t, tq)
        # each normal (x, y) − n (nx, ny) against the segment P + λ (Q − P), λ ∈ [0, 1]
        d = Q - P
        den = -nx * d[1] + ny * d[0]
        rx, ry = P[0] - x, P[1] - y
        with np.errstate(divide="ignore", invalid="ignore"):
            n_at = (rx * d[1] - ry * d[0]) / den  # depth along the normal
            lam = (nx * ry - ny * rx) / den
        # (its line continued below the side too: the top stays continuous across the end of
        # the range, which an A-line's knots straddle)
        hit = (lam >= -1.0) & (lam <= 1.0) & np.isfinite(n_at)
        top = np.where(hit, np.maximum(top, n_at), top)
        ends.append(float(outline.surface_coords(P[0], P[1])[0]))
    inside = (s >= ends[0]) & (s <= ends[1])
    far = femur.ray_hit(x, y, -nx, -ny)  # the near side; the far one is 2 r beyond the chord's
    # middle: where it leaves the bone
    mid = (c[0] - x) * -nx + (c[1] - y) * -ny
    exit_ = np.where(np.isfinite(far), 2.0 * mid - far, np.nan)
    bottom = np.where(inside & np.isfinite(exit_), exit_, top)
    # beyond the range the edges only need to be finite and in order
    top_p = Profile(tuple(float(v) for v in s), tuple(float(v) for v in top))
    bot_p = Profile(tuple(float(v) for v in s), tuple(float(v) for v in np.maximum(bottom, top)))
    return top_p, bot_p, (ends[0], ends[1])


def _thigh(cx: float = 6.0, cy: float = -20.0) -> Model:
    # A mid-thigh cross-section of an older adult, anterior side up: wider than deep, and the
    # subject off-centre in the arch (the camera and force twins see this outline).
    a, b, rot = 82.0, 66.0, 4.0
    outline = Ellipse(cx, cy, a, b, rotation_deg=rot)
    p = _thigh_profiles()
    sc, half = THIGH_RF_CENTRE_MM, THIGH_RF_HALF_MM
    fx, fy, nx, ny = outline.surface_point(THIGH_FEMUR_S_MM)
    r_f = THIGH_FEMUR_RADIUS_MM
    down = THIGH_FEMUR_DEPTH_MM + r_f
    femur = (Ellipse(float(fx - down * nx), float(fy - down * ny), r_f, r_f), BONE)
    # The vastus intermedius arises from the anterior and lateral surfaces of the femoral
    # shaft and lies on it, under the rectus femoris; the vastus lateralis and medialis wrap
    # round it and lie on each side of it, deep to the aponeurosis, the medial surface of the
    # shaft being covered by the vastus medialis (Gray's Anatomy, 41st ed., Standring 2016:
    # the anterior compartment of the thigh). So the VI here lies on the femur: its deep
    # border is the bone's surface (the femur, painted over it, ends it wherever a line
    # meets the bone), and beside each side of the bone it ends in an intermuscular septum
    # against the vastus lateralis / medialis, rising from the bone's side to the deep
    # aponeurosis (_vi_profiles), steep to the beam (the anisotropy leaves little of its
    # specular echo; the septum's own tissue below scatters at any angle). Its edges are as
    # steep as the A-lines: a steep layer.
    vi_top, vi_bottom, vi_range = _vi_profiles(outline, p["apo_bottom"], femur[0],
                                               THIGH_FEMUR_S_MM)
    # Each septum is fascia: the VI's epimysium against the vastus lateralis's / medialis's
    # (every muscle is wrapped in its epimysium, and the vasti are separated by fascial
    # planes, hyperechoic lines in transverse images: Gray's Anatomy, 41st ed., the anterior
    # compartment of the thigh), so a THIGH_SEPTUM_MM sheet of the RF's epimysium's tissue
    # outside the VI's edge (between it and that edge moved outward), over the VI's range.
    septum_out, _, _ = _vi_profiles(outline, p["apo_bottom"], femur[0], THIGH_FEMUR_S_MM,
                                    outward_mm=THIGH_SEPTUM_MM)
    sf = THIGH_FEMUR_S_MM
    layers = (Layer(SKIN, 0.0, p["skin"]), Layer(FAT, p["skin"], p["fat"]),
              Layer(FASCIA, p["fat"], p["fascia"]),
              Layer(MUSCLE_VM, p["fascia"], p["apo_top"], (-1e3, sc)),
              Layer(MUSCLE_VL, p["fascia"], p["apo_top"], (sc, 1e3)),
              Layer(MUSCLE_RF, p["fascia"], p["rf_bottom"], (sc - half, sc + half)),
              Layer(EPIMYSIUM, p["rf_bottom"], p["rf_bottom"].shifted(THIGH_EPIMYSIUM_MM),
                    (sc - half, sc + half)),
              Layer(CENTRAL_APONEUROSIS, p["central_top"], p["central_bottom"],
                    (sc - 0.6 * half, sc + 0.6 * half)),
              Layer(APONEUROSIS, p["apo_top"], p["apo_bottom"]),
              # deep to the aponeurosis: the vastus medialis and lateralis beside the femur …
              Layer(MUSCLE_VM, p["apo_bottom"], 500.0, (-1e3, sf)),
              Layer(MUSCLE_VL, p["apo_bottom"], 500.0, (sf, 1e3)),
              # … and the vastus intermedius on it
              Layer(MUSCLE_VI, vi_top, vi_bottom, vi_range, steep=True),
              Layer(SEPTUM, septum_out, vi_top, vi_range, steep=True))
    return Model("thigh", "parametric human mid-thigh of an older adult: skin, subcutaneous "
                 "fat of varying thickness, fascia lata, a spindle-shaped rectus femoris in its "
                 "epimysium with "
                 "a central aponeurosis, vastus medialis and lateralis beside it, the deep "
                 "aponeurosis, vastus intermedius on the femur; elliptical outline 164 × 132 "
                 "mm, off-centre", outline, SKIN, layers=layers, bones=(femur,),
                 surface_roughness_mm=0.3,
                 params={"centre_mm": (cx, cy), "semi_axes_mm": (a, b), "rotation_deg": rot,
                         "rectus_femoris_mm": {"centre_s": sc, "width": 2 * half,
                                               "max_thickness": THIGH_RF_MAX_MM},
                         "femur_mm": {"s": THIGH_FEMUR_S_MM, "depth": THIGH_FEMUR_DEPTH_MM,
                                      "radius": r_f},
                         "layers": [t.tissue.name for t in layers]})


REFERENCE_RADIUS_MM = 50.0
REFERENCE_GROOVE_Z_MM = 40.0  # clear of the linear guide's home (0) and of its scan plane


def _reference_cylinder() -> Model:
    # The calibration target: a machined cylinder on the calibration fixture, whose spigot
    # sits in the arch's centre bore (coaxial with the θ axis), in a bath of water with 9.5 %
    # glycerol (speed of sound 1540 m/s at 20 °C, what the scanner assumes). A groove turned
    # into it at a drawn z of the linear guide (the fixture's face against the arch) shows
    # the ultrasound's image plane where it is along z (docs/calibration.md).
    r = REFERENCE_RADIUS_MM
    groove = Groove(REFERENCE_GROOVE_Z_MM, 4.0, 2.0)
    return Model("reference-cylinder", f"machined acetal cylinder, Ø {2 * r:.2f} mm, coaxial "
                 "with the arch axis on the calibration fixture, in a water–glycerol bath "
                 f"(1540 m/s), a {groove.width_mm:g} × {groove.depth_mm:g} mm groove at z = "
                 f"{groove.z_mm:g} mm", Ellipse(0.0, 0.0, r, r), ACETAL,
                 params={"centre_mm": (0.0, 0.0), "radius_mm": r, "medium": "water-glycerol",
                         "speed_of_sound_m_s": 1540.0,
                         "groove_mm": {"z": groove.z_mm, "width": groove.width_mm,
                                       "depth": groove.depth_mm}},
                 medium=WATER_GLYCEROL, grooves=(groove,))


def _dry_reference_cylinder() -> Model:
    # The same cylinder without its bath: what the daily check's camera looks at, and what
    # the probe finds when the bath was not filled (only air between it and the cylinder).
    m = _reference_cylinder()
    return dataclasses.replace(m, name="reference-cylinder-dry",
                               description=m.description.replace(
                                   "in a water–glycerol bath (1540 m/s)", "dry (no bath)"),
                               params={**m.params, "medium": "air"}, medium=None)


MODELS = {"bean-curd": _bean_curd(), "piggy-bank": _piggy_bank(), "thigh": _thigh(),
          "reference-cylinder": _reference_cylinder(),
          "reference-cylinder-dry": _dry_reference_cylinder()}
# The phantoms a subject scan may use (the reference cylinder is a calibration target)
SUBJECTS = ("bean-curd", "piggy-bank", "thigh")


def get_model(name: str) -> Model:
    """The model called ``name`` (bean-curd, piggy-bank, thigh)."""
    try:
        return MODELS[name]
    except KeyError:
        raise ConfigError(f"unknown phantom {name!r}: choose one of {', '.join(MODELS)}") from None
