"""Evaluating and sampling a MERL table as a renderer's BSDF (no renderer needed).

The pieces behind the Mitsuba 3 plugin (:mod:`brdfedit.mitsuba`), kept free of any
Mitsuba import so that scene files can be written, and the math tested, without it:

- :class:`TableEvaluator`: f(wi, wo) of a MERL table exactly as our GLSL renderer reads
  it (``shaders/brdf.glsl``): Rusinkiewicz angles in the local frame, the index math of
  :mod:`brdfedit.merl` with φd folded into [0, π) by reciprocity, trilinear
  interpolation between bin samples (θ clamped, φd wrapped), unmeasured entries
  replaced by their nearest measured neighbour
  (:func:`brdfedit.render.texture.prepare_table`), results clamped ≥ 0, physical units
  (sr⁻¹, the MERL colour scale applied).
- :class:`SamplingLobe` and :func:`mixture_pdf`: a mixture of a microfacet half-vector
  lobe (GGX or Beckmann normal distribution, roughness α) and a cosine-weighted lobe;
  the pdf is the density of exactly what :meth:`SamplingLobe.sample` draws, so any lobe
  parameters give unbiased estimates and a good fit only lowers noise.
- :func:`lobe_from_fit`: the lobe of a fitted Cook–Torrance model
  (:class:`brdfedit.fit.FitResult`); :func:`bsdf_xml`, the ``<bsdf type="merl">``
  element of a Mitsuba scene file, and :func:`table_scene_xml`, a scene whose material
  becomes that element.

The evaluator works one direction pair per call with plain float math on a float32
table, because Mitsuba's ``scalar_rgb`` variant calls a Python BSDF once per sample.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Protocol
from xml.sax.saxutils import quoteattr

import numpy as np
import numpy.typing as npt

from . import merl
from .errors import InputError
from .render.texture import prepare_table

__all__ = [
    "DISTRIBUTIONS",
    "PLUGIN_NAME",
    "FittedLobe",
    "SamplingLobe",
    "TableEvaluator",
    "bsdf_xml",
    "lobe_from_fit",
    "mixture_pdf",
    "table_scene_xml",
]

#: The plugin's type name in Mitsuba scene files.
PLUGIN_NAME = "merl"
#: Microfacet normal distributions the sampling lobe can use.
DISTRIBUTIONS: tuple[str, ...] = ("ggx", "beckmann")
# Smallest α the lobe accepts: below it D(h) overflows float64 at the peak.
_ALPHA_MIN = 1e-3
# The mixture always keeps some probability for each lobe, so that neither pdf is 0
# where the table is not.
_PROB_MIN = 0.02
_PROB_MAX = 0.98
_INV_PI = 1.0 / math.pi
_HALF_PI = 0.5 * math.pi


class TableEvaluator:
    """Per-direction-pair evaluation of a MERL table, as the GLSL renderer does it.

    Parameters
    ----------
    table
        A :class:`brdfedit.merl.MerlBRDF` or physical values of shape (3, 90, 90, 180)
        (negative or non-finite entries are unmeasured).

    Notes
    -----
    The prepared table is float32, (θh, θd, φd, RGBA) flattened; it is read through a
    ``memoryview`` so that one element costs one Python float, not a numpy scalar.
    """

    def __init__(self, table: merl.MerlBRDF | npt.ArrayLike) -> None:
        data = prepare_table(table if isinstance(table, merl.MerlBRDF) else np.asarray(table))
        self.prepared: npt.NDArray[np.float32] = data
        self._flat = memoryview(np.ascontiguousarray(data).reshape(-1))  # type: ignore[arg-type]

    def __call__(
        self, wi: tuple[float, float, float], wo: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        """BRDF value (sr⁻¹, RGB) for local directions (n = +z); 0 below the horizon.

        Parameters
        ----------
        wi, wo
            Unit vectors in the local frame.
        """
        ax, ay, az = wi
        bx, by, bz = wo
        if az <= 0.0 or bz <= 0.0:
            return (0.0, 0.0, 0.0)
        hx, hy, hz = ax + bx, ay + by, az + bz
        norm = math.sqrt(hx * hx + hy * hy + hz * hz)
        hx, hy, hz = hx / norm, hy / norm, hz / norm
        sin_h = math.hypot(hx, hy)
        theta_h = math.atan2(sin_h, hz)
        # Rotate wi into the half vector's frame (by −φh about z, then −θh about y).
        if sin_h > 0.0:
            cp, sp = hx / sin_h, hy / sin_h
        else:
            cp, sp = 1.0, 0.0
        x1 = cp * ax + sp * ay
        y1 = -sp * ax + cp * ay
        x2 = hz * x1 - sin_h * az
        z2 = sin_h * x1 + hz * az
        theta_d = math.atan2(math.hypot(x2, y1), z2)
        phi_d = math.atan2(y1, x2) % math.pi  # reciprocity folds φd into [0, π)
        return self.lookup(theta_h, theta_d, phi_d)

    def lookup(self, theta_h: float, theta_d: float, phi_d: float) -> tuple[float, float, float]:
        """Trilinear table value (RGB) at Rusinkiewicz angles in radians.

        Sample i of each axis sits at continuous coordinate i: uh = sqrt(θh/(π/2))·90,
        ud = θd/(π/2)·90 (both clamped to [0, 89]), up = φd/π·180 (wrapping).
        """
        uh = min(max(math.sqrt(max(theta_h, 0.0) / _HALF_PI) * merl.N_THETA_H, 0.0), 89.0)
        ud = min(max(theta_d / _HALF_PI * merl.N_THETA_D, 0.0), 89.0)
        up = (phi_d % math.pi) / math.pi * merl.N_PHI_D
        h0 = min(int(uh), merl.N_THETA_H - 2)
        d0 = min(int(ud), merl.N_THETA_D - 2)
        p0f = math.floor(up)
        fh, fd, fp = uh - h0, ud - d0, up - p0f
        p0 = int(p0f) % merl.N_PHI_D
        p1 = (p0 + 1) % merl.N_PHI_D
        flat = self._flat
        n_p, n_d = merl.N_PHI_D, merl.N_THETA_D
        r = g = b = 0.0
        for dh, wh in ((0, 1.0 - fh), (1, fh)):
            for dd, wd in ((0, 1.0 - fd), (1, fd)):
                row = ((h0 + dh) * n_d + d0 + dd) * n_p
                w_hd = wh * wd
                for p, wp in ((p0, 1.0 - fp), (p1, fp)):
                    w = w_hd * wp
                    i = (row + p) * 4
                    r += w * flat[i]
                    g += w * flat[i + 1]
                    b += w * flat[i + 2]
        return (max(r, 0.0), max(g, 0.0), max(b, 0.0))


@dataclass(frozen=True)
class SamplingLobe:
    """A mixture of a microfacet half-vector lobe and a cosine-weighted lobe.

    Attributes
    ----------
    distribution
        ``"ggx"`` or ``"beckmann"``: the normal distribution D(h) sampled ∝ D(h)·cosθh.
    alpha
        Roughness α of D, in [1e-3, 1] (clamped).
    specular_probability
        Probability of sampling the microfacet lobe, in [0.02, 0.98] (clamped).
    """

    distribution: str = "ggx"
    alpha: float = 0.3
    specular_probability: float = 0.5

    def __post_init__(self) -> None:
        if self.distribution not in DISTRIBUTIONS:
            raise InputError(
                f"sampling distribution must be one of {', '.join(DISTRIBUTIONS)}, "
                f"found {self.distribution!r}"
            )
        if not (math.isfinite(self.alpha) and math.isfinite(self.specular_probability)):
            raise InputError("sampling lobe parameters must be finite numbers")
        object.__setattr__(self, "alpha", float(min(max(self.alpha, _ALPHA_MIN), 1.0)))
        p = min(max(self.specular_probability, _PROB_MIN), _PROB_MAX)
        object.__setattr__(self, "specular_probability", float(p))

    def ndf(self, cos_h: float) -> float:
        """D(h) for a half vector at cosθh = ``cos_h`` (sr⁻¹; ∫ D cosθh dω = 1)."""
        if cos_h <= 0.0:
            return 0.0
        a2 = self.alpha * self.alpha
        c2 = cos_h * cos_h
        tan2 = (1.0 - c2) / c2
        if self.distribution == "ggx":
            t = a2 + tan2
            return a2 / (math.pi * c2 * c2 * t * t)
        return math.exp(-tan2 / a2) / (math.pi * a2 * c2 * c2)

    def sample(
        self, wi: tuple[float, float, float], u_lobe: float, u1: float, u2: float
    ) -> tuple[float, float, float] | None:
        """Draw an outgoing direction for ``wi`` (local frame, z up).

        Parameters
        ----------
        wi
            The fixed direction (unit, z > 0).
        u_lobe, u1, u2
            Uniform numbers in [0, 1): the first picks the lobe, the others the direction.

        Returns
        -------
        tuple or None
            The unit direction, or None when the reflected direction falls below the
            horizon (the sample is then lost, and :func:`mixture_pdf` accounts for it).
        """
        if u_lobe < self.specular_probability:
            a2 = self.alpha * self.alpha
            if self.distribution == "ggx":
                tan2 = a2 * u1 / max(1.0 - u1, 1e-12)
            else:
                tan2 = -a2 * math.log(max(1.0 - u1, 1e-300))
            cos_h = 1.0 / math.sqrt(1.0 + tan2)
            sin_h = math.sqrt(max(1.0 - cos_h * cos_h, 0.0))
            phi = 2.0 * math.pi * u2
            hx, hy, hz = sin_h * math.cos(phi), sin_h * math.sin(phi), cos_h
            d = wi[0] * hx + wi[1] * hy + wi[2] * hz
            wo = (2.0 * d * hx - wi[0], 2.0 * d * hy - wi[1], 2.0 * d * hz - wi[2])
        else:
            r = math.sqrt(u1)
            phi = 2.0 * math.pi * u2
            wo = (r * math.cos(phi), r * math.sin(phi), math.sqrt(max(1.0 - u1, 0.0)))
        if wo[2] <= 0.0:
            return None
        return wo


def mixture_pdf(
    lobe: SamplingLobe, wi: tuple[float, float, float], wo: tuple[float, float, float]
) -> float:
    """Density (per steradian) of :meth:`SamplingLobe.sample` drawing ``wo`` for ``wi``.

    p = P_s · D(h)·cosθh / (4·|wo·h|) + (1 − P_s) · cosθo/π, with h = (wi + wo)/|wi + wo|;
    0 when either direction is below the horizon.
    """
    if wi[2] <= 0.0 or wo[2] <= 0.0:
        return 0.0
    hx, hy, hz = wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2]
    norm = math.sqrt(hx * hx + hy * hy + hz * hz)
    cos_h = hz / norm
    wo_h = (wo[0] * hx + wo[1] * hy + wo[2] * hz) / norm
    p = lobe.specular_probability
    spec = lobe.ndf(cos_h) * cos_h / (4.0 * max(wo_h, 1e-12))
    return p * spec + (1.0 - p) * wo[2] * _INV_PI


class FittedLobe(Protocol):
    """What :func:`lobe_from_fit` reads of a fit; :class:`brdfedit.fit.FitResult` is one."""

    @property
    def model(self) -> str:
        """``"ggx"`` or ``"beckmann"``."""
        ...

    @property
    def roughness(self) -> float:
        """The distribution's α."""
        ...

    def lobe_weights(self) -> tuple[float, float]:
        """Probabilities (diffuse, specular), summing to 1."""
        ...


