"""Test materials from outside the MERL gamut, made in memory (no data files).

Most captured materials do not come from MERL and many lie outside the convex hull of
the MERL materials (DESIGN §5.1). To test editing from there without shipping data, this
module makes such materials as in-memory :class:`brdfedit.merl.MerlBRDF` tables, three
ways:

- **Analytic tables**: Lambert plus a Cook–Torrance microfacet lobe (GGX or Beckmann
  distribution, Schlick Fresnel, height-correlated Smith shadowing), tabulated at the
  MERL bin reference angles, at parameters MERL lacks (very rough bright metal,
  saturated coloured plastics, very dark glossy, an ideal white diffuser).
- **Pushed presets**: a preset's coordinates moved past the nearest facet of the hull
  along its outward normal, reconstructed with all of the preset's residual.
- **Extrapolated blends**: two presets A and B blended past B, α = α_A + t·(α_B − α_A)
  with t > 1 chosen so that the point leaves the hull, reconstructed in the space's
  log-relative mapping (z = z_A + t·(z_B − z_A), residuals included).

"Outside" is judged against :func:`reference_hull`, the convex hull of the published
MERL coordinates *and* of our own projections of the 100 presets, so a material outside
it is outside either hull by at least its margin (in x = L/100).

Example::

    from brdfedit import synthetic
    table = synthetic.outside_material("ggx-rough-silver")
    names = synthetic.OUTSIDE_NAMES
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.special import erf

from . import merl
from .errors import InputError
from .hull import Hull, load_hull, published_merl_coordinates

__all__ = [
    "DEFAULT_MARGIN",
    "OUTSIDE_NAMES",
    "Microfacet",
    "beckmann_ndf",
    "extrapolated_blend",
    "ggx_ndf",
    "iter_outside_materials",
    "microfacet_brdf",
    "microfacet_table",
    "outside_material",
    "outside_materials",
    "push_outside",
    "reference_hull",
    "smith_lambda",
]

_LOG = logging.getLogger(__name__)

#: Default distance (in x = L/100) by which pushed presets and blends leave the hull.
DEFAULT_MARGIN = 0.03
#: Cosines below this count as grazing: they are clamped in denominators.
_MIN_COSINE = 1e-6
#: Rounds of re-projection when placing a point past the hull (the reconstruction is
#: not exactly linear in x, so the first try can fall a little short).
_PLACEMENT_ROUNDS = 6

Distribution = Literal["ggx", "beckmann"]


# ----------------------------------------------------------------- microfacet model


@dataclass(frozen=True)
class Microfacet:
    """Lambert plus one Cook–Torrance lobe.

    ρ(ωi, ωo) = diffuse/π + k_s·D(θh)·F(θd)·G(ωi, ωo) / (4 cosθi cosθo), per RGB
    channel.

    Attributes
    ----------
    diffuse
        Lambertian albedo per channel, each in [0, 1] (the diffuse term is diffuse/π).
    specular
        Schlick's F0 per channel, each in [0, 1] (0.04 for a dielectric; a metal's
        colour).
    roughness
        α of the distribution, > 0 (GGX: α; Beckmann: the RMS slope m).
    distribution
        ``"ggx"`` or ``"beckmann"``.
    lobe_weight
        k_s ≥ 0, the weight of the microfacet lobe (0: pure Lambert; Schlick's grazing
        term would otherwise add a lobe even at F0 = 0).
    """

    diffuse: tuple[float, float, float] = (0.0, 0.0, 0.0)
    specular: tuple[float, float, float] = (0.04, 0.04, 0.04)
    roughness: float = 0.1
    distribution: Distribution = "ggx"
    lobe_weight: float = 1.0

    def __post_init__(self) -> None:
        for label, value in (("diffuse", self.diffuse), ("specular", self.specular)):
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != (3,) or not np.all((arr >= 0.0) & (arr <= 1.0)):
                raise InputError(f"{label} must be 3 numbers in [0, 1], found {value!r}")
        if not (np.isfinite(self.roughness) and self.roughness > 0.0):
            raise InputError(f"roughness must be a finite number > 0, found {self.roughness!r}")
        if not (np.isfinite(self.lobe_weight) and self.lobe_weight >= 0.0):
            raise InputError(
                f"lobe_weight must be a finite number >= 0, found {self.lobe_weight!r}"
            )
        if self.distribution not in ("ggx", "beckmann"):
            raise InputError(
                f"distribution must be 'ggx' or 'beckmann', found {self.distribution!r}"
            )


def ggx_ndf(cos_h: npt.ArrayLike, alpha: float) -> npt.NDArray[np.float64]:
    """GGX (Trowbridge–Reitz) normal distribution D(θh), sr⁻¹; ∫ D cosθh dω = 1."""
    c2 = np.asarray(cos_h, dtype=np.float64) ** 2
    a2 = alpha * alpha
    return np.where(c2 > 0.0, a2 / (np.pi * (c2 * (a2 - 1.0) + 1.0) ** 2), 0.0)


def beckmann_ndf(cos_h: npt.ArrayLike, m: float) -> npt.NDArray[np.float64]:
    """Beckmann normal distribution D(θh) with RMS slope m, sr⁻¹; ∫ D cosθh dω = 1."""
    c = np.clip(np.asarray(cos_h, dtype=np.float64), 0.0, 1.0)
    c2 = np.maximum(c * c, _MIN_COSINE**2)
    tan2 = (1.0 - c2) / c2
    value = np.exp(-tan2 / (m * m)) / (np.pi * m * m * c2 * c2)
    return np.where(c > 0.0, value, 0.0)


def smith_lambda(
    cos_theta: npt.ArrayLike, roughness: float, distribution: Distribution
) -> npt.NDArray[np.float64]:
    """Smith's Λ(θ) of a direction for the given distribution (dimensionless, ≥ 0)."""
    c = np.clip(np.asarray(cos_theta, dtype=np.float64), _MIN_COSINE, 1.0)
    tan = np.sqrt(np.maximum(1.0 - c * c, 0.0)) / c
    if distribution == "ggx":
        return 0.5 * (np.sqrt(1.0 + (roughness * tan) ** 2) - 1.0)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        a = 1.0 / (roughness * tan)
        value = 0.5 * (erf(a) - 1.0) + np.exp(-a * a) / (2.0 * a * np.sqrt(np.pi))
    # Λ → 0 at normal incidence (a → ∞), where the closed form reads 0/0 or ∞·0.
    return np.where(np.isfinite(a), np.maximum(value, 0.0), 0.0)


