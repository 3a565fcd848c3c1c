"""Fits of a table to the BRDF each export target renders (DESIGN §9.1).

Converting one Lambert + Cook–Torrance fit into every format afterwards loses the
metal/dielectric split (brass came out of glTF as a dark plastic). Here each target's
own model is fitted directly to the table: the cube-root error of :mod:`brdfedit.fit`
on a fixed subsample of the valid entries (at the bin reference angles), weighted as a
picture weighs them, cosθi·cosθo·sinθh·Δθh (:func:`_weights`), from several starts,
keeping the best:

``gltf`` — glTF 2.0 ``pbrMetallicRoughness`` (the specification's Appendix B)::

    α = roughness²,  V = 1/((cosθi + √(α² + (1−α²)cos²θi))(cosθo + √(α² + (1−α²)cos²θo)))
    s = (1 − cosθd)⁵,  F_d = 0.04 + 0.96 s,  F_m = b + (1 − b) s
    f = (1 − m)·[(1 − F_d)·b/π + F_d·V·D] + m·F_m·V·D

with D the GGX distribution, b the base colour (RGB) and m ``metallic``.

``mtlx`` — MaterialX ``standard_surface`` with base = 1, specular = 1, white
specular_color and no coat, sheen, subsurface or transmission: the same mix as glTF but
the dielectric's Fresnel is the exact one of ``specular_IOR`` (fitted, in
[:data:`IOR_MIN`, :data:`IOR_MAX`]) and the Smith term the height-correlated one
MaterialX's shaders use, ``G2 = 1/(1 + Λ(wi) + Λ(wo))``. The layering is the
(1 − F) approximation of standard_surface's albedo scaling; the metal's Fresnel is
Schlick's from base_color (standard_surface's artistic IOR with a white edge colour
is close to it).

``mitsuba`` — the better (lower loss) of Mitsuba 3's

- ``roughconductor``: f = F(cosθd; η_c)·D·G1(wi)·G1(wo)/(4 cosθi cosθo) with a real index
  η_c per channel (k = 0: Mitsuba's conductor Fresnel is then the exact dielectric one,
  whose normal-incidence value is the fitted coloured F0_c);
- ``roughplastic``: the same specular with one real η and an RGB ``specular_reflectance``,
  plus a diffuse base seen through the interface. Mitsuba's diffuse term is
  ρ/(1 − F_int)·t(cosθi)·t(cosθo)/(π η²), with t and F_int from its tables of the
  rough interface; the fit first uses t ≈ 1 − F (a smooth interface), then, when
  Mitsuba is installed, reads Mitsuba's own factor for the fitted (α, η) and refits
  the reflectances with it.

Every fit records which parameters ended at a bound of their range
(:attr:`ConsumerFit.at_bound`): such a value is the best the model can do, not a
measurement, and the reports say so.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from . import config, fileio, fit, merl, strictjson
from ._blas import with_single_threaded_blas
from .colours import LUMINANCE
from .errors import InputError

__all__ = [
    "CONSUMER_ENTRIES",
    "IOR_MAX",
    "IOR_MIN",
    "MITSUBA_PLUGINS",
    "PURE_TOLERANCE",
    "TARGETS",
    "ConsumerFit",
    "consumer_fit",
    "dielectric_fresnel",
    "eta_from_f0",
    "evaluate",
    "fit_target",
]

_LOG = logging.getLogger(__name__)

#: Export targets with a model of their own.
TARGETS: tuple[str, ...] = ("gltf", "mtlx", "mitsuba")
#: Mitsuba plugins the ``mitsuba`` target chooses from.
MITSUBA_PLUGINS: tuple[str, ...] = ("roughconductor", "roughplastic")
#: Entries of the table each fit uses (a fixed subsample of the geometric mask).
CONSUMER_ENTRIES = 6000
#: Range of the fitted indices of refraction (dielectric part of MaterialX, plastic).
IOR_MIN = 1.05
IOR_MAX = 3.0
#: Largest F0 of a conductor channel (η = (1 + √F0)/(1 − √F0) stays finite).
F0_MAX = 0.9999
#: glTF's fixed dielectric reflectance at normal incidence.
GLTF_DIELECTRIC_F0 = 0.04
_VERSION = "consumer-v1"
_ALPHA_STARTS: tuple[float, ...] = (0.01, 0.08, 0.35)
_METALLIC_STARTS: tuple[float, ...] = (0.05, 0.95)
_COS_EPS = 1e-7
# The optimiser works on log α; a value this close to a bound counts as "at the bound".
_BOUND_TOL = 1e-3


def eta_from_f0(f0: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Real index of refraction whose normal-incidence Fresnel reflectance is ``f0``."""
    root = np.sqrt(np.clip(np.asarray(f0, dtype=np.float64), 0.0, F0_MAX))
    return np.maximum((1.0 + root) / (1.0 - root), 1.0001)


