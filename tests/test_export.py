"""Exports to Mitsuba 3, glTF 2.0 and MaterialX, each checked by its own consumer."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from brdfedit import consumer_fit, export, merl
from brdfedit.fit import FitResult
from cli_helpers import run_cli
from consumers import (
    analytic_sphere,
    mitsuba_scalar_rgb,
    mtlx_read_and_validate,
    validate_gltf,
)
from render_reference import ggx_table, ortho_sphere

GGX = FitResult("ggx", (0.3, 0.2, 0.1), (0.5, 0.45, 0.4), 0.2, 0.04, source="ggx test")
BECKMANN = FitResult("beckmann", (0.05, 0.1, 0.2), (0.8, 0.8, 0.8), 0.08, 0.3)
MIRROR = FitResult("ggx", (0.0, 0.0, 0.0), (0.9, 0.6, 0.3), 0.05, 1.0)
# A fabric-like fit: small F0, ks > 1 (reflectances beyond 1 at grazing angles).
FABRIC = FitResult("ggx", (0.001, 0.001, 0.02), (0.83, 0.9, 1.4), 0.78, 0.067)


@pytest.fixture(scope="module")
def mi():
    return mitsuba_scalar_rgb()


@pytest.mark.parametrize(
    "result", [GGX, BECKMANN, MIRROR, FABRIC], ids=["ggx", "beckmann", "mirror", "fabric"]
)
def test_mitsuba_scene_renders_the_fit(mi, tmp_path: Path, result: FitResult) -> None:
    size, light = 48, (0.5, 0.5, 1.0)
    path = tmp_path / "scene.xml"
    path.write_text(export.mitsuba_scene_xml(result, light=light, size=size, spp=16))
    image = np.array(mi.render(mi.load_file(str(path))))
    assert image.shape == (size, size, 3)
    assert np.all(np.isfinite(image)) and image.max() > 0.01
    # Mitsuba's render against the closed form (pixel centres; silhouette pixels left
    # out, where Mitsuba's pixel integration differs from a centre sample). The
    # remaining difference: exact Fresnel (Mitsuba) vs Schlick's approximation (the fit).
    expected = analytic_sphere(result, size, light)
    _, inside, radius = ortho_sphere(size)
    keep = inside & (radius < 0.9) & (expected.sum(-1) > 1e-3)
    rel = np.abs(image - expected)[keep] / expected[keep]
    assert np.median(rel) < 0.02


def test_mitsuba_bsdf_blend_keeps_reflectances_physical() -> None:
    element = export.mitsuba_bsdf(GGX)
    weight = float(element.find("float").get("value"))
    values = {
        e.get("name"): [float(v) for v in e.find("rgb").get("value").split(",")]
        for e in element.iter("texture")
    }
    assert max(values["reflectance"]) <= 1.0 and max(values["specular_reflectance"]) <= 1.0
    assert np.allclose(np.multiply(values["reflectance"], 1 - weight), GGX.diffuse)
    assert np.allclose(np.multiply(values["specular_reflectance"], weight), GGX.specular)
    eta = export.eta_from_f0(GGX.f0)
    assert ((eta - 1) / (eta + 1)) ** 2 == pytest.approx(GGX.f0)


# --------------------------------------------------------------------------- glTF


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_gltf_export_passes_the_khronos_validator(tmp_path: Path, suffix: str) -> None:
    pytest.importorskip("pygltflib", reason="pygltflib not installed (extra 'export')")
    path = tmp_path / f"sphere{suffix}"
    path.write_bytes(export.gltf_bytes(GGX, binary=suffix == ".glb"))
    report = validate_gltf(path)
    issues = report["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    assert report["info"]["materialCount"] == 1
    assert report["info"]["totalTriangleCount"] > 1000


def test_gltf_material_mapping() -> None:
    # A dielectric: no metal, baseColor the diffuse albedo, roughness sqrt(alpha).
    plastic = FitResult("ggx", (0.5, 0.3, 0.2), (1.0, 1.0, 1.0), 0.09, 0.04)
    m = export.gltf_material(plastic)
    assert m["metallicFactor"] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(m["baseColorFactor"], plastic.diffuse)
    assert m["roughnessFactor"] == pytest.approx(0.3)
    # A metal: no diffuse, baseColor the normal-incidence specular ks·F0.
    m = export.gltf_material(MIRROR)
    assert m["metallicFactor"] == pytest.approx(1.0)
    assert np.allclose(m["baseColorFactor"], np.asarray(MIRROR.specular) * MIRROR.f0)
    # In between, glTF's diffuse (1 − m)·b and specular 0.04(1 − m) + m·b match the fit.
    mixed = FitResult("ggx", (0.2, 0.2, 0.2), (0.5, 0.5, 0.5), 0.1, 0.6)
    m = export.gltf_material(mixed)
    u, b = 1 - m["metallicFactor"], np.asarray(m["baseColorFactor"])
    assert 0 < m["metallicFactor"] < 1
    assert np.allclose(u * b, mixed.diffuse, atol=1e-9)
    assert np.allclose(0.04 * u + (1 - u) * b, np.asarray(mixed.specular) * mixed.f0)


def test_uv_sphere_is_a_closed_unit_sphere() -> None:
    pos, normals, uvs, tris = export.uv_sphere(8, 16)
    assert np.allclose(np.linalg.norm(pos, axis=1), 1.0, atol=1e-6)
    # Outward, counter-clockwise triangles: the signed volume is close to 4π/3.
    a, b, c = pos[tris[:, 0]], pos[tris[:, 1]], pos[tris[:, 2]]
    volume = np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0
    assert 0.9 * 4 * math.pi / 3 < volume < 4 * math.pi / 3
    assert uvs.shape == (len(pos), 2) and normals.shape == pos.shape


# ---------------------------------------------------------------------- MaterialX


def test_mtlx_export_validates_and_carries_the_mapping() -> None:
    text = export.mtlx_document(BECKMANN)
    doc, ok, message = mtlx_read_and_validate(text)
    assert ok, message
    shader = doc.getNode("SR_brdfedit")
    assert shader.getCategory() == "standard_surface"
    assert shader.getInputValue("specular_roughness") == pytest.approx(math.sqrt(0.08), rel=1e-5)
    gltf = export.gltf_material(BECKMANN)
    assert shader.getInputValue("metalness") == pytest.approx(gltf["metallicFactor"], abs=1e-5)
    assert len(doc.getMaterialNodes()) == 1


def test_mtlx_validation_uses_the_standard_libraries() -> None:
    # A misspelt standard_surface input: validate() alone passes it (no node definitions
    # loaded); with the standard libraries imported it fails, in the tests and in the
    # exporter's own check.
    mx = pytest.importorskip("MaterialX", reason="materialx not installed (extra 'export')")
    good = export.mtlx_document(GGX)
    bad = good.replace('name="specular_roughness"', 'name="specular_rougness"')
    assert bad != good
    bare = mx.createDocument()
    mx.readFromXmlString(bare, bad)
    assert bare.validate()[0]  # why the libraries are needed
    _, ok, message = mtlx_read_and_validate(bad)
    assert not ok and "specular_rougness" in message
    with pytest.raises(export.InputError, match="specular_rougness"):
        export.check_mtlx(bad)
    # A wrong type is caught too; the exporter's own document passes.
    retyped = good.replace('name="metalness" type="float"', 'name="metalness" type="color3"')
    assert retyped != good and not mtlx_read_and_validate(retyped)[1]
    with pytest.raises(export.InputError, match="does not validate"):
        export.check_mtlx(retyped)
    export.check_mtlx(good)


# ---------------------------------------------------------------------------- CLI


@pytest.fixture(scope="module")
def table_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("export") / "ggx.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(ggx_table(0.15, (0.1, 0.1, 0.1), (0.4, 0.2, 0.1))))
    return path


@pytest.mark.parametrize(
    ("fmt", "name"), [("mitsuba", "a.xml"), ("gltf", "a.glb"), ("mtlx", "a.mtlx")]
)
def test_cli_export_writes_and_refuses_to_overwrite(
    tmp_path: Path, table_file: Path, fmt: str, name: str
) -> None:
    out = tmp_path / name
    cache = ("--cache", str(tmp_path.parent / "export-cache"))
    proc = run_cli(*cache, "export", str(table_file), "--to", fmt, "-o", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    # The format's own model, fitted to the table (Lambert + GGX of α = 0.15).
    assert report["fit"]["target"] == fmt
    fitted = consumer_fit.ConsumerFit.from_dict(report["fit"])
    assert fitted.alpha == pytest.approx(0.15, rel=0.3)
    first = out.read_bytes()
    assert first
    again = run_cli(*cache, "export", str(table_file), "--to", fmt, "-o", str(out))
    assert again.returncode == 2 and "file exists" in again.stderr and again.stdout == ""
    assert out.read_bytes() == first
    forced = run_cli(*cache, "export", str(table_file), "--to", fmt, "-o", str(out), "--force")
    assert forced.returncode == 0, forced.stderr
    assert list(tmp_path.glob(".*")) == []  # no temporary left behind


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_cli_export_file_mode_follows_the_umask(
    tmp_path: Path, table_file: Path, umask: int
) -> None:
    # A plain open() would create the file with 0o666 & ~umask; so must the export.
    out = tmp_path / "a.mtlx"
    cache = ("--cache", str(tmp_path.parent / "export-cache"))
    old = os.umask(umask)
    try:
        proc = run_cli(*cache, "export", str(table_file), "--to", "mtlx", "-o", str(out))
    finally:
        os.umask(old)
    assert proc.returncode == 0, proc.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("{table}", "--to", "gltf", "-o", "{tmp}/a.xml"), "writes .glb or .gltf files"),
        (("{table}", "--to", "mtlx", "-o", "{tmp}/nofolder/a.mtlx"), "does not exist"),
        (("missing.binary", "--to", "mtlx", "-o", "{tmp}/a.mtlx"), "missing.binary: bad file"),
        (("{table}", "--to", "obj", "-o", "{tmp}/a.obj"), "invalid choice"),
    ],
)
def test_cli_export_bad_input(
    tmp_path: Path, table_file: Path, args: tuple[str, ...], needle: str
) -> None:
    argv = [a.replace("{table}", str(table_file)).replace("{tmp}", str(tmp_path)) for a in args]
    proc = run_cli("--cache", str(tmp_path / "c"), "export", *argv)
    assert proc.returncode == 2
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert list(tmp_path.glob("a.*")) == []


@pytest.mark.parametrize(
    ("module", "call"),
    [
        ("pygltflib", lambda: export.gltf_bytes(GGX)),
        ("MaterialX", lambda: export.mtlx_document(GGX)),
    ],
)
def test_missing_optional_package_names_the_extra(monkeypatch, module: str, call) -> None:
    import sys

    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` fail
    with pytest.raises(export.InputError, match=r"brdfedit\[export\]"):
        call()
