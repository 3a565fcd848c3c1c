"""``brdfedit export IN --to mitsuba --table``: a Mitsuba 3 scene that renders the table.

Checked by the consumer: Mitsuba loads the scene (after ``import brdfedit.mitsuba``)
and its render of the sphere under the scene's directional light agrees with the
numpy reference of the table (:func:`render_reference.render_sphere_reference`,
median relative error over lit pixels ≤ 2 %). Also :func:`export_files.write_export`
directly (what the editor's Export menu calls), and the one-line errors.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import export_files, merl
from brdfedit.errors import InputError
from cli_helpers import run_cli
from render_reference import ggx_table, render_sphere_reference

# The scene's light (direction towards it) and irradiance: export.mitsuba_scene_xml's.
SCENE_LIGHT = np.array([0.5, 0.5, 1.0])
MEDIAN_TOLERANCE = 0.02


@pytest.fixture(scope="module")
def table_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("in") / "ggx.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(ggx_table(0.15, (0.9, 0.6, 0.3), (0.1, 0.1, 0.1))))
    return path


def _render_small(scene_path: Path, size: int) -> Any:
    """The scene's own objects and light, seen by a small pixel-centre sensor."""
    mi = pytest.importorskip("mitsuba", reason="Mitsuba 3 is not installed (the 'export' extra)")
    import brdfedit.mitsuba  # registers the merl plugin

    scene = mi.load_file(str(scene_path))
    sensor = mi.load_dict(brdfedit.mitsuba.pixel_centre_sensor(size))
    return scene, np.array(mi.render(scene, sensor=sensor), dtype=np.float64)


