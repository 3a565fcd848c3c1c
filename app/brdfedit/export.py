"""Export a fitted analytic material to Mitsuba 3, glTF 2.0 and MaterialX.

The exports write a :class:`brdfedit.consumer_fit.ConsumerFit`: the format's own BRDF
fitted to the table (glTF's metallic-roughness, MaterialX's standard_surface, Mitsuba's
``roughconductor`` or ``roughplastic``), so its parameters are written as they are: a
glTF fit's baseColor, metallic and roughness; a MaterialX fit's base_color, metalness,
specular_roughness and specular_IOR (base = specular = 1, white specular_color); a
Mitsuba fit as its plugin (a conductor's real index per channel, k = 0; a plastic's
int_ior, diffuse and specular reflectances, ``nonlinear`` off).

The functions also take a Lambert + Cook–Torrance :class:`brdfedit.fit.FitResult`
(ρd + ks·lobe with roughness α and Schlick F0), converted as below. That conversion is
what main used to export, and it loses the metal/dielectric split (DESIGN §9.1): it is
kept for the benchmark's "before" column and for callers holding such parameters.

**Mitsuba 3** (scene XML, :func:`mitsuba_scene_xml`): a ``blendbsdf`` of weight w of a
``diffuse`` (reflectance ρd/(1 − w)) and a ``roughconductor`` (the fit's distribution,
``alpha`` = α, ``specular_reflectance`` = ks/w, real index ``eta`` = (1 + √F0)/(1 − √F0)
and ``k`` = 0, so that its Fresnel term is the dielectric Fresnel equation whose
normal-incidence value is F0 — Schlick's formula approximates exactly that curve). The
blend's w = max ks / (max ks + max ρd) keeps both reflectances ≤ 1 when max ks + max ρd
≤ 1; they are written as unbounded ``srgb`` textures, since a fit's ks may exceed 1 (its
ks·F does only at grazing angles when F0 is small). Mitsuba's microfacet plugins use the
same D and separable Smith G as :mod:`brdfedit.fit` (Beckmann: the same rational G1), so
the BSDF equals the fit up to Fresnel (exact vs Schlick) and F0 ≥ :data:`F0_MIRROR` uses
a perfect mirror (``material="none"``). The scene adds a unit sphere, a directional
light and an orthographic camera matching the project's reference view (``[−1, 1]²``,
looking along −z, +y up).

**glTF 2.0** (:func:`gltf_bytes`; ``.glb`` or ``.gltf`` with the buffer embedded as a
data URI): a UV sphere with one ``pbrMetallicRoughness`` material. glTF's model is
GGX with α = roughness², a dielectric F0 of 0.04 mixed towards ``baseColor`` by
``metallic``, and diffuse ``(1 − metallic)·baseColor``. The mapping (:func:`gltf_material`):

- ``roughnessFactor = sqrt(α)`` (for a Beckmann fit too: the two α agree closely
  for α ≲ 0.5);
- S = ks·F0 is the fit's specular reflectance at normal incidence (RGB), ρd its
  diffuse albedo. With u = 1 − metallic, glTF gives diffuse u·baseColor and
  specular 0.04·u + (1 − u)·baseColor; matching both in luminance (Y) gives
  0.04u² − (Y(ρd) + Y(S))·u + Y(ρd) = 0, whose smaller root, clipped to [0, 1], is
  u; then per channel ``baseColor`` is the least-squares solution b of u·b = ρd and
  (1 − u)·b + 0.04u = S (exact when the luminance match is), clipped to [0, 1]. A
  dielectric fit (S ≤ 0.04) gives metallic 0 and baseColor ρd; one with no diffuse
  gives metallic 1 and baseColor S. A specular weaker than glTF's 0.04 cannot be
  represented (it comes out at 0.04).

**MaterialX** (:func:`mtlx_document`): a ``standard_surface`` in the same metallic
workflow as the glTF export, so the two agree: ``base`` = 1, ``base_color`` =
glTF's baseColor, ``metalness`` = glTF's metallic, ``specular`` = 1 (white),
``specular_roughness`` = sqrt(α) (standard_surface's α is roughness², GGX) and
``specular_IOR`` = 1.5 (F0 = 0.04 for the dielectric part). standard_surface
attenuates its base layer by the specular layer's (1 − F), which the fit does not.
The document is checked (:func:`check_mtlx`) against MaterialX's standard data
libraries, where ``standard_surface`` and its inputs are declared: without them
``validate()`` knows no node definitions and passes any input name.
"""