def lobe_from_fit(fit: FittedLobe) -> SamplingLobe:
    """The sampling lobe of a fitted Lambert + Cook–Torrance model.

    Parameters
    ----------
    fit
        A :class:`brdfedit.fit.FitResult` (or anything with its ``model``,
        ``roughness`` and ``lobe_weights()``).

    Notes
    -----
    The lobe's probability is the fit's own specular share,
    :meth:`brdfedit.fit.FitResult.lobe_weights`: its share of the albedo at normal
    incidence, the luminance of ks·F̄ for the microfacet term (∫ D·G/(4cosθi·cosθo)·cosθo
    dω ≈ 1 when G ≈ 1, and F̄ the cosine-weighted average of Schlick's Fresnel) against
    that of ρd for the diffuse term.
    """
    return SamplingLobe(str(fit.model), float(fit.roughness), float(fit.lobe_weights()[1]))


def bsdf_xml(filename: str, lobe: SamplingLobe | None = None, bsdf_id: str = "material") -> str:
    """The ``<bsdf type="merl">`` element of a Mitsuba 3 scene file.

    Parameters
    ----------
    filename
        The MERL file, as the scene should name it (relative paths resolve against the
        scene file's folder).
    lobe
        Sampling lobe to write; without it the plugin fits one to the table on load.
    bsdf_id
        The element's ``id`` (for ``<ref id=…/>``).
    """
    parts = [
        f"<bsdf type={quoteattr(PLUGIN_NAME)} id={quoteattr(bsdf_id)}>",
        f'    <string name="filename" value={quoteattr(filename)}/>',
    ]
    if lobe is not None:
        parts += [
            f'    <string name="distribution" value={quoteattr(lobe.distribution)}/>',
            f'    <float name="alpha" value="{lobe.alpha:.6g}"/>',
            f'    <float name="specular_probability" value="{lobe.specular_probability:.6g}"/>',
        ]
    parts.append("</bsdf>")
    return "\n".join(parts)


