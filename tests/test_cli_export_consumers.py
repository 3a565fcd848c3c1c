"""What ``brdfedit export`` writes, loaded by each format's real consumer.

The exports run through :func:`brdfedit.cli.main` in process, as a user would run them
(``--json`` for the report), on a Lambert + GGX table of known parameters; the files
are then read by the consumers of :mod:`consumers` (the same ones as the exporter's
unit tests in ``test_export.py``):

- Mitsuba 3 (``scalar_rgb``) loads the ``.xml`` scene and renders it (small
  pixel-centre sensor); the picture matches the reported fit in closed form;
- ``--table``: Mitsuba loads the scene with the ``merl`` plugin, which renders the table
  written beside it; the picture matches the numpy reference of the table;
- pygltflib loads the ``.gltf`` / ``.glb``; its material is the reported mapping and its
  positions a unit sphere; the Khronos validator reports no error and no warning;
- MaterialX reads the ``.mtlx`` and validates it with the standard libraries loaded.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import cli, merl
from brdfedit.consumer_fit import ConsumerFit
from consumers import analytic_sphere, mitsuba_scalar_rgb, mtlx_read_and_validate, validate_gltf
from render_reference import ggx_table, ortho_sphere, render_sphere_reference

ALPHA = 0.15  # the table's
#: The scene's light (direction towards it): export.mitsuba_scene_xml's default.
SCENE_LIGHT = (0.5, 0.5, 1.0)
RENDER_SIZE = 48
MEDIAN_TOLERANCE = 0.02
DATA_URI_PREFIX = "data:application/octet-stream;base64,"


@pytest.fixture(scope="module")
def table_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("export-in") / "ggx.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(ggx_table(ALPHA, (0.1, 0.1, 0.1), (0.4, 0.2, 0.1))))
    return path


def export_cli(
    capsys: pytest.CaptureFixture[str], table: Path, fmt: str, out: Path, *extra: str
) -> dict[str, Any]:
    """``brdfedit export TABLE --to FMT -o OUT --json`` in process: its report."""
    capsys.readouterr()
    args = ["export", str(table), "--to", fmt, "-o", str(out), *extra, "--json"]
    assert cli.main(args) == 0, capsys.readouterr().err
    report: dict[str, Any] = json.loads(capsys.readouterr().out)
    assert report["output"] == str(out) and out.is_file()
    # The format's own model fitted to the table (brdfedit.consumer_fit).
    assert report["fit"]["target"] == fmt
    return report


def _render_small(scene_path: Path) -> np.ndarray:
    """The scene file's objects and light, seen by a small pixel-centre sensor."""
    mi = mitsuba_scalar_rgb()
    import brdfedit.mitsuba  # registers the merl plugin (used by --table scenes)

    scene = mi.load_file(str(scene_path))
    sensor = mi.load_dict(brdfedit.mitsuba.pixel_centre_sensor(RENDER_SIZE))
    return np.array(mi.render(scene, sensor=sensor), dtype=np.float64)


def _median_relative_error(image: np.ndarray, expected: np.ndarray) -> float:
    # Silhouette pixels are left out (a pixel centre barely inside the sphere).
    _, inside, radius = ortho_sphere(RENDER_SIZE)
    keep = inside & (radius < 0.9) & (expected.mean(axis=-1) > 1e-3)
    assert keep.sum() > 100
    rel = np.abs(image[keep] - expected[keep]) / expected[keep]
    return float(np.median(rel))


def test_mitsuba_scene_from_the_cli_renders_the_fit(
    capsys: pytest.CaptureFixture[str], table_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "scene.xml"
    report = export_cli(capsys, table_file, "mitsuba", out)
    image = _render_small(out)
    assert image.shape == (RENDER_SIZE, RENDER_SIZE, 3) and np.all(np.isfinite(image))
    # The exported plugin renders the fitted model (its own Fresnel and shadowing).
    expected = analytic_sphere(ConsumerFit.from_dict(report["fit"]), RENDER_SIZE, SCENE_LIGHT)
    assert _median_relative_error(image, expected) < MEDIAN_TOLERANCE


def test_mitsuba_table_scene_from_the_cli_renders_the_table(
    capsys: pytest.CaptureFixture[str], table_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "scene.xml"
    report = export_cli(capsys, table_file, "mitsuba", out, "--table")
    beside = tmp_path / "scene.binary"
    assert report["table"] == str(beside) and beside.read_bytes() == table_file.read_bytes()
    image = _render_small(out)
    expected, _, _ = render_sphere_reference(merl.read(table_file).rgb, RENDER_SIZE, SCENE_LIGHT)
    assert _median_relative_error(image, expected) < MEDIAN_TOLERANCE


def _gltf_positions(doc: Any, blob: bytes) -> np.ndarray:
    """The POSITION accessor's float32 vec3s, decoded from the buffer by hand."""
    accessor = doc.accessors[doc.meshes[0].primitives[0].attributes.POSITION]
    view = doc.bufferViews[accessor.bufferView]
    start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
    data = np.frombuffer(blob, dtype="<f4", count=3 * accessor.count, offset=start)
    return data.reshape(-1, 3)


@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_gltf_from_the_cli_loads_and_validates(
    capsys: pytest.CaptureFixture[str], table_file: Path, tmp_path: Path, suffix: str
) -> None:
    pygltflib = pytest.importorskip("pygltflib", reason="pygltflib not installed (extra 'export')")
    out = tmp_path / f"sphere{suffix}"
    report = export_cli(capsys, table_file, "gltf", out)
    if suffix == ".glb":
        doc = pygltflib.GLTF2.load_binary(str(out))
        blob = doc.binary_blob()
    else:
        doc = pygltflib.GLTF2.load_json(str(out))
        uri = doc.buffers[0].uri
        assert uri.startswith(DATA_URI_PREFIX)
        blob = base64.b64decode(uri[len(DATA_URI_PREFIX) :])
    assert doc.asset.version == "2.0" and len(blob) == doc.buffers[0].byteLength
    pbr = doc.materials[0].pbrMetallicRoughness
    mapping = report["gltf_material"]
    assert pbr.baseColorFactor == pytest.approx([*mapping["baseColorFactor"], 1.0])
    assert pbr.metallicFactor == pytest.approx(mapping["metallicFactor"])
    assert pbr.roughnessFactor == pytest.approx(report["fit"]["params"]["roughnessFactor"])
    positions = _gltf_positions(doc, blob)
    assert len(positions) > 100
    assert np.allclose(np.linalg.norm(positions, axis=1), 1.0, atol=1e-6)
    validation = validate_gltf(out)
    issues = validation["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    assert validation["info"]["materialCount"] == 1


def test_mtlx_from_the_cli_validates_with_the_standard_libraries(
    capsys: pytest.CaptureFixture[str], table_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "material.mtlx"
    report = export_cli(capsys, table_file, "mtlx", out)
    doc, ok, message = mtlx_read_and_validate(out.read_text(encoding="utf-8"))
    assert ok, message
    shader = doc.getNode("SR_brdfedit")
    assert shader is not None and shader.getCategory() == "standard_surface"
    fitted = report["fit"]["params"]
    assert shader.getInputValue("specular_roughness") == pytest.approx(
        fitted["specular_roughness"], rel=1e-5
    )
    assert shader.getInputValue("metalness") == pytest.approx(fitted["metalness"], rel=1e-5)
    assert [m.getName() for m in doc.getMaterialNodes()] == ["M_brdfedit"]
