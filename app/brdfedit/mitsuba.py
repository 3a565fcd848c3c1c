"""A Mitsuba 3 BSDF plugin that renders MERL tables: ``<bsdf type="merl">``.

Importing this module registers the plugin ``merl`` with Mitsuba 3. It works in the
``scalar_rgb`` variant, which is selected when no variant is set yet. Like Mitsuba's
own ``measured`` plugin it takes a ``filename``:

.. code-block:: xml

    <bsdf type="merl">
        <string name="filename" value="gold.binary"/>
        <!-- optional: the sampling lobe (else fitted to the table, as our renderer does) -->
        <string name="distribution" value="ggx"/>
        <float name="alpha" value="0.12"/>
        <float name="specular_probability" value="0.6"/>
    </bsdf>

Evaluation is the table itself, exactly as our GLSL renderer reads it
(``shaders/brdf.glsl``): Rusinkiewicz angles in the local frame, the MERL index math of
:mod:`brdfedit.merl` with φd folded into [0, π) by reciprocity, trilinear interpolation
between bin samples (θ clamped, φd wrapped), unmeasured entries replaced by their
nearest measured neighbour (:func:`brdfedit.render.texture.prepare_table`), results
clamped ≥ 0, physical units (sr⁻¹, the MERL colour scale applied).

Sampling is a mixture of a microfacet half-vector lobe (GGX or Beckmann normal
distribution, roughness α) and a cosine-weighted lobe; :func:`mixture_pdf` is the
density of exactly what :meth:`SamplingLobe.sample` draws, so any lobe parameters give
an unbiased estimate; a good fit only lowers noise.

In ``scalar_rgb`` Mitsuba calls ``eval`` once per shading sample from C++ into Python,
so the per-call work is a few dozen float operations on a precomputed float32 table.
"""

from __future__ import annotations

import importlib
import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import merl
from .errors import BrdfEditError, InputError
from .render.texture import fit_lobe, prepare_table

__all__ = [
    "DISTRIBUTIONS",
    "PLUGIN_NAME",
    "SUPPORTED_VARIANTS",
    "MerlBSDF",
    "MitsubaUnavailableError",
    "SamplingLobe",
    "TableEvaluator",
    "load_table",
    "mixture_pdf",
    "register",
]

log = logging.getLogger(__name__)

#: The plugin's type name in Mitsuba scene files.
PLUGIN_NAME = "merl"
#: Variants the plugin works in (Python BSDFs are evaluated one sample per call).
SUPPORTED_VARIANTS: tuple[str, ...] = ("scalar_rgb",)
#: Microfacet normal distributions the sampling lobe can use.
DISTRIBUTIONS: tuple[str, ...] = ("ggx", "beckmann")
_DEFAULT_VARIANT = "scalar_rgb"
_EXTRA_HINT = "install the 'export' extra: pip install 'brdfedit[export]'"
# Smallest α the lobe accepts: below it D(h) overflows float64 at the peak.
_ALPHA_MIN = 1e-3
# The mixture always keeps some probability for each lobe, so that neither pdf is 0
# where the table is not.
_PROB_MIN = 0.02
_PROB_MAX = 0.98
_INV_PI = 1.0 / math.pi
_HALF_PI = 0.5 * math.pi


class MitsubaUnavailableError(BrdfEditError, ImportError):
    """The Mitsuba 3 Python package is missing or cannot run the needed variant."""


try:
    # Imported as a plain module object: the plugin API is dynamic (trampolines).
    mi: Any = importlib.import_module("mitsuba")
except ImportError:
    raise MitsubaUnavailableError(
        f"brdfedit.mitsuba needs the Mitsuba 3 Python package ({_EXTRA_HINT})"
    ) from None


def _ensure_variant() -> None:
    """Select ``scalar_rgb`` when no variant is set; refuse an unsupported one."""
    if mi.variant() is None:
        mi.set_variant(_DEFAULT_VARIANT)
    if mi.variant() not in SUPPORTED_VARIANTS:
        raise MitsubaUnavailableError(
            f"the merl plugin works in Mitsuba's {', '.join(SUPPORTED_VARIANTS)} variant, "
            f"not in {mi.variant()}"
        )


# mi.BSDF is the current variant's class: the variant must be set before subclassing.
_ensure_variant()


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


# Tables already loaded, keyed by (resolved path, size, mtime): a scene that uses one
# file on several shapes reads it once.
_TABLE_CACHE: dict[tuple[str, int, int], tuple[TableEvaluator, SamplingLobe]] = {}
_TABLE_CACHE_SIZE = 4


def load_table(path: str | os.PathLike[str]) -> tuple[TableEvaluator, SamplingLobe]:
    """Read a MERL file; return its evaluator and the sampling lobe fitted to it.

    The lobe is :func:`brdfedit.render.texture.fit_lobe` (GGX), the one our renderer
    samples. Raises :class:`brdfedit.errors.MerlFormatError` for a bad file.
    """
    p = Path(path).resolve()
    try:
        st = p.stat()
    except OSError:
        st = None
    key = (str(p), st.st_size, st.st_mtime_ns) if st is not None else None
    if key is not None and key in _TABLE_CACHE:
        return _TABLE_CACHE[key]
    brdf = merl.read(p)
    evaluator = TableEvaluator(brdf)
    fitted = fit_lobe(evaluator.prepared)
    lobe = SamplingLobe("ggx", fitted.alpha, fitted.specular_probability)
    log.info("merl plugin: %s: sampling lobe %s", p.name, lobe)
    if key is not None:
        if len(_TABLE_CACHE) >= _TABLE_CACHE_SIZE:
            _TABLE_CACHE.clear()
        _TABLE_CACHE[key] = (evaluator, lobe)
    return evaluator, lobe