def table_scene_xml(
    scene_xml: str, filename: str, lobe: SamplingLobe | None = None, bsdf_id: str = "material"
) -> str:
    """A Mitsuba 3 scene that renders the table: its ``<bsdf id=bsdf_id>`` becomes ``merl``.

    Parameters
    ----------
    scene_xml
        A scene file's text with a top-level ``<bsdf>`` of id ``bsdf_id`` (for example
        :func:`brdfedit.export.mitsuba_scene_xml` of a fit).
    filename
        The MERL file as the scene should name it (relative to the scene's folder).
    lobe
        The sampling lobe to write (e.g. :func:`lobe_from_fit`); None lets the plugin fit
        one on load.

    Raises
    ------
    InputError
        If the scene has no such ``<bsdf>`` element.
    """
    root = ET.fromstring(scene_xml)
    for index, child in enumerate(list(root)):
        if child.tag == "bsdf" and child.get("id") == bsdf_id:
            root.remove(child)
            root.insert(index, ET.fromstring(bsdf_xml(filename, lobe, bsdf_id)))
            break
    else:
        raise InputError(f"scene has no top-level <bsdf id={bsdf_id!r}> to replace")
    ET.indent(root)
    comment = (
        f"<!-- brdfedit export: the MERL table {filename} through the '{PLUGIN_NAME}' "
        "BSDF plugin; run `import brdfedit.mitsuba` before mitsuba.load_file() -->\n"
    )
    return comment + ET.tostring(root, encoding="unicode") + "\n"