from __future__ import annotations

import base64
import json
import math
import struct
import xml.etree.ElementTree as ET
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from . import strictjson
from .colours import LUMINANCE
from .consumer_fit import ConsumerFit
from .errors import InputError
from .fit import FitResult

__all__ = [
    "F0_MIRROR",
    "FORMATS",
    "GLTF_DIELECTRIC_F0",
    "check_mtlx",
    "eta_from_f0",
    "gltf_bytes",
    "gltf_material",
    "mitsuba_bsdf",
    "mitsuba_scene_xml",
    "mtlx_document",
    "uv_sphere",
]

#: Export targets of ``brdfedit export --to``.
FORMATS: tuple[str, ...] = ("mitsuba", "gltf", "mtlx")
#: F0 at or above which the Mitsuba export uses a perfect mirror Fresnel.
F0_MIRROR = 0.9999
#: glTF's fixed dielectric reflectance at normal incidence.
GLTF_DIELECTRIC_F0 = 0.04
_ETA_MIN = 1.0001  # eta = 1 would make the exact Fresnel vanish even at grazing
_MITSUBA_EXTRA = "export"  # the pyproject extra holding mitsuba, materialx, pygltflib


def _missing(package: str) -> InputError:
    return InputError(f"{package} is not installed: pip install 'brdfedit[{_MITSUBA_EXTRA}]'")


def eta_from_f0(f0: float) -> float:
    """The real index of refraction whose normal-incidence Fresnel reflectance is ``f0``."""
    root = math.sqrt(min(max(f0, 0.0), F0_MIRROR))
    return max((1.0 + root) / (1.0 - root), _ETA_MIN)


def _rgb(values: npt.ArrayLike) -> str:
    return ", ".join(f"{float(v):.9g}" for v in np.asarray(values).reshape(3))


# ---------------------------------------------------------------------- Mitsuba 3


def _rgb_texture(parent: ET.Element, name: str, values: npt.ArrayLike) -> None:
    # An <rgb> reflectance must lie in [0, 1]; a fit's ks·F can exceed 1 at grazing
    # angles (e.g. a small F0 with a large ks), so the value is declared unbounded.
    texture = ET.SubElement(parent, "texture", type="srgb", name=name)
    ET.SubElement(texture, "rgb", name="color", value=_rgb(values))
    ET.SubElement(texture, "boolean", name="unbounded", value="true")


