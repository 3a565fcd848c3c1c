"""Fits of tabulated BRDFs to analytic microfacet models (Lambert + Cook–Torrance).

The models (``model`` is ``"beckmann"`` or ``"ggx"``), for unit directions ``wi``, ``wo``
in the local frame (normal +z), half vector ``h = (wi + wo)/‖wi + wo‖``,
``cosθi = wi_z``, ``cosθo = wo_z``, ``cosθh = h_z``, ``cosθd = wi·h``::

    f_c(wi, wo) = ρd_c / π
                + ks_c · F(cosθd) · D(cosθh) · G1(cosθi) · G1(cosθo) / (4 cosθi cosθo)

per channel c (R, G, B), with

- Schlick's Fresnel ``F = F0 + (1 − F0)(1 − cosθd)⁵``, one achromatic F0 ∈ [0, 1];
- GGX (Trowbridge–Reitz) ``D = α² / (π (cos²θh (α² − 1) + 1)²)`` and its exact Smith
  term ``G1(c) = 2c / (c + sqrt(α² + (1 − α²)c²))``;
- Beckmann ``D = exp(−tan²θh / α²) / (π α² cos⁴θh)`` and Walter et al.'s (2007)
  rational approximation of its Smith term, with ``a = 1/(α tanθ)``:
  ``G1 = (3.535a + 2.181a²)/(1 + 2.276a + 2.577a²)`` for ``a < 1.6``, else 1;
- *separable* Smith shadowing ``G = G1(wi)·G1(wo)`` (as Mitsuba 3's microfacet plugins
  use, so that an export to its rough plugins evaluates the same function).

Parameters: RGB diffuse albedo ρd, RGB specular scale ks, one roughness α (the
distribution's own α, not a "perceptual" roughness) and F0.

Loss (DESIGN §8–9; the cube-root metric of Fores et al. 2012), over a fixed subsample
``S`` of the table's valid entries at the bin reference angles (φh = 0), with cosine
weights ``w_e = cosθi·cosθo``::

    loss = Σ_{e∈S} Σ_c w_e (∛f_c(e) − ∛ρ_c(e))² / (3 Σ_{e∈S} w_e)

and the relative error ``sqrt(loss / (Σ w_e ∛ρ_c(e)² / (3 Σ w_e)))``: the cube-root RMS
error as a fraction of the cube-root RMS of the data (0 = exact, 1 = as bad as f = 0).
The fit minimises the loss with ``scipy.optimize.least_squares`` (trust-region
reflective, bounds, analytic Jacobian) from :data:`STARTS` roughness starts and keeps
the best. Fits of tables are cached in the user cache, keyed by the table's content,
the model, the subsample and this module's source.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from . import config, fileio, merl, strictjson
from ._blas import with_single_threaded_blas
from .colours import LUMINANCE
from .errors import InputError

__all__ = [
    "ALPHA_MAX",
    "ALPHA_MIN",
    "DIFFUSE_MAX",
    "FIT_ENTRIES",
    "FIT_VERSION",
    "MODELS",
    "SPECULAR_MAX",
    "STARTS",
    "EntrySample",
    "FitResult",
    "distribution",
    "fit",
    "fit_entries",
    "fit_key",
    "load_cached_fit",
    "loss_terms",
    "model_values",
    "sample_entries",
    "smith_g1",
]

_LOG = logging.getLogger(__name__)

#: The analytic models.
MODELS: tuple[str, ...] = ("beckmann", "ggx")
#: Bumped when the fitting changes in a way the source hash would not show.
FIT_VERSION = "fit-v1"
#: Entries of the table used by :func:`fit` (a fixed random subsample of the valid ones).
FIT_ENTRIES = 20000
#: Bounds of the roughness α.
ALPHA_MIN = 1e-3
ALPHA_MAX = 1.0
#: Upper bound of the diffuse albedo and of the specular scale (per channel).
DIFFUSE_MAX = 1.0
SPECULAR_MAX = 50.0
#: Roughness starts of the multi-start fit.
STARTS: tuple[float, ...] = (0.01, 0.08, 0.35)
#: Seed of the entry subsample (the same entries for every table).
SAMPLE_SEED = 20120101
_F0_START = 0.5
# Cosines are clamped here before divisions (entries are above the horizon anyway).
_COS_EPS = 1e-7
# Walter et al. 2007: the rational approximation of Beckmann's Smith G1.
_BECKMANN_A_MAX = 1.6
_N_PARAMS = 8
#: Hemispherical average of Schlick's (1 − cosθ)⁵ term weighted by cosθ: 2∫(1−μ)⁵μ dμ.
_SCHLICK_AVERAGE = 1.0 / 21.0


def _check_model(model: str) -> str:
    if model not in MODELS:
        raise InputError(f"unknown model {model!r} (known: {', '.join(MODELS)})")
    return model


# --------------------------------------------------------------------- the model


def distribution(
    model: str, cos_h: npt.NDArray[np.float64], alpha: float
) -> npt.NDArray[np.float64]:
    """The normal distribution D(θh) (sr⁻¹) of ``model`` for roughness ``alpha``."""
    c2 = np.clip(cos_h, _COS_EPS, 1.0) ** 2
    a2 = alpha * alpha
    if _check_model(model) == "ggx":
        return a2 / (np.pi * (c2 * (a2 - 1.0) + 1.0) ** 2)
    tan2 = (1.0 - c2) / c2
    return np.exp(-tan2 / a2) / (np.pi * a2 * c2 * c2)


def _dlog_distribution(
    model: str, cos_h: npt.NDArray[np.float64], alpha: float
) -> npt.NDArray[np.float64]:
    """d ln D / d ln α."""
    c2 = np.clip(cos_h, _COS_EPS, 1.0) ** 2
    a2 = alpha * alpha
    if model == "ggx":
        return 2.0 - 4.0 * a2 * c2 / (c2 * (a2 - 1.0) + 1.0)
    tan2 = (1.0 - c2) / c2
    return 2.0 * tan2 / a2 - 2.0


def _beckmann_a(cos_t: npt.NDArray[np.float64], alpha: float) -> npt.NDArray[np.float64]:
    c = np.clip(cos_t, _COS_EPS, 1.0)
    sin_t = np.sqrt(np.maximum(1.0 - c * c, 0.0))
    with np.errstate(divide="ignore"):
        return np.where(sin_t > 0, c / (alpha * np.maximum(sin_t, 1e-300)), np.inf)


def smith_g1(model: str, cos_t: npt.NDArray[np.float64], alpha: float) -> npt.NDArray[np.float64]:
    """The Smith masking term G1 of a direction with polar cosine ``cos_t``, in [0, 1]."""
    c = np.clip(cos_t, _COS_EPS, 1.0)
    if _check_model(model) == "ggx":
        return 2.0 * c / (c + np.sqrt(alpha * alpha + (1.0 - alpha * alpha) * c * c))
    a = _beckmann_a(c, alpha)
    small = a < _BECKMANN_A_MAX
    am = np.where(small, a, 0.0)
    g = (3.535 * am + 2.181 * am * am) / (1.0 + 2.276 * am + 2.577 * am * am)
    return np.where(small, g, 1.0)


def _dlog_g1(model: str, cos_t: npt.NDArray[np.float64], alpha: float) -> npt.NDArray[np.float64]:
    """d ln G1 / d ln α."""
    c = np.clip(cos_t, _COS_EPS, 1.0)
    a2 = alpha * alpha
    if model == "ggx":
        s = np.sqrt(a2 + (1.0 - a2) * c * c)
        return -a2 * (1.0 - c * c) / (s * (c + s))
    a = _beckmann_a(c, alpha)
    small = a < _BECKMANN_A_MAX
    am = np.where(small, a, 1.0)
    p, dp = 3.535 * am + 2.181 * am * am, 3.535 + 4.362 * am
    q, dq = 1.0 + 2.276 * am + 2.577 * am * am, 2.276 + 5.154 * am
    # a = 1/(α tanθ): da/d ln α = −a.
    return np.where(small, -am * (dp / p - dq / q), 0.0)


@dataclass(frozen=True, eq=False)
class EntrySample:
    """Geometry of a set of direction pairs (entries of the table or arbitrary ones).

    Attributes
    ----------
    cos_i, cos_o, cos_h, cos_d
        cosθi, cosθo, cosθh and cosθd = wi·h, each shape (n,); cos_i, cos_o > 0.
    weights
        cosθi·cosθo, shape (n,).
    index
        Flat indices into the (90, 90, 180) MERL grid, or None for arbitrary pairs.
    """

    cos_i: npt.NDArray[np.float64]
    cos_o: npt.NDArray[np.float64]
    cos_h: npt.NDArray[np.float64]
    cos_d: npt.NDArray[np.float64]
    weights: npt.NDArray[np.float64]
    index: npt.NDArray[np.intp] | None = None

    @classmethod
    def from_directions(cls, wi: npt.ArrayLike, wo: npt.ArrayLike) -> EntrySample:
        """Geometry of direction pairs ``wi``, ``wo`` (n, 3) in the local frame."""
        a = np.asarray(wi, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(wo, dtype=np.float64).reshape(-1, 3)
        a = a / np.linalg.norm(a, axis=-1, keepdims=True)
        b = b / np.linalg.norm(b, axis=-1, keepdims=True)
        h = a + b
        norm = np.linalg.norm(h, axis=-1, keepdims=True)
        h = np.where(norm > 0, h / np.where(norm > 0, norm, 1.0), np.array([0.0, 0.0, 1.0]))
        return cls(
            cos_i=a[:, 2],
            cos_o=b[:, 2],
            cos_h=h[:, 2],
            cos_d=np.clip(np.sum(a * h, axis=-1), 0.0, 1.0),
            weights=np.clip(a[:, 2], 0.0, None) * np.clip(b[:, 2], 0.0, None),
        )

    @classmethod
    def from_index(cls, index: npt.ArrayLike) -> EntrySample:
        """Geometry of MERL grid entries (flat indices) at the bin reference angles."""
        idx = np.asarray(index, dtype=np.intp)
        th, td, pd = (g.reshape(-1)[idx] for g in merl.reference_grid())
        wi, wo = merl.half_diff_to_directions(th, td, pd)
        return cls(
            cos_i=wi[:, 2],
            cos_o=wo[:, 2],
            cos_h=np.cos(th),
            cos_d=np.cos(td),
            weights=wi[:, 2] * wo[:, 2],
            index=idx,
        )

    @property
    def n(self) -> int:
        """Number of pairs."""
        return int(self.cos_i.shape[0])


def _specular_shape(
    model: str, geo: EntrySample, alpha: float, f0: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """S = F·D·G/(4 cosθi cosθo), dS/d ln α and dS/dF0, each (n,)."""
    ci = np.clip(geo.cos_i, _COS_EPS, 1.0)
    co = np.clip(geo.cos_o, _COS_EPS, 1.0)
    d = distribution(model, geo.cos_h, alpha)
    g = smith_g1(model, ci, alpha) * smith_g1(model, co, alpha)
    schlick = (1.0 - geo.cos_d) ** 5
    fres = f0 + (1.0 - f0) * schlick
    base = d * g / (4.0 * ci * co)
    shape = fres * base
    dlog = (
        _dlog_distribution(model, geo.cos_h, alpha)
        + _dlog_g1(model, ci, alpha)
        + _dlog_g1(model, co, alpha)
    )
    return shape, shape * dlog, base * (1.0 - schlick)


def model_values(
    model: str,
    geo: EntrySample,
    diffuse: npt.ArrayLike,
    specular: npt.ArrayLike,
    alpha: float,
    f0: float,
) -> npt.NDArray[np.float64]:
    """The model's BRDF values (sr⁻¹) on ``geo``, shape (3, n); 0 below the horizon."""
    shape, _, _ = _specular_shape(_check_model(model), geo, float(alpha), float(f0))
    values = (
        np.asarray(diffuse, dtype=np.float64)[:, None] / np.pi
        + np.asarray(specular, dtype=np.float64)[:, None] * shape[None]
    )
    above = (geo.cos_i > 0) & (geo.cos_o > 0)
    return np.where(above[None], values, 0.0)