def dielectric_fresnel(cos_t: npt.ArrayLike, eta: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unpolarised Fresnel reflectance of a real index ``eta`` > 1 seen from outside."""
    c = np.clip(np.asarray(cos_t, dtype=np.float64), _COS_EPS, 1.0)
    e = np.asarray(eta, dtype=np.float64)
    g = np.sqrt(np.maximum(e * e - 1.0 + c * c, 0.0))
    a = (g - c) / (g + c)
    b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
    return np.asarray(0.5 * a * a * (1.0 + b * b))


def _ggx_height_correlated(geo: fit.EntrySample, alpha: float) -> npt.NDArray[np.float64]:
    """G2/(4 cosθi cosθo) of GGX with the height-correlated Smith term."""
    ci = np.clip(geo.cos_i, _COS_EPS, 1.0)
    co = np.clip(geo.cos_o, _COS_EPS, 1.0)
    a2 = alpha * alpha

    def lam(c: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        tan2 = (1.0 - c * c) / (c * c)
        return np.asarray(0.5 * (np.sqrt(1.0 + a2 * tan2) - 1.0))

    return np.asarray(1.0 / (1.0 + lam(ci) + lam(co)) / (4.0 * ci * co))


def _separable_vis(model: str, geo: fit.EntrySample, alpha: float) -> npt.NDArray[np.float64]:
    """G1(wi)·G1(wo)/(4 cosθi cosθo) (the glTF V term for GGX)."""
    ci = np.clip(geo.cos_i, _COS_EPS, 1.0)
    co = np.clip(geo.cos_o, _COS_EPS, 1.0)
    g = fit.smith_g1(model, ci, alpha) * fit.smith_g1(model, co, alpha)
    return np.asarray(g / (4.0 * ci * co))


# --------------------------------------------------------------------- the models


@dataclass(frozen=True)
class _Model:
    """One target's model: parameter names, bounds (in the optimiser's space), values."""

    plugin: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    values: Callable[[npt.NDArray[np.float64], fit.EntrySample, str], npt.NDArray[np.float64]]
    starts: Callable[[npt.NDArray[np.float64]], list[npt.NDArray[np.float64]]]


def _log_alpha_bounds() -> tuple[float, float]:
    return math.log(fit.ALPHA_MIN), math.log(fit.ALPHA_MAX)


def _gltf_values(
    p: npt.NDArray[np.float64], geo: fit.EntrySample, distribution: str
) -> npt.NDArray[np.float64]:
    base, metallic, alpha = p[0:3, None], float(p[3]), math.exp(float(p[4]))
    spec = fit.distribution("ggx", geo.cos_h, alpha) * _separable_vis("ggx", geo, alpha)
    s5 = (1.0 - geo.cos_d) ** 5
    f_d = GLTF_DIELECTRIC_F0 + (1.0 - GLTF_DIELECTRIC_F0) * s5
    f_m = base + (1.0 - base) * s5[None]
    dielectric = (1.0 - f_d)[None] * base / np.pi + (f_d * spec)[None]
    return np.asarray((1.0 - metallic) * dielectric + metallic * f_m * spec[None])


def _mtlx_values(
    p: npt.NDArray[np.float64], geo: fit.EntrySample, distribution: str
) -> npt.NDArray[np.float64]:
    base, metallic, alpha, ior = p[0:3, None], float(p[3]), math.exp(float(p[4])), float(p[5])
    spec = fit.distribution("ggx", geo.cos_h, alpha) * _ggx_height_correlated(geo, alpha)
    s5 = (1.0 - geo.cos_d) ** 5
    f_d = dielectric_fresnel(geo.cos_d, ior)
    f_m = base + (1.0 - base) * s5[None]
    dielectric = (1.0 - f_d)[None] * base / np.pi + (f_d * spec)[None]
    return np.asarray((1.0 - metallic) * dielectric + metallic * f_m * spec[None])


def _conductor_values(
    p: npt.NDArray[np.float64], geo: fit.EntrySample, distribution: str
) -> npt.NDArray[np.float64]:
    f0, alpha = p[0:3], math.exp(float(p[3]))
    spec = fit.distribution(distribution, geo.cos_h, alpha) * _separable_vis(
        distribution, geo, alpha
    )
    fres = dielectric_fresnel(geo.cos_d[None], eta_from_f0(f0)[:, None])
    return np.asarray(fres * spec[None])


def _plastic_parts(
    p: npt.NDArray[np.float64], geo: fit.EntrySample, distribution: str
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(specular shape F·D·G/(4 cosθi cosθo), diffuse factor t(θi)t(θo)/(π η²)), each (n,)."""
    alpha, eta = math.exp(float(p[6])), float(p[7])
    spec = fit.distribution(distribution, geo.cos_h, alpha) * _separable_vis(
        distribution, geo, alpha
    )
    spec = spec * dielectric_fresnel(geo.cos_d, eta)
    t = (1.0 - dielectric_fresnel(geo.cos_i, eta)) * (1.0 - dielectric_fresnel(geo.cos_o, eta))
    return spec, t / (np.pi * eta * eta)