def mitsuba_bsdf(result: FitResult | ConsumerFit) -> ET.Element:
    """The fit as a Mitsuba 3 ``<bsdf>`` element (see the module docstring).

    A :class:`~brdfedit.consumer_fit.ConsumerFit` of the ``mitsuba`` target is written
    as the plugin it was fitted to (``roughconductor`` or ``roughplastic``); a Lambert +
    Cook–Torrance :class:`~brdfedit.fit.FitResult` as a blend of ``diffuse`` and
    ``roughconductor``.
    """
    if isinstance(result, ConsumerFit):
        return _consumer_bsdf(result)
    kd = np.asarray(result.diffuse, dtype=np.float64)
    ks = np.asarray(result.specular, dtype=np.float64)
    top_d, top_s = float(kd.max()), float(ks.max())
    weight = top_s / (top_s + top_d) if top_s + top_d > 0 else 0.5
    weight = min(max(weight, 1e-6), 1.0 - 1e-6)
    blend = ET.Element("bsdf", type="blendbsdf", id="material")
    ET.SubElement(blend, "float", name="weight", value=f"{weight:.9g}")
    diffuse = ET.SubElement(blend, "bsdf", type="diffuse")
    _rgb_texture(diffuse, "reflectance", kd / (1.0 - weight))
    lobe = ET.SubElement(blend, "bsdf", type="roughconductor")
    ET.SubElement(lobe, "string", name="distribution", value=result.model)
    ET.SubElement(lobe, "float", name="alpha", value=f"{result.roughness:.9g}")
    if result.f0 >= F0_MIRROR:
        ET.SubElement(lobe, "string", name="material", value="none")
    else:
        ET.SubElement(lobe, "float", name="eta", value=f"{eta_from_f0(result.f0):.9g}")
        ET.SubElement(lobe, "float", name="k", value="0")
    _rgb_texture(lobe, "specular_reflectance", ks / weight)
    return blend


def _consumer_bsdf(result: ConsumerFit) -> ET.Element:
    """A ``mitsuba`` consumer fit as its own plugin's element."""
    if result.target != "mitsuba":
        raise InputError(f"a {result.target} fit is not a Mitsuba BSDF")
    p = result.params
    bsdf = ET.Element("bsdf", type=result.plugin, id="material")
    ET.SubElement(bsdf, "string", name="distribution", value=result.distribution)
    ET.SubElement(bsdf, "float", name="alpha", value=f"{float(p['alpha']):.9g}")
    if result.plugin == "roughconductor":
        # Real indices per channel (k = 0): the fitted coloured F0 with its exact Fresnel.
        ET.SubElement(bsdf, "rgb", name="eta", value=_rgb(p["eta"]))
        ET.SubElement(bsdf, "rgb", name="k", value="0, 0, 0")
        return bsdf
    ET.SubElement(bsdf, "float", name="int_ior", value=f"{float(p['eta']):.9g}")
    ET.SubElement(bsdf, "float", name="ext_ior", value="1")
    ET.SubElement(bsdf, "boolean", name="nonlinear", value="false")
    ET.SubElement(bsdf, "rgb", name="diffuse_reflectance", value=_rgb(p["diffuse_reflectance"]))
    _rgb_texture(bsdf, "specular_reflectance", p["specular_reflectance"])
    return bsdf


def mitsuba_scene_xml(
    result: FitResult | ConsumerFit,
    light: tuple[float, float, float] = (0.5, 0.5, 1.0),
    irradiance: float = 1.0,
    size: int = 256,
    spp: int = 16,
) -> str:
    """A Mitsuba 3 scene: the fit on a unit sphere under one directional light.

    Parameters
    ----------
    result
        The fit.
    light
        Direction *towards* the light (world frame, camera looking along −z).
    irradiance
        Irradiance of the directional light (W m⁻² per RGB channel); the radiance of
        a pixel is then f·cosθi·irradiance, as in the project's reference render.
    size, spp
        Film size (pixels, square) and samples per pixel.
    """
    direction = -np.asarray(light, dtype=np.float64)
    norm = float(np.linalg.norm(direction))
    if not (norm > 0 and math.isfinite(norm)):
        raise InputError(f"light direction must be a non-zero vector, got {light}")
    direction = direction / norm
    scene = ET.Element("scene", version="3.0.0")
    ET.SubElement(scene, "integrator", type="direct")
    sensor = ET.SubElement(scene, "sensor", type="orthographic")
    transform = ET.SubElement(sensor, "transform", name="to_world")
    ET.SubElement(transform, "lookat", origin="0, 0, 5", target="0, 0, 0", up="0, 1, 0")
    sampler = ET.SubElement(sensor, "sampler", type="stratified")
    ET.SubElement(sampler, "integer", name="sample_count", value=str(int(spp)))
    film = ET.SubElement(sensor, "film", type="hdrfilm")
    ET.SubElement(film, "integer", name="width", value=str(int(size)))
    ET.SubElement(film, "integer", name="height", value=str(int(size)))
    ET.SubElement(film, "string", name="pixel_format", value="rgb")
    ET.SubElement(film, "rfilter", type="box")
    scene.append(mitsuba_bsdf(result))
    shape = ET.SubElement(scene, "shape", type="sphere")
    ET.SubElement(shape, "point", name="center", value="0, 0, 0")
    ET.SubElement(shape, "float", name="radius", value="1")
    ET.SubElement(shape, "ref", id="material")
    emitter = ET.SubElement(scene, "emitter", type="directional")
    ET.SubElement(emitter, "vector", name="direction", value=_rgb(direction))
    ET.SubElement(emitter, "rgb", name="irradiance", value=_rgb([irradiance] * 3))
    ET.indent(scene)
    what = (
        f"{result.plugin} ({result.distribution}) fit"
        if isinstance(result, ConsumerFit)
        else f"Lambert + {result.model} fit"
    )
    comment = (
        f"<!-- brdfedit export: {what} "
        f"(relative error {result.relative_error:.4g}) of {result.source or 'a material'} -->\n"
    )
    return comment + ET.tostring(scene, encoding="unicode") + "\n"