# ---------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class FitResult:
    """A fitted analytic model.

    Attributes
    ----------
    model
        ``"beckmann"`` or ``"ggx"``.
    diffuse
        RGB diffuse albedo ρd (Lambert: f = ρd/π), shape (3,), in [0, 1].
    specular
        RGB specular scale ks, shape (3,), ≥ 0 (multiplies F·D·G/(4 cosθi cosθo)).
    roughness
        The distribution's α, in [:data:`ALPHA_MIN`, :data:`ALPHA_MAX`].
    f0
        Schlick's reflectance at normal incidence, in [0, 1].
    error
        The loss (cube-root units squared, see the module docstring).
    relative_error
        sqrt(loss / mean weighted ∛ρ²): 0 exact, 1 as bad as a black material.
    seconds
        Wall time of the fit.
    n_entries
        Entries the loss was computed on.
    source
        Free text naming what was fitted (file, preset, study stimulus), or "".
    """

    model: str
    diffuse: npt.NDArray[np.float64]
    specular: npt.NDArray[np.float64]
    roughness: float
    f0: float
    error: float = math.nan
    relative_error: float = math.nan
    seconds: float = 0.0
    n_entries: int = 0
    source: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_model(self.model)
        for name in ("diffuse", "specular"):
            value = np.array(getattr(self, name), dtype=np.float64).reshape(-1)
            if value.shape != (3,) or not np.all(np.isfinite(value)) or np.any(value < 0):
                raise InputError(f"{name} must be 3 finite numbers >= 0, got {value}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if not (math.isfinite(self.roughness) and self.roughness > 0):
            raise InputError(f"roughness must be a finite number > 0, got {self.roughness}")
        if not (math.isfinite(self.f0) and 0.0 <= self.f0 <= 1.0):
            raise InputError(f"f0 must be in [0, 1], got {self.f0}")

    # ----------------------------------------------------------- evaluation
    def evaluate_dirs(self, wi: npt.ArrayLike, wo: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """BRDF values (sr⁻¹) for local directions ``wi``, ``wo`` (..., 3) → (..., 3).

        Pairs with either direction at or below the horizon give 0.
        """
        a = np.asarray(wi, dtype=np.float64)
        b = np.asarray(wo, dtype=np.float64)
        lead = np.broadcast_shapes(a.shape, b.shape)[:-1]
        a, b = np.broadcast_to(a, (*lead, 3)), np.broadcast_to(b, (*lead, 3))
        geo = EntrySample.from_directions(a, b)
        values = model_values(self.model, geo, self.diffuse, self.specular, self.roughness, self.f0)
        return values.T.reshape(*lead, 3)

    def evaluate(
        self, theta_h: npt.ArrayLike, theta_d: npt.ArrayLike, phi_d: npt.ArrayLike
    ) -> npt.NDArray[np.float64]:
        """BRDF values (sr⁻¹) at Rusinkiewicz angles (radians, φh = 0) → (..., 3)."""
        th, td, pd = np.broadcast_arrays(
            np.asarray(theta_h, float), np.asarray(theta_d, float), np.asarray(phi_d, float)
        )
        wi, wo = merl.half_diff_to_directions(th, td, pd)
        return self.evaluate_dirs(wi, wo)

    def table(self) -> merl.MerlBRDF:
        """The fit tabulated on the MERL grid at the bin reference angles.

        Entries with a reference direction below the horizon are 0 (they are outside
        the space's mask and never rendered).
        """
        th, td, pd = merl.reference_grid()
        values = self.evaluate(th, td, pd)
        return merl.MerlBRDF.from_rgb(np.moveaxis(values, -1, 0))

    def at_bound(self) -> dict[str, str]:
        """Parameters that ended at a bound of the fit's range: name → lower/upper.

        Such a value is the best the model can do, not a measurement (e.g. F0 = 1 on a
        metal whose peak a single lobe cannot reach).
        """
        out: dict[str, str] = {}
        if self.roughness <= ALPHA_MIN * (1.0 + 1e-3):
            out["roughness"] = "lower"
        elif self.roughness >= ALPHA_MAX * (1.0 - 1e-3):
            out["roughness"] = "upper"
        if self.f0 >= 1.0 - 1e-3:
            out["f0"] = "upper"
        elif self.f0 <= 1e-3:
            out["f0"] = "lower"
        for name, values, top in (
            ("diffuse", self.diffuse, DIFFUSE_MAX),
            ("specular", self.specular, SPECULAR_MAX),
        ):
            for c, v in enumerate(values):
                if v >= top * (1.0 - 1e-3):
                    out[f"{name}[{c}]"] = "upper"
        return out

    # ------------------------------------------------------------ lobes
    @property
    def alpha(self) -> float:
        """The distribution's α (same as :attr:`roughness`)."""
        return self.roughness

    def lobe_weights(self) -> tuple[float, float]:
        """Probabilities (diffuse, specular) for choosing a lobe when sampling.

        Proportional to the luminance of ρd and of ks·(F0 + (1 − F0)/21) (the hemisphere
        average of Schlick's F weighted by cosθ, a plain estimate of the lobe's albedo);
        they sum to 1 (0.5/0.5 for a black fit).
        """
        fres = self.f0 + (1.0 - self.f0) * _SCHLICK_AVERAGE
        d = float(LUMINANCE @ self.diffuse)
        s = float(LUMINANCE @ self.specular) * fres
        if d + s <= 0:
            return 0.5, 0.5
        return d / (d + s), s / (d + s)

    # ------------------------------------------------------------- io
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters and figures."""
        return {
            "model": self.model,
            "diffuse": [float(v) for v in self.diffuse],
            "specular": [float(v) for v in self.specular],
            "roughness": float(self.roughness),
            "f0": float(self.f0),
            "error": float(self.error),
            "relative_error": float(self.relative_error),
            "seconds": float(self.seconds),
            "n_entries": int(self.n_entries),
            "source": self.source,
            "at_bound": self.at_bound(),
            **({"extra": self.extra} if self.extra else {}),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FitResult:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        InputError
            If a field is missing or out of range.
        """
        try:
            return cls(
                model=str(data["model"]),
                diffuse=np.asarray(data["diffuse"], dtype=np.float64),
                specular=np.asarray(data["specular"], dtype=np.float64),
                roughness=float(data["roughness"]),
                f0=float(data["f0"]),
                # null (written for NaN, "not computed") reads back as NaN
                error=strictjson.number_or_nan(data.get("error")),
                relative_error=strictjson.number_or_nan(data.get("relative_error")),
                seconds=float(data.get("seconds", 0.0)),
                n_entries=int(data.get("n_entries", 0)),
                source=str(data.get("source", "")),
                extra=dict(data.get("extra", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"malformed fit parameters ({exc!r})") from None


# ------------------------------------------------------------------------ fitting


def sample_entries(n: int = FIT_ENTRIES, seed: int = SAMPLE_SEED) -> npt.NDArray[np.intp]:
    """A fixed random subsample of ``n`` entries of the geometric mask (flat, sorted).

    Uniform over the mask's bins; the θh bins are already dense near the specular peak
    (θh ∝ i²), so the peak is well represented.
    """
    candidates = np.flatnonzero(merl.geometric_mask().reshape(-1))
    if not 1 <= n <= candidates.size:
        raise InputError(f"number of fit entries must be in 1..{candidates.size}, got {n}")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(candidates, size=n, replace=False)).astype(np.intp)


def loss_terms(
    values: npt.NDArray[np.float64], rho: npt.NDArray[np.float64], weights: npt.NDArray[np.float64]
) -> tuple[float, float]:
    """(loss, relative error) of model values against data, both (3, n), weights (n,)."""
    norm = 3.0 * float(np.sum(weights))
    diff = np.cbrt(np.maximum(values, 0.0)) - np.cbrt(np.maximum(rho, 0.0))
    loss = float(np.sum(weights[None] * diff**2) / norm)
    scale = float(np.sum(weights[None] * np.cbrt(np.maximum(rho, 0.0)) ** 2) / norm)
    return loss, math.sqrt(loss / scale) if scale > 0 else math.inf


def _unpack(p: npt.NDArray[np.float64]) -> tuple[Any, Any, float, float]:
    return p[0:3], p[3:6], float(np.exp(p[6])), float(p[7])


@with_single_threaded_blas
def fit_entries(
    rho: npt.ArrayLike,
    geo: EntrySample,
    model: str,
    starts: tuple[float, ...] = STARTS,
    source: str = "",
) -> FitResult:
    """Fit the model to values ``rho`` (3, n) on the pairs ``geo`` (see the module docstring).

    Parameters
    ----------
    rho
        Physical BRDF values (sr⁻¹), shape (3, n), ≥ 0 (only valid entries).
    geo
        Their geometry.
    model
        ``"beckmann"`` or ``"ggx"``.
    starts
        Initial roughnesses α of the multi-start.
    source
        Recorded in the result.
    """
    t0 = time.perf_counter()
    _check_model(model)
    data = np.maximum(np.asarray(rho, dtype=np.float64), 0.0)
    if data.shape != (3, geo.n):
        raise InputError(f"values must have shape (3, {geo.n}), got {data.shape}")
    if geo.n < _N_PARAMS:
        raise InputError(f"too few entries to fit: {geo.n}")
    sqrt_w = np.sqrt(geo.weights / (3.0 * float(np.sum(geo.weights))))
    target = np.cbrt(data)

    def residuals(p: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        kd, ks, alpha, f0 = _unpack(p)
        shape, _, _ = _specular_shape(model, geo, alpha, f0)
        values = kd[:, None] / np.pi + ks[:, None] * shape[None]
        return np.asarray((sqrt_w[None] * (np.cbrt(values) - target)).ravel())

    def jacobian(p: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        kd, ks, alpha, f0 = _unpack(p)
        shape, d_alpha, d_f0 = _specular_shape(model, geo, alpha, f0)
        values = kd[:, None] / np.pi + ks[:, None] * shape[None]
        # d∛m/dm = m^(−2/3)/3, bounded where the model is ~0 (a black entry).
        slope = sqrt_w[None] / (3.0 * np.maximum(values, 1e-12) ** (2.0 / 3.0))  # (3, n)
        jac = np.zeros((3, geo.n, _N_PARAMS))
        for c in range(3):
            jac[c, :, c] = slope[c] / np.pi
            jac[c, :, 3 + c] = slope[c] * shape
            jac[c, :, 6] = slope[c] * ks[c] * d_alpha
            jac[c, :, 7] = slope[c] * ks[c] * d_f0
        return jac.reshape(3 * geo.n, _N_PARAMS)

    # Diffuse start: the dark end of the data (away from the peak) times π.
    kd0 = np.clip(np.pi * np.percentile(data, 10, axis=1), 1e-4, DIFFUSE_MAX * 0.99)
    lower = np.array([0, 0, 0, 0, 0, 0, math.log(ALPHA_MIN), 0.0])
    upper = np.array(
        [DIFFUSE_MAX] * 3 + [SPECULAR_MAX] * 3 + [math.log(ALPHA_MAX), 1.0], dtype=np.float64
    )
    best: Any = None
    for alpha0 in starts:
        p0 = np.concatenate([kd0, np.full(3, 0.2), [math.log(alpha0), _F0_START]])
        p0 = np.clip(p0, lower + 1e-9, upper - 1e-9)
        try:
            result = least_squares(
                residuals,
                p0,
                jac=jacobian,
                bounds=(lower, upper),
                method="trf",
                x_scale="jac",
                ftol=1e-10,
                xtol=1e-10,
                gtol=1e-10,
                max_nfev=200,
            )
        except (ValueError, np.linalg.LinAlgError) as exc:
            _LOG.warning("fit start alpha=%g failed: %s", alpha0, exc)
            continue
        if best is None or result.cost < best.cost:
            best = result
    if best is None:
        raise InputError("the fit failed from every start")
    kd, ks, alpha, f0 = _unpack(best.x)
    values = model_values(model, geo, kd, ks, alpha, f0)
    loss, rel = loss_terms(values, data, geo.weights)
    return FitResult(
        model=model,
        diffuse=np.clip(kd, 0.0, None),
        specular=np.clip(ks, 0.0, None),
        roughness=alpha,
        f0=min(max(f0, 0.0), 1.0),
        error=loss,
        relative_error=rel,
        seconds=time.perf_counter() - t0,
        n_entries=geo.n,
        source=source,
    )


# ------------------------------------------------------------------------ caching


def _code_hash() -> str:
    import sys

    digest = hashlib.sha256(FIT_VERSION.encode())
    digest.update(inspect.getsource(sys.modules[__name__]).encode())
    return digest.hexdigest()[:12]


def fit_key(table: merl.MerlBRDF, model: str, n_entries: int = FIT_ENTRIES) -> str:
    """Cache key of a fit: the table's content, the model, the subsample and this code."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(table.stored).tobytes())
    digest.update(f"{_check_model(model)}-{n_entries}-{SAMPLE_SEED}-{_code_hash()}".encode())
    return digest.hexdigest()[:24]


def _cache_path(key: str) -> Path | None:
    """The cache file of ``key``; None where ``<cache>/fits`` cannot be a folder (a file
    is in the way, a read-only cache): the fit then runs without the cache."""
    folder = config.cache_dir() / "fits"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _LOG.info("fitting without the fit cache: %s: %s", folder, exc.strerror or exc)
        return None
    return folder / f"fit-{key}.json"


def load_cached_fit(key: str) -> FitResult | None:
    """The cached fit under ``key``, or None (a damaged entry counts as missing)."""
    path = _cache_path(key)
    if path is None or not path.is_file():
        return None
    try:
        return FitResult.from_dict(json.loads(path.read_text()))
    except (OSError, ValueError, InputError) as exc:
        _LOG.warning("ignoring damaged fit cache entry %s: %s", path, exc)
        return None


def _write_cache(key: str, result: FitResult) -> None:
    path = _cache_path(key)
    if path is None:
        return
    try:
        fileio.write_text(path, strictjson.dumps(result.to_dict()))
    except InputError as exc:  # a cache that cannot be written only costs time
        _LOG.warning("could not cache fit %s: %s", path, exc)


def fit(
    table: merl.MerlBRDF,
    model: str = "ggx",
    *,
    n_entries: int = FIT_ENTRIES,
    use_cache: bool = True,
    source: str = "",
) -> FitResult:
    """Fit a MERL table to ``model`` (see the module docstring for the model and the loss).

    Parameters
    ----------
    table
        The table; its unmeasured (negative) entries are left out.
    model
        ``"beckmann"`` or ``"ggx"``.
    n_entries
        Size of the fixed subsample of the geometric mask fitted on (its unmeasured
        entries are then dropped).
    use_cache
        Read and write the fit cache (``<cache>/fits``).
    source
        Recorded in the result (e.g. the file name).

    Raises
    ------
    InputError
        For an unknown model, or a table with too few measured entries in the subsample.
    """
    _check_model(model)
    key = fit_key(table, model, n_entries) if use_cache else ""
    if use_cache:
        cached = load_cached_fit(key)
        if cached is not None:
            _LOG.info("fit of %s (%s) from the cache", source or "table", model)
            return cached
    index = sample_entries(n_entries)
    stored = table.stored.reshape(3, -1)[:, index]
    measured = np.all(stored >= 0.0, axis=0)
    if int(np.count_nonzero(measured)) < max(_N_PARAMS, n_entries // 100):
        where = f"{table.path}: " if table.path else ""
        raise InputError(
            f"{where}too few measured entries to fit: {int(np.count_nonzero(measured))} "
            f"of {n_entries} sampled"
        )
    geo = EntrySample.from_index(index[measured])
    rho = stored[:, measured] * merl.SCALE[:, None]
    result = fit_entries(rho, geo, model, source=source)
    if use_cache:
        _write_cache(key, result)
    return result