def _plastic_values(
    p: npt.NDArray[np.float64], geo: fit.EntrySample, distribution: str
) -> npt.NDArray[np.float64]:
    spec, diffuse = _plastic_parts(p, geo, distribution)
    # p[0:3] is the effective diffuse reflectance ρ/(1 − F_int) of the smooth interface.
    return np.asarray(p[0:3, None] * diffuse[None] + p[3:6, None] * spec[None])


def _metal_dielectric_starts(kd0: npt.NDArray[np.float64], extra: tuple[float, ...]) -> Any:
    starts = []
    la = [math.log(a) for a in _ALPHA_STARTS]
    for m in _METALLIC_STARTS:
        base = np.clip(kd0 if m < 0.5 else np.full(3, 0.6), 0.01, 0.99)
        for a in la:
            starts.append(np.array([*base, m, a, *extra]))
    return starts


_LA_MIN, _LA_MAX = _log_alpha_bounds()
_MODELS: dict[str, _Model] = {
    "gltf": _Model(
        "pbrMetallicRoughness",
        ("base_r", "base_g", "base_b", "metallic", "log_alpha"),
        (0.0, 0.0, 0.0, 0.0, _LA_MIN),
        (1.0, 1.0, 1.0, 1.0, _LA_MAX),
        _gltf_values,
        lambda kd0: _metal_dielectric_starts(kd0, ()),
    ),
    "mtlx": _Model(
        "standard_surface",
        ("base_r", "base_g", "base_b", "metalness", "log_alpha", "specular_IOR"),
        (0.0, 0.0, 0.0, 0.0, _LA_MIN, IOR_MIN),
        (1.0, 1.0, 1.0, 1.0, _LA_MAX, IOR_MAX),
        _mtlx_values,
        lambda kd0: _metal_dielectric_starts(kd0, (1.5,)),
    ),
    "roughconductor": _Model(
        "roughconductor",
        ("f0_r", "f0_g", "f0_b", "log_alpha"),
        (0.0, 0.0, 0.0, _LA_MIN),
        (F0_MAX, F0_MAX, F0_MAX, _LA_MAX),
        _conductor_values,
        lambda kd0: [np.array([0.6, 0.6, 0.6, math.log(a)]) for a in _ALPHA_STARTS],
    ),
    "roughplastic": _Model(
        "roughplastic",
        ("diffuse_r", "diffuse_g", "diffuse_b", "spec_r", "spec_g", "spec_b", "log_alpha", "eta"),
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, _LA_MIN, IOR_MIN),
        (1.0, 1.0, 1.0, fit.SPECULAR_MAX, fit.SPECULAR_MAX, fit.SPECULAR_MAX, _LA_MAX, IOR_MAX),
        _plastic_values,
        lambda kd0: [np.array([*kd0, 1.0, 1.0, 1.0, math.log(a), 1.5]) for a in _ALPHA_STARTS],
    ),
}