# ------------------------------------------------------------------------- glTF 2.0


def gltf_material(result: FitResult | ConsumerFit) -> dict[str, Any]:
    """baseColor (RGB), metallic and roughness of a glTF fit, or mapped from a Lambert +
    Cook–Torrance fit (see the module docstring)."""
    if isinstance(result, ConsumerFit):
        if result.target != "gltf":
            raise InputError(f"a {result.target} fit is not a glTF material")
        p = result.params
        return {
            "baseColorFactor": [min(max(float(v), 0.0), 1.0) for v in p["baseColorFactor"]],
            "metallicFactor": min(max(float(p["metallicFactor"]), 0.0), 1.0),
            "roughnessFactor": min(max(float(p["roughnessFactor"]), 0.0), 1.0),
        }
    kd = np.asarray(result.diffuse, dtype=np.float64)
    s = np.asarray(result.specular, dtype=np.float64) * result.f0
    y_d, y_s = float(LUMINANCE @ kd), float(LUMINANCE @ s)
    a, b, c = GLTF_DIELECTRIC_F0, -(y_d + y_s), y_d
    disc = max(b * b - 4.0 * a * c, 0.0)
    u = (-b - math.sqrt(disc)) / (2.0 * a)  # the smaller root lies in [0, 1]
    u = min(max(u, 0.0), 1.0)
    # Per channel, the least-squares b of u·b = ρd and (1 − u)·b + 0.04u = S: exact
    # when the luminance match is, b = ρd for a dielectric (u = 1), b = S for a metal.
    base = (u * kd + (1.0 - u) * (s - GLTF_DIELECTRIC_F0 * u)) / (u * u + (1.0 - u) ** 2)
    base = np.clip(base, 0.0, 1.0)
    return {
        "baseColorFactor": [float(v) for v in base],
        "metallicFactor": float(1.0 - u),
        "roughnessFactor": float(min(max(math.sqrt(result.roughness), 0.0), 1.0)),
    }