def test_cli_table_scene_renders_the_table_in_mitsuba(table_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "scene.xml"
    proc = run_cli(
        "export", str(table_file), "--to", "mitsuba", "--table", "-o", str(out), "--json"
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    beside = tmp_path / "scene.binary"
    assert report["table"] == str(beside)
    assert beside.read_bytes() == table_file.read_bytes()  # the table, bit for bit
    root = ET.parse(out).getroot()
    bsdf = root.find("bsdf")
    assert bsdf is not None and bsdf.get("type") == "merl"
    params = {child.get("name"): child.get("value") for child in bsdf}
    assert params["filename"] == "scene.binary"  # beside the scene, relative
    # The sampling lobe is the Mitsuba fit's (its plugin's own model fitted to the table).
    assert report["fit"]["target"] == "mitsuba"
    assert params["distribution"] == report["fit"]["distribution"] == "ggx"
    assert float(params["alpha"]) == pytest.approx(report["fit"]["params"]["alpha"], rel=1e-5)
    scene, img = _render_small(out, 48)
    assert type(scene.shapes()[0].bsdf()).__name__ == "MerlBSDF"
    ref, inside, radius = render_sphere_reference(merl.read(table_file).rgb, 48, SCENE_LIGHT)
    lit = inside & (radius < 0.97) & (ref.mean(axis=-1) > 1e-4)
    rel = np.abs(img[lit] - ref[lit]) / np.maximum(ref[lit], 1e-6)
    assert np.median(rel) <= MEDIAN_TOLERANCE


def test_cli_table_errors_are_one_line_and_write_nothing(table_file: Path, tmp_path: Path) -> None:
    gltf = run_cli(
        "export", str(table_file), "--to", "gltf", "--table", "-o", str(tmp_path / "a.glb")
    )
    assert gltf.returncode == 2 and "--table" in gltf.stderr
    assert len(gltf.stderr.strip().splitlines()) == 1 and "Traceback" not in gltf.stderr
    # The table's place is taken: refused without --force, and the scene is not written.
    (tmp_path / "taken.binary").write_bytes(b"keep")
    taken = run_cli(
        "export", str(table_file), "--to", "mitsuba", "--table", "-o", str(tmp_path / "taken.xml")
    )
    assert taken.returncode == 2 and "taken.binary: file exists" in taken.stderr
    assert not (tmp_path / "taken.xml").exists()
    assert (tmp_path / "taken.binary").read_bytes() == b"keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.binary"]


def test_exporting_beside_the_input_references_it(table_file: Path) -> None:
    before = table_file.stat().st_mtime_ns
    out = table_file.with_suffix(".xml")
    written = export_files.write_export(
        merl.read(table_file), out, "mitsuba", with_table=True, table_file=table_file
    )
    assert written.paths == (out,)
    assert table_file.stat().st_mtime_ns == before
    bsdf = ET.parse(out).getroot().find("bsdf")
    assert bsdf is not None and bsdf.find("string").get("value") == table_file.name
    out.unlink()


def test_write_export_checks_format_and_suffix(table_file: Path, tmp_path: Path) -> None:
    table = merl.read(table_file)
    with pytest.raises(InputError, match=r"a gltf export writes \.glb or \.gltf files"):
        export_files.write_export(table, tmp_path / "a.xml", "gltf")
    with pytest.raises(InputError, match="only Mitsuba scenes"):
        export_files.write_export(table, tmp_path / "a.mtlx", "mtlx", with_table=True)
    with pytest.raises(InputError, match="format must be one of"):
        export_files.write_export(table, tmp_path / "a.obj", "obj")
    assert list(tmp_path.iterdir()) == []


def test_write_export_of_given_parameters(table_file: Path, tmp_path: Path) -> None:
    # The written file is read back with MaterialX and judged against the fit it holds
    # (not against the exporter's own text), and that fit against the given parameters'
    # table: grey diffuse ρd = 0.2 and specular ks·F0 = 0.5·0.9 = 0.45, α = 0.3.
    mx = pytest.importorskip("MaterialX", reason="MaterialX is not installed (the 'export' extra)")
    from brdfedit.fit import FitResult

    params = FitResult("beckmann", np.full(3, 0.2), np.full(3, 0.5), 0.3, 0.9, source="edited")
    out = tmp_path / "edited.mtlx"
    written = export_files.write_export(merl.read(table_file), out, "mtlx", result=params)
    # The export is MaterialX's own model fitted to the given parameters' table, not to
    # the material's: its diffuse is the parameters' 0.2, not the table's 0.9/0.6/0.3.
    assert written.fit.target == "mtlx" and written.paths == (out,)
    assert written.fit.source == "edited"
    from brdfedit import fit

    geo = fit.EntrySample.from_index(fit.sample_entries(2000))
    assert geo.index is not None
    given = params.table().rgb.reshape(3, -1)[:, geo.index]
    material = merl.read(table_file).rgb.reshape(3, -1)[:, geo.index]
    values = written.fit.values(geo)
    to_given = fit.loss_terms(values, given, geo.weights)[1]
    to_material = fit.loss_terms(values, material, geo.weights)[1]
    assert to_given < 0.5 * to_material, (to_given, to_material)
    # The file, parsed by MaterialX itself, validates against its standard libraries and
    # holds the fitted parameters (not the writer's text compared with itself).
    doc = mx.createDocument()
    mx.readFromXmlFile(doc, str(out))
    libraries = mx.createDocument()
    assert mx.loadLibraries(
        mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), libraries
    )
    checked = doc.copy()
    checked.importLibrary(libraries)
    valid, why = checked.validate()
    assert valid, why
    (material,) = doc.getMaterialNodes()
    (shader,) = mx.getShaderNodes(material)
    assert shader.getCategory() == "standard_surface"

    def value(name: str) -> Any:
        read = shader.getInputValue(name)
        return np.array(read.asTuple()) if hasattr(read, "asTuple") else float(read)

    fitted = written.fit.params
    # MaterialX writes values with six significant digits.
    np.testing.assert_allclose(value("base_color"), np.clip(fitted["base_color"], 0, 1), 1e-5)
    for name in ("metalness", "specular_roughness", "specular_IOR"):
        assert value(name) == pytest.approx(float(fitted[name]), rel=1e-5, abs=1e-6), name
    assert value("base") == 1.0 and value("specular") == 1.0
    np.testing.assert_allclose(value("specular_color"), 1.0)
