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

Evaluation is the table itself, exactly as our GLSL renderer reads it, and sampling a
mixture of a microfacet lobe and a cosine lobe (:mod:`brdfedit.merl_bsdf` has both).

In ``scalar_rgb`` Mitsuba calls ``eval`` once per shading sample from C++ into Python,
so the per-call work is a few dozen float operations on a precomputed float32 table.
"""

from __future__ import annotations

import importlib
import logging
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import merl
from .colours import LUMINANCE
from .errors import BrdfEditError, InputError
from .merl_bsdf import PLUGIN_NAME, SamplingLobe, TableEvaluator, mixture_pdf, table_scene_xml
from .render.texture import fit_lobe

__all__ = [
    "CHECK_SIZE",
    "CHECK_SPP",
    "PLUGIN_NAME",
    "SUPPORTED_VARIANTS",
    "ImageCheck",
    "MerlBSDF",
    "MitsubaUnavailableError",
    "check_fit",
    "compare_images",
    "load_table",
    "pixel_centre_sensor",
    "register",
    "render_function_scene",
    "render_scene_xml",
    "render_table_scene",
    "sphere_scene",
    "table_render",
]

log = logging.getLogger(__name__)

#: Variants the plugin works in (Python BSDFs are evaluated one sample per call).
SUPPORTED_VARIANTS: tuple[str, ...] = ("scalar_rgb",)
_DEFAULT_VARIANT = "scalar_rgb"
_EXTRA_HINT = "install the 'export' extra: pip install 'brdfedit[export]'"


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


#: Distance of the sphere scenes' camera from the origin, on +z (as in the exported scenes).
CAMERA_DISTANCE = 5.0


def pixel_centre_sensor(size: int, samples: int = 1) -> dict[str, Any]:
    """An orthographic ``size`` × ``size`` sensor on +z looking at the origin.

    It sees the [−1, 1]² square, so a unit sphere at the origin fills it as in the
    numpy reference renders; ``samples`` per pixel, stratified without jitter (one
    sample: the pixel centre), a box filter and linear RGB.
    """
    return {
        "type": "orthographic",
        "to_world": mi.ScalarTransform4f().look_at(
            origin=[0, 0, CAMERA_DISTANCE], target=[0, 0, 0], up=[0, 1, 0]
        ),
        "film": {
            "type": "hdrfilm",
            "width": size,
            "height": size,
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
        },
        "sampler": {"type": "stratified", "sample_count": samples, "jitter": False},
    }


def sphere_scene(
    bsdf: Mapping[str, Any],
    size: int,
    *,
    light: Sequence[float] | None = None,
    irradiance: float = 1.0,
    environment: float | None = None,
    samples: int = 1,
) -> Any:
    """A unit sphere of material ``bsdf`` seen by :func:`pixel_centre_sensor`, loaded.

    Parameters
    ----------
    bsdf
        A Mitsuba BSDF dictionary, e.g. ``{"type": "merl", "filename": ...}``.
    size, samples
        Image side (pixels) and samples per pixel.
    light, irradiance
        A directional light from the unit direction ``light`` (pointing towards the
        light, as in the numpy reference; it shines along ``-light``) with this RGB
        irradiance; rendered with emitter sampling only.
    environment
        Instead, a constant environment of this radiance (a furnace); rendered with a
        path tracer of depth 2, i.e. through the BSDF's sampling.

    Raises
    ------
    InputError
        If neither or both of ``light`` and ``environment`` are given.
    """
    if (light is None) == (environment is None):
        raise InputError("a sphere scene needs either a directional light or an environment")
    scene: dict[str, Any] = {
        "type": "scene",
        "sensor": pixel_centre_sensor(size, samples),
        "sphere": {"type": "sphere", "bsdf": dict(bsdf)},
    }
    if light is not None:
        scene["integrator"] = {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0}
        scene["light"] = {
            "type": "directional",
            "direction": [-float(c) for c in light],
            "irradiance": {"type": "rgb", "value": irradiance},
        }
    else:
        scene["integrator"] = {"type": "path", "max_depth": 2}
        scene["env"] = {"type": "constant", "radiance": {"type": "rgb", "value": environment}}
    return mi.load_dict(scene)


def register() -> None:
    """Register the ``merl`` plugin with Mitsuba (done once on import; idempotent).

    Raises :class:`MitsubaUnavailableError` when the variant was switched to one the
    plugin does not support.
    """
    _ensure_variant()
    mi.register_bsdf(PLUGIN_NAME, lambda props: MerlBSDF(props))


register()


# ------------------------------------------------------------ judging a fit in image space

#: Film side (pixels) and samples per pixel of the image-space check of a fit: small,
#: so that a check costs about a second (the table's render calls Python per sample).
CHECK_SIZE = 64
CHECK_SPP = 4


@dataclass(frozen=True)
class ImageCheck:
    """How a fit's render compares with the table's, on the same scene.

    Attributes
    ----------
    flip
        Mean ꟻLIP (NVIDIA's perceptual difference of rendered images, HDR mode, its
        default exposure range from the table's render) over the whole image: 0 equal,
        1 as different as can be.
    energy_ratio
        Sum of the fit render's luminance over the table render's (1 = same energy).
    renderer
        What rendered the fit (``"mitsuba scalar_rgb"``, or ``"closed form"`` for a
        model no renderer here implements, evaluated per pixel on the same scene).
    size, spp
        Film side (pixels) and samples per pixel.
    """

    flip: float
    energy_ratio: float
    renderer: str
    size: int
    spp: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "flip": float(self.flip),
            "energy_ratio": float(self.energy_ratio),
            "renderer": self.renderer,
            "size": int(self.size),
            "spp": int(self.spp),
        }


def compare_images(table_image: npt.ArrayLike, fit_image: npt.ArrayLike) -> tuple[float, float]:
    """(mean HDR-ꟻLIP, energy ratio) of a fit's render against the table's (linear RGB).

    Both images are (h, w, 3), linear, ≥ 0; the table's is FLIP's reference.
    """
    import flip_evaluator

    ref = np.ascontiguousarray(np.maximum(np.asarray(table_image, np.float32), 0.0))
    test = np.ascontiguousarray(np.maximum(np.asarray(fit_image, np.float32), 0.0))
    if ref.shape != test.shape or ref.ndim != 3 or ref.shape[-1] != 3:
        raise InputError(f"images to compare must both be (h, w, 3), got {ref.shape}, {test.shape}")
    e_ref = float(np.sum(ref @ LUMINANCE.astype(np.float32)))
    e_test = float(np.sum(test @ LUMINANCE.astype(np.float32)))
    ratio = e_test / e_ref if e_ref > 0 else (1.0 if e_test == 0 else math.inf)
    # Below this radiance (the scene's irradiance is 1) a picture is black: FLIP takes
    # its exposure range from the reference, which a black one has not (the library
    # aborts), so two black pictures are equal and a black table's range comes from
    # the fit's picture.
    black = 1e-8
    if float(ref.max()) < black and float(test.max()) < black:
        return 0.0, ratio
    parameters: dict[str, Any] = {}
    if float(ref.max()) < black:
        _, _, found = flip_evaluator.evaluate(test, test, "HDR", applyMagma=False)
        parameters = {
            k: found[k] for k in ("startExposure", "stopExposure", "numExposures") if k in found
        }
    _, mean, _ = flip_evaluator.evaluate(ref, test, "HDR", applyMagma=False, parameters=parameters)
    return float(mean), ratio


def render_scene_xml(scene_xml: str) -> Any:
    """Render a Mitsuba 3 scene given as XML text (file names in it absolute).

    Returns linear RGB, (h, w, 3) float64.
    """
    scene = mi.load_string(scene_xml)
    return np.array(mi.render(scene), dtype=np.float64)


def render_table_scene(
    table: merl.MerlBRDF, scene_xml: str, lobe: SamplingLobe | None = None
) -> Any:
    """The table rendered through the ``merl`` plugin on a scene (``<bsdf id="material">``).

    The table is written to a temporary MERL file, which the scene names (as
    ``export --to mitsuba --table`` does beside its scene), and removed afterwards.
    """
    with tempfile.TemporaryDirectory(prefix="brdfedit-check-") as folder:
        path = Path(folder) / "table.binary"
        merl.write(path, table)
        return render_scene_xml(table_scene_xml(scene_xml, str(path), lobe))


# A BSDF evaluated by a Python function f(wi, wo) → RGB (sr⁻¹): the models no Mitsuba
# plugin implements (glTF's, MaterialX's) rendered on the same scene, sampler and
# integrator as the table. Scenes name the function by a key of this registry.
_MODEL_PLUGIN = "brdfedit_model"
_FUNCTIONS: dict[str, Any] = {}


class _FunctionBSDF(mi.BSDF):
    """``<bsdf type="brdfedit_model">`` with a ``key`` into the function registry."""

    def __init__(self, props: Any) -> None:
        mi.BSDF.__init__(self, props)
        key = _prop(props, "key")
        if key is None or str(key) not in _FUNCTIONS:
            raise InputError(f"{_MODEL_PLUGIN} BSDF: unknown function key {key!r}")
        self.function = _FUNCTIONS[str(key)]
        flags = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [flags]
        self.m_flags = flags

    def sample(
        self, ctx: Any, si: Any, sample1: float, sample2: Any, active: bool = True
    ) -> tuple[Any, Any]:
        """Cosine-weighted sampling (used only by path tracing, not by the check)."""
        bs = mi.BSDFSample3f()
        if not active or si.wi.z <= 0.0:
            return bs, mi.Color3f(0.0)
        wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.wo, bs.pdf, bs.eta = wo, float(mi.warp.square_to_cosine_hemisphere_pdf(wo)), 1.0
        bs.sampled_type = int(mi.BSDFFlags.GlossyReflection)
        bs.sampled_component = 0
        value = self.eval(ctx, si, wo, active)
        scale = 1.0 / bs.pdf if bs.pdf > 0 else 0.0
        return bs, value * scale

    def eval(self, ctx: Any, si: Any, wo: Any, active: bool = True) -> Any:
        """f(wi, wo)·cosθo; 0 below the horizon."""
        if not active or si.wi.z <= 0.0 or wo.z <= 0.0:
            return mi.Color3f(0.0)
        f = self.function((si.wi.x, si.wi.y, si.wi.z), (wo.x, wo.y, wo.z))
        c = float(wo.z)
        return mi.Color3f(float(f[0]) * c, float(f[1]) * c, float(f[2]) * c)

    def pdf(self, ctx: Any, si: Any, wo: Any, active: bool = True) -> float:
        """Cosine-weighted density."""
        return max(float(wo.z), 0.0) / math.pi

    def eval_pdf(self, ctx: Any, si: Any, wo: Any, active: bool = True) -> tuple[Any, float]:
        """:meth:`eval` and :meth:`pdf` together."""
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def traverse(self, callback: Any) -> None:
        """Nothing is differentiable."""

    def parameters_changed(self, keys: Any = None) -> None:
        """No parameters to update."""


mi.register_bsdf(_MODEL_PLUGIN, lambda props: _FunctionBSDF(props))


def _replace_material(scene_xml: str, element: str) -> str:
    import xml.etree.ElementTree as ET

    root = ET.fromstring(scene_xml)
    for index, child in enumerate(list(root)):
        if child.tag == "bsdf" and child.get("id") == "material":
            root.remove(child)
            root.insert(index, ET.fromstring(element))
            return ET.tostring(root, encoding="unicode")
    raise InputError('scene has no top-level <bsdf id="material"> to replace')


def render_function_scene(function: Any, scene_xml: str) -> Any:
    """A scene (``<bsdf id="material">``) rendered with the BSDF f = ``function(wi, wo)``.

    ``function`` takes two local unit directions (3-tuples) and returns RGB (sr⁻¹).
    """
    key = f"f{id(function)}"
    _FUNCTIONS[key] = function
    try:
        element = (
            f'<bsdf type="{_MODEL_PLUGIN}" id="material"><string name="key" value="{key}"/></bsdf>'
        )
        return render_scene_xml(_replace_material(scene_xml, element))
    finally:
        _FUNCTIONS.pop(key, None)


def check_fit(
    table: merl.MerlBRDF,
    result: Any,
    *,
    size: int = CHECK_SIZE,
    spp: int = CHECK_SPP,
    table_image: Any = None,
) -> ImageCheck:
    """Judge a fit in image space: its render against the table's, on the export's scene.

    The scene is :func:`brdfedit.export.mitsuba_scene_xml` at ``size`` pixels and ``spp``
    samples: the table renders through the ``merl`` plugin; a ``mitsuba`` fit renders as
    the Mitsuba plugin it was fitted to (what ``export --to mitsuba`` writes); a glTF or
    MaterialX fit as its model evaluated per sample by a Python BSDF (no renderer of
    those formats runs here), on the same scene, sampler and integrator.

    Parameters
    ----------
    table
        The material.
    result
        A :class:`brdfedit.consumer_fit.ConsumerFit`.
    table_image
        The table's render of this scene, if already made (it is the same for every
        target).
    """
    from . import export

    scene_xml = (
        export.mitsuba_scene_xml(result, size=size, spp=spp) if result.target == "mitsuba" else None
    )
    base_xml = export.mitsuba_scene_xml(_any_mitsuba_fit(), size=size, spp=spp)
    if table_image is None:
        table_image = table_render(table, size=size, spp=spp)
    if scene_xml is not None:
        image = render_scene_xml(scene_xml)
        renderer = f"mitsuba {mi.variant()} ({result.plugin})"
    else:

        def function(wi: Any, wo: Any) -> Any:
            return result.evaluate_dirs(np.asarray(wi), np.asarray(wo))

        image = render_function_scene(function, base_xml)
        renderer = f"mitsuba {mi.variant()}, the {result.plugin} model as a Python BSDF"
    flip, ratio = compare_images(table_image, image)
    return ImageCheck(flip=flip, energy_ratio=ratio, renderer=renderer, size=size, spp=spp)


def _any_mitsuba_fit() -> Any:
    """A placeholder fit whose scene supplies the check's geometry (its BSDF is replaced)."""
    from .fit import FitResult

    return FitResult("ggx", np.full(3, 0.5), np.zeros(3), 0.5, 0.04)


def table_render(table: merl.MerlBRDF, *, size: int = CHECK_SIZE, spp: int = CHECK_SPP) -> Any:
    """The table through the ``merl`` plugin on the check's scene (see :func:`check_fit`)."""
    from . import export

    base_xml = export.mitsuba_scene_xml(_any_mitsuba_fit(), size=size, spp=spp)
    return render_table_scene(table, base_xml)