def uv_sphere(
    n_lat: int = 32, n_lon: int = 64
) -> tuple[
    npt.NDArray[np.float32],
    npt.NDArray[np.float32],
    npt.NDArray[np.float32],
    npt.NDArray[np.uint32],
]:
    """A unit UV sphere: positions (n, 3), normals (n, 3), uvs (n, 2), triangles (m, 3).

    Counter-clockwise triangles seen from outside; the poles' degenerate triangles are
    left out.
    """
    if n_lat < 2 or n_lon < 3:
        raise InputError(f"sphere needs n_lat >= 2 and n_lon >= 3, got {n_lat}, {n_lon}")
    v = np.linspace(0.0, 1.0, n_lat + 1)
    u = np.linspace(0.0, 1.0, n_lon + 1)
    theta = v * np.pi
    phi = u * 2.0 * np.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    pos = np.stack([np.sin(th) * np.cos(ph), np.cos(th), -np.sin(th) * np.sin(ph)], axis=-1)
    uv = np.stack(np.meshgrid(v, u, indexing="ij")[::-1], axis=-1)
    pos = pos.reshape(-1, 3).astype(np.float32)
    normals = pos / np.linalg.norm(pos, axis=1, keepdims=True)
    tris: list[tuple[int, int, int]] = []
    width = n_lon + 1
    for i in range(n_lat):
        for j in range(n_lon):
            a, b = i * width + j, i * width + j + 1
            c, d = (i + 1) * width + j, (i + 1) * width + j + 1
            if i != 0:
                tris.append((a, c, b))
            if i != n_lat - 1:
                tris.append((b, c, d))
    return (
        pos,
        normals.astype(np.float32),
        uv.reshape(-1, 2).astype(np.float32),
        np.asarray(tris, dtype=np.uint32),
    )


def gltf_bytes(result: FitResult | ConsumerFit, binary: bool = True) -> bytes:
    """A glTF 2.0 asset (a UV sphere with the fit's material) as ``.glb`` or ``.gltf`` bytes."""
    try:
        import pygltflib as g
    except ImportError:
        raise _missing("pygltflib") from None
    pos, normals, _, tris = uv_sphere()
    chunks = [pos.tobytes(), normals.tobytes(), tris.tobytes()]
    offsets = np.cumsum([0] + [len(c) for c in chunks]).tolist()
    blob = b"".join(chunks)
    views = [
        g.BufferView(buffer=0, byteOffset=offsets[i], byteLength=len(chunks[i]), target=target)
        for i, target in enumerate([g.ARRAY_BUFFER] * 2 + [g.ELEMENT_ARRAY_BUFFER])
    ]
    accessors = [
        g.Accessor(
            bufferView=0,
            componentType=g.FLOAT,
            count=len(pos),
            type=g.VEC3,
            min=[float(v) for v in pos.min(axis=0)],
            max=[float(v) for v in pos.max(axis=0)],
        ),
        g.Accessor(bufferView=1, componentType=g.FLOAT, count=len(normals), type=g.VEC3),
        g.Accessor(bufferView=2, componentType=g.UNSIGNED_INT, count=tris.size, type=g.SCALAR),
    ]
    params = gltf_material(result)
    what = result.plugin if isinstance(result, ConsumerFit) else result.model
    material = g.Material(
        name=f"{result.source or 'brdfedit'} ({what} fit)",
        pbrMetallicRoughness=g.PbrMetallicRoughness(
            baseColorFactor=[*params["baseColorFactor"], 1.0],
            metallicFactor=params["metallicFactor"],
            roughnessFactor=params["roughnessFactor"],
        ),
        doubleSided=False,
    )
    # No texture uses the texture coordinates, so they are left out (the validator
    # would report them unused).
    primitive = g.Primitive(attributes=g.Attributes(POSITION=0, NORMAL=1), indices=2, material=0)
    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator="brdfedit"),
        scene=0,
        scenes=[g.Scene(nodes=[0])],
        nodes=[g.Node(mesh=0, name="sphere")],
        meshes=[g.Mesh(primitives=[primitive], name="sphere")],
        materials=[material],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))],
    )
    if not binary:
        doc.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(
            blob
        ).decode("ascii")
        # pygltflib's own text would carry a NaN as the non-JSON token NaN
        return (strictjson.dumps(json.loads(doc.to_json()), indent=2) + "\n").encode("utf-8")
    # GLB: 12-byte header, a JSON chunk padded with spaces, a BIN chunk padded with 0.
    text = strictjson.dumps(json.loads(doc.to_json()), compact=True).encode("utf-8")
    text += b" " * (-len(text) % 4)
    body = blob + b"\x00" * (-len(blob) % 4)
    total = 12 + 8 + len(text) + 8 + len(body)
    return (
        struct.pack("<4sII", b"glTF", 2, total)
        + struct.pack("<I4s", len(text), b"JSON")
        + text
        + struct.pack("<I4s", len(body), b"BIN\x00")
        + body
    )