# ----------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class ConsumerFit:
    """A table fitted to one export target's own BRDF.

    Attributes
    ----------
    target
        ``"gltf"``, ``"mtlx"`` or ``"mitsuba"``.
    plugin
        The target's model: ``pbrMetallicRoughness``, ``standard_surface``,
        ``roughconductor`` or ``roughplastic``.
    distribution
        Microfacet distribution, ``"ggx"`` or ``"beckmann"`` (glTF and MaterialX: GGX).
    params
        The target's own parameters, by the names its format uses (colours as RGB
        lists): glTF ``baseColorFactor``, ``metallicFactor``, ``roughnessFactor``;
        MaterialX ``base_color``, ``metalness``, ``specular_roughness``,
        ``specular_IOR``; Mitsuba ``alpha`` and ``eta`` (RGB for a conductor),
        ``specular_reflectance`` and ``diffuse_reflectance`` (plastic).
    at_bound
        Parameter name → ``"lower"`` or ``"upper"`` for those that ended at a bound of
        their range (RGB parameters are named per channel, e.g. ``baseColorFactor[0]``).
    error, relative_error
        The loss and relative error of :func:`brdfedit.fit.loss_terms` on the fitted
        entries.
    candidates
        For ``mitsuba``: each plugin tried and its relative error.
    n_entries, seconds, source
        Entries fitted, wall time, what was fitted.
    check
        The image-space check (:class:`brdfedit.mitsuba.ImageCheck` as a dict), once made.
    """

    target: str
    plugin: str
    distribution: str
    params: dict[str, Any]
    at_bound: dict[str, str] = field(default_factory=dict)
    error: float = math.nan
    relative_error: float = math.nan
    candidates: dict[str, float] = field(default_factory=dict)
    n_entries: int = 0
    seconds: float = 0.0
    source: str = ""
    check: dict[str, Any] | None = None
    raw: tuple[float, ...] = ()

    def with_check(self, check: dict[str, Any]) -> ConsumerFit:
        """A copy carrying an image-space check."""
        data = self.to_dict()
        data["check"] = dict(check)
        return ConsumerFit.from_dict(data)

    def values(self, geo: fit.EntrySample) -> npt.NDArray[np.float64]:
        """The fitted model's BRDF (sr⁻¹) on ``geo``, shape (3, n); 0 below the horizon."""
        model = _MODELS[self.target if self.target != "mitsuba" else self.plugin]
        out = _evaluate_raw(self, model, np.asarray(self.raw, dtype=np.float64), geo)
        above = (geo.cos_i > 0) & (geo.cos_o > 0)
        return np.where(above[None], out, 0.0)

    def evaluate_dirs(self, wi: npt.ArrayLike, wo: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """BRDF values (sr⁻¹) for local directions (..., 3) → (..., 3)."""
        a = np.asarray(wi, dtype=np.float64)
        b = np.asarray(wo, dtype=np.float64)
        lead = np.broadcast_shapes(a.shape, b.shape)[:-1]
        geo = fit.EntrySample.from_directions(
            np.broadcast_to(a, (*lead, 3)), np.broadcast_to(b, (*lead, 3))
        )
        return self.values(geo).T.reshape(*lead, 3)

    def specular_probability(self) -> float:
        """Share of the specular lobe for sampling (luminance of the lobes at normal incidence)."""
        p = self.params
        if self.plugin == "roughconductor":
            return 0.98
        if self.plugin == "roughplastic":
            f0 = (float(p["eta"]) - 1.0) ** 2 / (float(p["eta"]) + 1.0) ** 2
            s = float(LUMINANCE @ np.asarray(p["specular_reflectance"])) * f0
            d = float(LUMINANCE @ np.asarray(p["diffuse_reflectance"]))
        else:
            key = "metallicFactor" if self.target == "gltf" else "metalness"
            base = np.asarray(p["baseColorFactor" if self.target == "gltf" else "base_color"])
            m = float(p[key])
            s = m * float(LUMINANCE @ base) + (1.0 - m) * GLTF_DIELECTRIC_F0
            d = (1.0 - m) * float(LUMINANCE @ base)
        return min(max(s / (s + d), 0.02), 0.98) if s + d > 0 else 0.5

    @property
    def alpha(self) -> float:
        """The distribution's α."""
        if self.target == "gltf":
            return float(self.params["roughnessFactor"]) ** 2
        if self.target == "mtlx":
            return float(self.params["specular_roughness"]) ** 2
        return float(self.params["alpha"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "target": self.target,
            "plugin": self.plugin,
            "distribution": self.distribution,
            "params": self.params,
            "at_bound": dict(self.at_bound),
            "error": float(self.error),
            "relative_error": float(self.relative_error),
            "candidates": dict(self.candidates),
            "n_entries": int(self.n_entries),
            "seconds": float(self.seconds),
            "source": self.source,
            "check": self.check,
            "raw": [float(v) for v in self.raw],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ConsumerFit:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        InputError
            If a field is missing or malformed.
        """
        try:
            return cls(
                target=str(data["target"]),
                plugin=str(data["plugin"]),
                distribution=str(data["distribution"]),
                params=dict(data["params"]),
                at_bound={str(k): str(v) for k, v in dict(data.get("at_bound", {})).items()},
                error=strictjson.number_or_nan(data.get("error")),
                relative_error=strictjson.number_or_nan(data.get("relative_error")),
                candidates={
                    str(k): strictjson.number_or_nan(v)
                    for k, v in dict(data.get("candidates", {})).items()
                },
                n_entries=int(data.get("n_entries", 0)),
                seconds=float(data.get("seconds", 0.0)),
                source=str(data.get("source", "")),
                check=dict(data["check"]) if data.get("check") else None,
                raw=tuple(float(v) for v in data["raw"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"malformed consumer fit ({exc!r})") from None

    def bound_note(self) -> str:
        """One line naming the parameters at a bound, or "" when none is."""
        if not self.at_bound:
            return ""
        items = ", ".join(f"{k} at its {v} bound" for k, v in self.at_bound.items())
        return f"{self.target} ({self.plugin}): {items}"


# -------------------------------------------------------------------------- fitting


def _evaluate_raw(
    result: ConsumerFit, model: _Model, p: npt.NDArray[np.float64], geo: fit.EntrySample
) -> npt.NDArray[np.float64]:
    if model.plugin == "roughplastic" and "diffuse_factor" in result.params:
        return _plastic_exact(p, geo, result.distribution, result.params["diffuse_factor"])
    return model.values(p, geo, result.distribution)


def _plastic_exact(
    p: npt.NDArray[np.float64],
    geo: fit.EntrySample,
    distribution: str,
    factor: dict[str, Any],
) -> npt.NDArray[np.float64]:
    """The plastic with Mitsuba's own diffuse factor (a table over cosθ, see _mitsuba_factor)."""
    spec, _ = _plastic_parts(p, geo, distribution)
    cos = np.asarray(factor["cos"], dtype=np.float64)
    g = np.asarray(factor["g"], dtype=np.float64)
    scale = float(factor["scale"])
    gi = np.interp(np.clip(geo.cos_i, 0.0, 1.0), cos, g)
    go = np.interp(np.clip(geo.cos_o, 0.0, 1.0), cos, g)
    diffuse = scale * gi * go
    return np.asarray(p[0:3, None] * diffuse[None] + p[3:6, None] * spec[None])


def _mitsuba_factor(alpha: float, eta: float, distribution: str) -> dict[str, Any] | None:
    """Mitsuba's roughplastic diffuse factor f_d/ρ = scale·g(cosθi)·g(cosθo), read from it.

    Mitsuba's factor is 1/(1 − F_int)·t(cosθi)·t(cosθo)/(π η²) with t from its rough
    transmittance table: separable, so it is read at (c, 1) for c on a grid and
    normalised by its value at (1, 1). None when Mitsuba is not installed.
    """
    try:
        from . import mitsuba as bm
    except ImportError as exc:
        _LOG.info("roughplastic: Mitsuba not available (%s); smooth-interface factor kept", exc)
        return None
    mi = bm.mi
    bsdf = mi.load_dict(
        {
            "type": "roughplastic",
            "distribution": distribution,
            "alpha": alpha,
            "int_ior": eta,
            "ext_ior": 1.0,
            "diffuse_reflectance": {"type": "rgb", "value": 0.5},
            "specular_reflectance": {"type": "rgb", "value": 0.0},
            "nonlinear": False,
        }
    )
    ctx = mi.BSDFContext()
    cos = np.linspace(0.0, 1.0, 65)
    g = np.empty_like(cos)
    for i, c in enumerate(cos):
        ci = max(float(c), 1e-4)
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(math.sqrt(1.0 - ci * ci), 0.0, ci)
        si.n = mi.Normal3f(0, 0, 1)
        si.sh_frame = mi.Frame3f(si.n)
        value = bsdf.eval(ctx, si, mi.Vector3f(0.0, 0.0, 1.0))
        g[i] = float(value[0]) / 0.5  # f·cosθo with cosθo = 1
    top = g[-1]
    if not top > 0:
        return None
    # f_d/ρ at (ci, co) = g(ci)·g(co)/g(1): scale = 1/g(1) with g normalised to g(1)·(g/g(1)).
    return {"cos": cos.tolist(), "g": (g / math.sqrt(top)).tolist(), "scale": 1.0}


def _at_bounds(
    names: tuple[str, ...], x: npt.NDArray[np.float64], lower: Any, upper: Any
) -> dict[str, str]:
    out: dict[str, str] = {}
    for name, v, lo, hi in zip(names, x, lower, upper, strict=True):
        span = hi - lo
        if v <= lo + _BOUND_TOL * span:
            out[name] = "lower"
        elif v >= hi - _BOUND_TOL * span:
            out[name] = "upper"
    return out


def _weights(geo: fit.EntrySample) -> npt.NDArray[np.float64]:
    """Loss weights of the entries: what a picture of the material weighs them by.

    A picture under one light sees one θd (every θd bin counts alike); within it, the
    pixels of a shape spread over normals, i.e. over half vectors, by solid angle
    (sinθh dθh, with the MERL θh bins' width 2i + 1 for θh ∝ i²), and each pixel's
    radiance carries cosθi (the light) and its area cosθo (the view). So the weight is
    cosθi·cosθo·sinθh·Δθh. Without it the densely binned specular peak (θh ∝ i²) and
    the grazing entries outweigh the body of the lobe, and the fitted body comes out
    too bright (gray-plastic by about 30 %).
    """
    if geo.index is None:
        return geo.weights
    ih = geo.index // (merl.SHAPE[1] * merl.SHAPE[2])
    sin_h = np.sqrt(np.maximum(1.0 - geo.cos_h**2, 0.0))
    return np.asarray(geo.weights * (2.0 * ih + 1.0) * np.maximum(sin_h, 1e-4))


def _least_squares(
    model: _Model,
    rho: npt.NDArray[np.float64],
    geo: fit.EntrySample,
    distribution: str,
    starts: list[npt.NDArray[np.float64]],
    values: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] | None = None,
    free: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.float64]:
    """The best of the starts (bounded trust-region least squares on the cube-root loss)."""
    w = _weights(geo)
    sqrt_w = np.sqrt(w / (3.0 * float(np.sum(w))))
    target = np.cbrt(rho)
    lower = np.asarray(model.lower, dtype=np.float64)
    upper = np.asarray(model.upper, dtype=np.float64)
    evaluate = values or (lambda p: model.values(p, geo, distribution))
    mask = np.ones(lower.size, dtype=bool) if free is None else free
    best_x, best_cost = None, math.inf
    for p0 in starts:
        full = np.clip(np.asarray(p0, dtype=np.float64), lower + 1e-6, upper - 1e-6)

        def residuals(q: npt.NDArray[np.float64], full: Any = full) -> npt.NDArray[np.float64]:
            p = full.copy()
            p[mask] = q
            m = np.maximum(evaluate(p), 0.0)
            return np.asarray((sqrt_w[None] * (np.cbrt(m) - target)).ravel())

        try:
            result = least_squares(
                residuals,
                full[mask],
                bounds=(lower[mask], upper[mask]),
                method="trf",
                x_scale="jac",
                ftol=1e-9,
                xtol=1e-9,
                gtol=1e-9,
                max_nfev=150,
            )
        except (ValueError, np.linalg.LinAlgError) as exc:
            _LOG.warning("%s fit from %s failed: %s", model.plugin, p0, exc)
            continue
        if result.cost < best_cost:
            best_cost = result.cost
            best_x = full.copy()
            best_x[mask] = result.x
    if best_x is None:
        raise InputError(f"the {model.plugin} fit failed from every start")
    return best_x


def _params(target: str, plugin: str, x: npt.NDArray[np.float64]) -> dict[str, Any]:
    """The format's own parameter names and values of an optimiser vector."""
    alpha = math.exp(
        float(x[4 if target in ("gltf", "mtlx") else (3 if plugin == "roughconductor" else 6)])
    )
    if target == "gltf":
        return {
            "baseColorFactor": [float(v) for v in x[0:3]],
            "metallicFactor": float(x[3]),
            "roughnessFactor": math.sqrt(alpha),
        }
    if target == "mtlx":
        return {
            "base_color": [float(v) for v in x[0:3]],
            "metalness": float(x[3]),
            "specular_roughness": math.sqrt(alpha),
            "specular_IOR": float(x[5]),
        }
    if plugin == "roughconductor":
        return {
            "alpha": alpha,
            "eta": [float(v) for v in eta_from_f0(x[0:3])],
            "f0": [float(v) for v in x[0:3]],
        }
    return {
        "alpha": alpha,
        "eta": float(x[7]),
        "diffuse_reflectance": [float(v) for v in x[0:3]],
        "specular_reflectance": [float(v) for v in x[3:6]],
    }


_BOUND_NAMES: dict[str, tuple[str, ...]] = {
    "gltf": (
        "baseColorFactor[0]",
        "baseColorFactor[1]",
        "baseColorFactor[2]",
        "metallicFactor",
        "roughnessFactor",
    ),
    "mtlx": (
        "base_color[0]",
        "base_color[1]",
        "base_color[2]",
        "metalness",
        "specular_roughness",
        "specular_IOR",
    ),
    "roughconductor": ("f0[0]", "f0[1]", "f0[2]", "alpha"),
    "roughplastic": (
        "diffuse_reflectance[0]",
        "diffuse_reflectance[1]",
        "diffuse_reflectance[2]",
        "specular_reflectance[0]",
        "specular_reflectance[1]",
        "specular_reflectance[2]",
        "alpha",
        "eta",
    ),
}

# Bounds that are the quantity's natural end, not a limit of the fit: a black channel
# or a pure metal/dielectric is a real answer, and is reported only as a value.
_NATURAL_BOUNDS: dict[str, set[tuple[str, str]]] = {
    "gltf": {("metallicFactor", "lower"), ("metallicFactor", "upper")},
    "mtlx": {("metalness", "lower"), ("metalness", "upper")},
}


#: glTF and MaterialX: the free fit's metallic is rounded to 0 or 1 (the glTF
#: specification means values between for blends at transitions) when the pure fit's
#: relative error is within this fraction of the free fit's.
PURE_TOLERANCE = 0.05


def _prefer_pure(
    model: _Model,
    data: npt.NDArray[np.float64],
    geo: fit.EntrySample,
    distribution: str,
    x: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """The free fit ``x``, or its metallic rounded to 0 or 1 when that fits nearly as well.

    A dark dielectric and a dark metal are nearly the same function (a metal of base
    colour 0.03 against glTF's dielectric 0.04), so a free fit may call a black plastic
    a metal; but no metal reflects less at normal incidence than the dielectric does, so
    such a "metal" is refitted as a pure dielectric.
    """

    def rel(p: npt.NDArray[np.float64]) -> float:
        return fit.loss_terms(model.values(p, geo, distribution), data, _weights(geo))[1]

    def dark_metal(p: npt.NDArray[np.float64]) -> bool:
        return bool(p[3] > 0.5 and float(LUMINANCE @ p[0:3]) < GLTF_DIELECTRIC_F0)

    def pure(m: float) -> npt.NDArray[np.float64]:
        mask = np.ones(x.size, dtype=bool)
        mask[3] = False
        lo = np.asarray(model.lower, dtype=np.float64)
        hi = np.asarray(model.upper, dtype=np.float64)
        lo[3], hi[3] = m - 1e-6, m + 1e-6  # held by the mask
        held = _Model(model.plugin, model.names, tuple(lo), tuple(hi), model.values, model.starts)
        start = x.copy()
        start[3] = m
        starts = [start] + [np.array([*start[:4], math.log(a), *start[5:]]) for a in _ALPHA_STARTS]
        out = _least_squares(held, data, geo, distribution, starts, free=mask)
        out[3] = m
        return out

    if dark_metal(x):
        return pure(0.0)
    rounded = pure(1.0 if x[3] >= 0.5 else 0.0)
    if not dark_metal(rounded) and rel(rounded) <= rel(x) * (1.0 + PURE_TOLERANCE):
        return rounded
    return x


@with_single_threaded_blas
def fit_target(
    rho: npt.ArrayLike,
    geo: fit.EntrySample,
    target: str,
    distribution: str = "ggx",
    source: str = "",
    exact_plastic: bool = True,
) -> ConsumerFit:
    """Fit values ``rho`` (3, n, sr⁻¹) on the pairs ``geo`` to ``target``'s own model.

    Parameters
    ----------
    rho
        Physical BRDF values of the valid entries, shape (3, n).
    geo
        Their geometry (:class:`brdfedit.fit.EntrySample`).
    target
        ``"gltf"``, ``"mtlx"`` or ``"mitsuba"``.
    distribution
        Mitsuba's microfacet distribution (glTF and MaterialX are GGX).
    source
        Recorded in the result.
    exact_plastic
        Mitsuba's plastic: refit with Mitsuba's own diffuse factor when it is installed.
    """
    t0 = time.perf_counter()
    if target not in TARGETS:
        raise InputError(f"unknown export target {target!r} (known: {', '.join(TARGETS)})")
    if distribution not in fit.MODELS:
        raise InputError(f"unknown distribution {distribution!r} (known: {', '.join(fit.MODELS)})")
    data = np.maximum(np.asarray(rho, dtype=np.float64), 0.0)
    if data.shape != (3, geo.n) or geo.n < 16:
        raise InputError(
            f"values must have shape (3, n >= 16) for {geo.n} entries, got {data.shape}"
        )
    kd0 = np.clip(np.pi * np.percentile(data, 10, axis=1), 1e-3, 0.95)
    plugins = (target,) if target != "mitsuba" else MITSUBA_PLUGINS
    dist = distribution if target == "mitsuba" else "ggx"
    results: list[ConsumerFit] = []
    for plugin in plugins:
        model = _MODELS[plugin]
        x = _least_squares(model, data, geo, dist, model.starts(kd0))
        if plugin in _NATURAL_BOUNDS:
            x = _prefer_pure(model, data, geo, dist, x)
        params = _params(target, plugin, x)
        if plugin == "roughplastic" and exact_plastic:
            # Mitsuba's diffuse factor for the fitted (α, η): refit everything with it,
            # then the reflectances with the factor of the refitted (α, η), the one the
            # export's plugin will use.
            factor = _mitsuba_factor(math.exp(float(x[6])), float(x[7]), dist)
            for free in (None, np.array([True] * 6 + [False, False])):
                if factor is None:
                    break

                def exact(p: npt.NDArray[np.float64], factor: Any = factor) -> Any:
                    return _plastic_exact(p, geo, dist, factor)

                x = _least_squares(model, data, geo, dist, [x], values=exact, free=free)
                if free is None:
                    factor = _mitsuba_factor(math.exp(float(x[6])), float(x[7]), dist)
            if factor is not None:
                params = _params(target, plugin, x)
                params["diffuse_factor"] = factor
        bounds = _at_bounds(_BOUND_NAMES[plugin], x, model.lower, model.upper)
        natural = _NATURAL_BOUNDS.get(plugin, set())
        bounds = {k: v for k, v in bounds.items() if (k, v) not in natural}
        trial = ConsumerFit(
            target=target,
            plugin=model.plugin,
            distribution=dist,
            params=params,
            at_bound=bounds,
            raw=tuple(float(v) for v in x),
            source=source,
        )
        values = trial.values(geo)
        loss, rel = fit.loss_terms(values, data, _weights(geo))
        results.append(ConsumerFit(**{**trial.__dict__, "error": loss, "relative_error": rel}))
    best = min(results, key=lambda r: r.error)
    candidates = {r.plugin: r.relative_error for r in results} if len(results) > 1 else {}
    return ConsumerFit(
        **{
            **best.__dict__,
            "candidates": candidates,
            "n_entries": geo.n,
            "seconds": time.perf_counter() - t0,
        }
    )


def evaluate(result: ConsumerFit, geo: fit.EntrySample) -> npt.NDArray[np.float64]:
    """The fitted model's values (3, n) on ``geo`` (:meth:`ConsumerFit.values`)."""
    return result.values(geo)


# -------------------------------------------------------------------------- caching


def _key(table: merl.MerlBRDF, target: str, distribution: str, n_entries: int) -> str:
    digest = hashlib.sha256(np.ascontiguousarray(table.stored).tobytes())
    digest.update(f"{_VERSION}-{target}-{distribution}-{n_entries}".encode())
    digest.update(inspect.getsource(sys.modules[__name__]).encode())
    digest.update(inspect.getsource(fit.distribution).encode())
    digest.update(inspect.getsource(fit.smith_g1).encode())
    return digest.hexdigest()[:24]


def _cache_path(key: str) -> Path:
    folder = config.cache_dir() / "fits"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"consumer-{key}.json"


def consumer_fit(
    table: merl.MerlBRDF,
    target: str,
    distribution: str = "ggx",
    *,
    n_entries: int = CONSUMER_ENTRIES,
    use_cache: bool = True,
    source: str = "",
) -> ConsumerFit:
    """Fit a MERL table to an export target's own model (cached like :func:`brdfedit.fit.fit`).

    Raises
    ------
    InputError
        For an unknown target or distribution, or too few measured entries.
    """
    key = _key(table, target, distribution, n_entries) if use_cache else ""
    if use_cache:
        path = _cache_path(key)
        if path.is_file():
            try:
                cached = ConsumerFit.from_dict(json.loads(path.read_text()))
                return ConsumerFit(**{**cached.__dict__, "source": source or cached.source})
            except (OSError, ValueError, InputError) as exc:
                _LOG.warning("ignoring damaged consumer fit cache entry %s: %s", path, exc)
    index = fit.sample_entries(n_entries)
    stored = table.stored.reshape(3, -1)[:, index]
    measured = np.all(stored >= 0.0, axis=0)
    if int(np.count_nonzero(measured)) < max(16, n_entries // 100):
        where = f"{table.path}: " if table.path else ""
        raise InputError(
            f"{where}too few measured entries to fit: {int(np.count_nonzero(measured))} "
            f"of {n_entries} sampled"
        )
    geo = fit.EntrySample.from_index(index[measured])
    rho = stored[:, measured] * merl.SCALE[:, None]
    result = fit_target(rho, geo, target, distribution, source=source)
    if use_cache:
        try:
            fileio.write_text(_cache_path(key), strictjson.dumps(result.to_dict()))
        except InputError as exc:  # a cache that cannot be written only costs time
            _LOG.warning("could not cache consumer fit: %s", exc)
    return result