def _lobe(
    params: Microfacet,
    cos_h: npt.NDArray[np.float64],
    cos_d: npt.NDArray[np.float64],
    cos_i: npt.NDArray[np.float64],
    cos_o: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """ρ per channel, shape (3, ...), from the four cosines (0 below the horizon)."""
    if params.distribution == "ggx":
        d = ggx_ndf(cos_h, params.roughness)
    else:
        d = beckmann_ndf(cos_h, params.roughness)
    g = 1.0 / (
        1.0
        + smith_lambda(cos_i, params.roughness, params.distribution)
        + smith_lambda(cos_o, params.roughness, params.distribution)
    )
    ci = np.maximum(cos_i, _MIN_COSINE)
    co = np.maximum(cos_o, _MIN_COSINE)
    shape = (3,) + (1,) * np.ndim(cos_h)
    f0 = np.asarray(params.specular, dtype=np.float64).reshape(shape)
    fresnel = f0 + (1.0 - f0) * (1.0 - np.clip(cos_d, 0.0, 1.0)) ** 5
    kd = np.asarray(params.diffuse, dtype=np.float64).reshape(shape)
    rho = kd / np.pi + params.lobe_weight * fresnel * (d * g / (4.0 * ci * co))
    above = (cos_i > 0.0) & (cos_o > 0.0)
    return np.where(above, rho, 0.0)


def microfacet_brdf(
    params: Microfacet, wi: npt.ArrayLike, wo: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Evaluate the model for direction pairs in the local frame (n = +z).

    Parameters
    ----------
    params
        The model.
    wi, wo
        Directions, shape (..., 3) (normalised here).

    Returns
    -------
    ndarray
        ρ in sr⁻¹, shape (..., 3); 0 where either direction is below the horizon.
    """
    a = np.asarray(wi, dtype=np.float64)
    b = np.asarray(wo, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    h = a + b
    norm = np.linalg.norm(h, axis=-1, keepdims=True)
    h = np.where(norm > 0.0, h / np.where(norm > 0.0, norm, 1.0), np.array([0.0, 0.0, 1.0]))
    rho = _lobe(params, h[..., 2], np.sum(a * h, axis=-1), a[..., 2], b[..., 2])
    return np.moveaxis(rho, 0, -1)


@lru_cache(maxsize=1)
def _grid_cosines() -> tuple[npt.NDArray[np.float64], ...]:
    # cosθh, cosθd, cosθi, cosθo at the bin reference angles (φh = 0).
    th, td, _ = merl.reference_grid()
    out = (np.cos(th), np.cos(td), *merl._reference_cosines())
    for arr in out:
        arr.setflags(write=False)
    return out


def microfacet_table(params: Microfacet) -> merl.MerlBRDF:
    """The model tabulated at the MERL bin reference angles (all entries valid)."""
    cos_h, cos_d, cos_i, cos_o = _grid_cosines()
    return merl.MerlBRDF.from_rgb(_lobe(params, cos_h, cos_d, cos_i, cos_o))


#: Analytic materials at parameters MERL lacks.
_ANALYTIC: dict[str, Microfacet] = {
    # Rough bright metals: MERL's metals are all fairly smooth.
    "ggx-rough-silver": Microfacet(specular=(0.95, 0.93, 0.88), roughness=0.6),
    "ggx-rough-gold": Microfacet(specular=(1.0, 0.71, 0.29), roughness=0.9),
    # Saturated coloured plastics, glossy and satin.
    "ggx-saturated-red-plastic": Microfacet(diffuse=(0.8, 0.03, 0.03), roughness=0.05),
    "beckmann-saturated-green-plastic": Microfacet(
        diffuse=(0.03, 0.5, 0.05), roughness=0.15, distribution="beckmann"
    ),
    # Very dark and very glossy.
    "beckmann-dark-glossy": Microfacet(
        diffuse=(0.005, 0.005, 0.005), roughness=0.03, distribution="beckmann"
    ),
    # An ideal white diffuser (no lobe).
    "lambert-white": Microfacet(diffuse=(0.95, 0.95, 0.95), lobe_weight=0.0),
}

#: Presets pushed past the hull: preset → margin (x = L/100).
_PUSHED: dict[str, tuple[str, float]] = {
    "pushed-blue-fabric": ("blue-fabric", DEFAULT_MARGIN),
    "pushed-gold-metallic-paint": ("gold-metallic-paint", DEFAULT_MARGIN),
    "pushed-gray-plastic": ("gray-plastic", 0.1),
}

#: Blends extrapolated past B: name → (A, B, margin).
_BLENDS: dict[str, tuple[str, str, float]] = {
    "blend-gray-plastic-past-chrome": ("gray-plastic", "chrome", DEFAULT_MARGIN),
    "blend-pink-fabric-past-black-phenolic": ("pink-fabric", "black-phenolic", DEFAULT_MARGIN),
}

#: Names of all the outside materials :func:`outside_material` makes.
OUTSIDE_NAMES: tuple[str, ...] = (*_ANALYTIC, *_PUSHED, *_BLENDS)


# ------------------------------------------------------------------------- placement


@lru_cache(maxsize=1)
def reference_hull() -> Hull:
    """The hull of the published MERL coordinates and of our projections of the presets.

    Returns
    -------
    brdfedit.hull.Hull
        A point outside it by d (``violation``) is outside both the published-coordinate
        hull and the own-coordinate hull by at least d.
    """
    from .space import load_space

    space = load_space()
    own = space.alpha_to_lab(space.training_alpha)[:, :, 0] / 100.0
    _, published = published_merl_coordinates()
    # load_hull() is one of the two (the editing hull); both are named explicitly so the
    # guarantee holds whichever it is.
    points = np.unique(np.concatenate([published / 100.0, own, load_hull().points]), axis=0)
    return Hull(points)


def _violation(x: npt.NDArray[np.float64]) -> float:
    return float(reference_hull().violation(x))


def push_outside(table: merl.MerlBRDF, margin: float = DEFAULT_MARGIN) -> merl.MerlBRDF:
    """Move a material's coordinates past the nearest hull facet and reconstruct it.

    The point moves along the outward normal of the facet whose plane is nearest (or, if
    it is already outside, of the most violated one) until it lies ``margin`` beyond
    it; a and b are kept. The table is rebuilt relative to the source with all of its
    residual, then re-projected to check the distance (and pushed further if the
    reconstruction fell short).

    Parameters
    ----------
    table
        Source material.
    margin
        Required :meth:`Hull.violation` of the result, in x = L/100, > 0.

    Returns
    -------
    MerlBRDF
        A table whose projection lies at least ``margin`` outside :func:`reference_hull`.
    """
    from .space import load_space

    if not margin > 0.0:
        raise InputError(f"margin must be > 0, found {margin!r}")
    space = load_space()
    h = reference_hull()
    projection = space.project(table)
    lab = projection.lab.copy()
    facet = int(np.argmax(h.A @ projection.x - h.b))
    normal = h.A[facet]
    result = table
    for _ in range(_PLACEMENT_ROUNDS):
        x = lab[:, 0] / 100.0
        # Step along the facet normal to ``margin`` past the plane (plus a hair).
        step = (h.b[facet] - normal @ x) + 1.02 * margin
        lab[:, 0] += 100.0 * max(step, 0.0) * normal
        result = space.reconstruct(lab, projection, 1.0, carry=table)
        reached = space.project(result).x
        if _violation(reached) >= margin:
            return result
        # The reconstruction is not linear in x: aim further by the shortfall.
        lab[:, 0] += 100.0 * (margin - float(normal @ reached - h.b[facet])) * normal
    _LOG.warning("push_outside: reached only %.4f of margin %.4f", _violation(reached), margin)
    return result


def extrapolated_blend(
    table_a: merl.MerlBRDF, table_b: merl.MerlBRDF, margin: float = DEFAULT_MARGIN
) -> tuple[merl.MerlBRDF, float]:
    """Blend two materials past B, far enough to leave the hull by ``margin``.

    The blend is linear in the space's log-relative mapping, z = z_A + t·(z_B − z_A)
    (so its coefficients are α_A + t·(α_B − α_A) and the residuals blend too), with
    t > 1 the smallest value (within a few re-projections) for which the result lies
    ``margin`` outside :func:`reference_hull`.

    Returns
    -------
    table, t
        The blend (entries outside the space's mask carried over from B) and t.

    Raises
    ------
    InputError
        If the line from A through B does not leave the hull past B (B is not on the
        far side), or ``margin`` is not > 0.
    """
    from .space import load_space

    if not margin > 0.0:
        raise InputError(f"margin must be > 0, found {margin!r}")
    space = load_space()
    h = reference_hull()
    pa, pb = space.project(table_a), space.project(table_b)
    za, zb = space.to_z(pa.rho), space.to_z(pb.rho)
    xa, d = pa.x, pb.x - pa.x
    slope = h.A @ d
    room = h.b - h.A @ xa
    ahead = slope > 1e-12
    if not np.any(ahead):
        raise InputError("the line from A through B never leaves the hull")
    # The line leaves the hull at t_exit; past it the violation grows at ≥ that slope.
    exit_facet = np.flatnonzero(ahead)[np.argmin(room[ahead] / slope[ahead])]
    t = max(float(room[exit_facet] / slope[exit_facet]), 1.0) + margin / float(slope[exit_facet])
    flat_mask = space.mask.reshape(-1)
    blend = table_b
    for _ in range(_PLACEMENT_ROUNDS):
        rho = space.from_z(za + t * (zb - za))
        stored = table_b.stored.reshape(3, -1).copy()
        stored[:, flat_mask] = rho / merl.SCALE[:, None]
        blend = merl.MerlBRDF(stored=stored.reshape(3, *merl.SHAPE))
        shortfall = margin - _violation(space.project(blend).x)
        if shortfall <= 0.0:
            return blend, t
        t += 1.05 * shortfall / float(slope[exit_facet])
    _LOG.warning("extrapolated_blend: short of margin %.4f at t = %.3f", margin, t)
    return blend, t


# ---------------------------------------------------------------------- named set


def outside_material(name: str) -> merl.MerlBRDF:
    """Make one of the named outside materials (see :data:`OUTSIDE_NAMES`).

    Analytic ones take well under a second; pushed presets and blends a few seconds
    (the neural presets are tabulated and projected).

    Raises
    ------
    InputError
        For an unknown name.
    """
    from . import nbrdf

    if name in _ANALYTIC:
        return microfacet_table(_ANALYTIC[name])
    if name in _PUSHED:
        preset, margin = _PUSHED[name]
        return push_outside(nbrdf.preset(preset), margin)
    if name in _BLENDS:
        a, b, margin = _BLENDS[name]
        return extrapolated_blend(nbrdf.preset(a), nbrdf.preset(b), margin)[0]
    raise InputError(f"unknown outside material: {name} (known: {', '.join(OUTSIDE_NAMES)})")


def iter_outside_materials(
    names: Iterable[str] | None = None,
) -> Iterator[tuple[str, merl.MerlBRDF]]:
    """Yield (name, table) one at a time (35 MB each; keeps memory low)."""
    for name in OUTSIDE_NAMES if names is None else names:
        yield name, outside_material(name)


def outside_materials(names: Iterable[str] | None = None) -> dict[str, merl.MerlBRDF]:
    """All (or the named) outside materials as a dict name → table."""
    return dict(iter_outside_materials(names))