# ------------------------------------------------------------------------ MaterialX


def mtlx_document(result: FitResult | ConsumerFit) -> str:
    """A MaterialX document (``standard_surface``) for the fit, validated, as XML text.

    Raises
    ------
    InputError
        If MaterialX is missing or the document does not validate.
    """
    try:
        import MaterialX as mx
    except ImportError:
        raise _missing("materialx") from None
    if isinstance(result, ConsumerFit):
        if result.target != "mtlx":
            raise InputError(f"a {result.target} fit is not a MaterialX standard_surface")
        p = result.params
        base_color = [min(max(float(v), 0.0), 1.0) for v in p["base_color"]]
        metalness = float(p["metalness"])
        roughness = float(p["specular_roughness"])
        ior = float(p["specular_IOR"])
    else:
        mapped = gltf_material(result)
        base_color = mapped["baseColorFactor"]
        metalness = mapped["metallicFactor"]
        roughness = mapped["roughnessFactor"]
        ior = eta_from_f0(GLTF_DIELECTRIC_F0)
    doc = mx.createDocument()
    shader = doc.addNode("standard_surface", "SR_brdfedit", mx.SURFACE_SHADER_TYPE_STRING)
    values: list[tuple[str, str, Any]] = [
        ("base", "float", 1.0),
        ("base_color", "color3", mx.Color3(*base_color)),
        ("metalness", "float", metalness),
        ("specular", "float", 1.0),
        ("specular_color", "color3", mx.Color3(1.0, 1.0, 1.0)),
        ("specular_roughness", "float", roughness),
        ("specular_IOR", "float", ior),
    ]
    for name, kind, value in values:
        shader.setInputValue(name, value, kind)
    doc.addMaterialNode("M_brdfedit", shader)
    text = str(mx.writeToXmlString(doc))
    check_mtlx(text)
    return text


@lru_cache(maxsize=1)
def _mtlx_standard_libraries() -> Any:
    """MaterialX's standard data libraries (node definitions), loaded once per process."""
    import MaterialX as mx

    libraries = mx.createDocument()
    files = mx.loadLibraries(
        mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), libraries
    )
    if not files:
        # Validating without them would pass any input name: refuse instead.
        raise InputError(
            "MaterialX's standard libraries were not found "
            f"(searched {mx.getDefaultDataSearchPath().asString()})"
        )
    return libraries


def check_mtlx(text: str) -> None:
    """Check a MaterialX document (XML text) against the standard data libraries.

    The libraries are imported into a copy read from ``text`` (the written text is what
    is checked, and it stays free of the libraries' thousands of definitions), so a
    node's inputs must match its declaration (e.g. ``standard_surface``'s names and
    types).

    Raises
    ------
    InputError
        If MaterialX is missing, its libraries are not found, the text does not parse
        or the document does not validate.
    """
    try:
        import MaterialX as mx
    except ImportError:
        raise _missing("materialx") from None
    doc = mx.createDocument()
    try:
        mx.readFromXmlString(doc, text)
    except (mx.ExceptionParseError, mx.Exception) as exc:
        raise InputError(f"MaterialX document does not parse: {exc}") from None
    doc.importLibrary(_mtlx_standard_libraries())
    ok, message = doc.validate()
    if not ok:
        detail = "; ".join(line.strip() for line in message.splitlines() if line.strip())
        raise InputError(f"MaterialX document does not validate: {detail}")