def _prop(props: Any, name: str) -> Any:
    """A property's value, or None when the scene does not set it."""
    if isinstance(props, Mapping):
        return props.get(name)
    return props.get(name) if name in props else None


class MerlBSDF(mi.BSDF):
    """The ``merl`` BSDF: a MERL table evaluated as it is, sampled by a fitted mixture.

    Scene parameters: ``filename`` (string, required), ``distribution`` (``ggx`` or
    ``beckmann``), ``alpha`` (float in [1e-3, 1]) and ``specular_probability`` (float
    in [0.02, 0.98]); a lobe parameter left out comes from the fit to the table.
    One-sided: the back side is black, as with Mitsuba's ``measured``.
    """

    def __init__(self, props: Any) -> None:
        mi.BSDF.__init__(self, props)
        filename = _prop(props, "filename")
        if not filename:
            raise InputError("merl BSDF: the 'filename' parameter (a MERL .binary) is required")
        path = Path(str(filename))
        if not path.is_absolute():
            # Mitsuba resolves scene-relative paths through its file resolver.
            resolver = (
                mi.file_resolver()
                if hasattr(mi, "file_resolver")
                else mi.Thread.thread().file_resolver()
            )
            resolved = resolver.resolve(str(path))
            path = Path(str(resolved))
        self.filename = str(path)
        self.evaluator, fitted = load_table(path)
        distribution = _prop(props, "distribution")
        alpha = _prop(props, "alpha")
        prob = _prop(props, "specular_probability")
        self.lobe = SamplingLobe(
            str(distribution) if distribution is not None else fitted.distribution,
            float(alpha) if alpha is not None else fitted.alpha,
            float(prob) if prob is not None else fitted.specular_probability,
        )
        flags = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [flags]
        self.m_flags = flags

    def _enabled(self, ctx: Any) -> bool:
        return bool(ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 0))

    def sample(
        self, ctx: Any, si: Any, sample1: float, sample2: Any, active: bool = True
    ) -> tuple[Any, Any]:
        """Draw wo from the mixture; the weight is f·cosθo / pdf."""
        bs = mi.BSDFSample3f()
        wi = (si.wi.x, si.wi.y, si.wi.z)
        if not active or wi[2] <= 0.0 or not self._enabled(ctx):
            return bs, mi.Color3f(0.0)
        drawn = self.lobe.sample(wi, float(sample1), float(sample2.x), float(sample2.y))
        if drawn is None:
            return bs, mi.Color3f(0.0)
        # The weight must be that of the direction returned, rounded to float32.
        bs.wo = mi.Vector3f(*drawn)
        wo = (bs.wo.x, bs.wo.y, bs.wo.z)
        pdf = mixture_pdf(self.lobe, wi, wo)
        if pdf <= 0.0:
            return bs, mi.Color3f(0.0)
        r, g, b = self.evaluator(wi, wo)
        scale = wo[2] / pdf
        bs.pdf = pdf
        bs.eta = 1.0
        bs.sampled_type = int(mi.BSDFFlags.GlossyReflection)
        bs.sampled_component = 0
        return bs, mi.Color3f(r * scale, g * scale, b * scale)

    def eval(self, ctx: Any, si: Any, wo: Any, active: bool = True) -> Any:
        """f(wi, wo)·cosθo (RGB); 0 below the horizon."""
        if not active or not self._enabled(ctx):
            return mi.Color3f(0.0)
        w = (wo.x, wo.y, wo.z)
        r, g, b = self.evaluator((si.wi.x, si.wi.y, si.wi.z), w)
        c = max(w[2], 0.0)
        return mi.Color3f(r * c, g * c, b * c)

    def pdf(self, ctx: Any, si: Any, wo: Any, active: bool = True) -> float:
        """Density of :meth:`sample` drawing ``wo`` (per steradian)."""
        if not active or not self._enabled(ctx):
            return 0.0
        return mixture_pdf(self.lobe, (si.wi.x, si.wi.y, si.wi.z), (wo.x, wo.y, wo.z))

    def eval_pdf(self, ctx: Any, si: Any, wo: Any, active: bool = True) -> tuple[Any, float]:
        """:meth:`eval` and :meth:`pdf` together."""
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def traverse(self, callback: Any) -> None:
        """Nothing is differentiable: the table is fixed data."""

    def parameters_changed(self, keys: Any = None) -> None:
        """No parameters to update."""

    def to_string(self) -> str:
        """Short description for Mitsuba's logs."""
        return f"MerlBSDF[filename={self.filename!r}, lobe={self.lobe}]"


def register() -> None:
    """Register the ``merl`` plugin with Mitsuba (done once on import; idempotent).

    Raises :class:`MitsubaUnavailableError` when the variant was switched to one the
    plugin does not support.
    """
    _ensure_variant()
    mi.register_bsdf(PLUGIN_NAME, lambda props: MerlBSDF(props))


register()
