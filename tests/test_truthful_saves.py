"""Issue 19, parts 3–5: what a saving command reports is what re-opening its file reads.

The independent check is a fresh open of the bytes on disk (``brdfedit info --json``, or
:meth:`Material.open` of the path): its coordinates and attributes must equal the
command's report to 1e-6, on presets, on generated out-of-gamut materials
(:mod:`brdfedit.synthetic`) and on degenerate files (all zeros, all tiny). ``gamut`` must
return a material inside the MERL gamut for every generated one, keeping one and two
attributes; the chroma control must take every scale down to 0 and refuse with the true
maximum.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import cli, merl, synthetic
from brdfedit.errors import InputError
from brdfedit.functionals import ATTRIBUTES
from brdfedit.gamut import KEEP_TOL, OUTSIDE_TOL
from brdfedit.material import CARRY_TOL, Material
from brdfedit.space import load_space

#: The issue's bound between a report and the re-opened file.
EXACT = 1e-6


def run_main(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main(list(args))
    return status, out.getvalue(), err.getvalue()


def main_json(*args: str) -> dict[str, Any]:
    status, out, err = run_main(*args, "--json")
    assert status == 0, err
    data: dict[str, Any] = json.loads(out)
    return data


def info(path: Path) -> dict[str, Any]:
    return main_json("info", str(path))


def assert_same(report: dict[str, Any], saved: dict[str, Any]) -> None:
    """Attributes and L of ``report`` equal those of ``saved`` (an info) to 1e-6."""
    for key in ATTRIBUTES:
        assert abs(report["attributes"][key] - saved["attributes"][key]) <= EXACT, key
    np.testing.assert_allclose(report["L"], saved["L"], rtol=0, atol=EXACT)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Inputs as files: a preset, two generated out-of-gamut materials, all-zero and
    all-tiny tables."""
    folder = tmp_path_factory.mktemp("inputs")
    tables = {
        "blue-fabric": None,
        "pushed-gray-plastic": synthetic.outside_material("pushed-gray-plastic"),
        "ggx-saturated-red-plastic": synthetic.outside_material("ggx-saturated-red-plastic"),
        "zeros": merl.MerlBRDF(stored=np.zeros((3, *merl.SHAPE))),
        "tiny": merl.MerlBRDF(stored=np.full((3, *merl.SHAPE), 1e-12)),
    }
    out: dict[str, Path] = {}
    for name, table in tables.items():
        path = folder / f"{name}.binary"
        if table is None:
            assert cli.main(["preset", name, "-o", str(path), "--quiet"]) == 0
        else:
            merl.write(path, table)
        out[name] = path
    return out


# ------------------------------------------------------------------------------ edit


@pytest.mark.parametrize(
    ("name", "args"),
    [
        # The cases: L[3] was reported 0.39 off, glossy 0.0032 off.
        ("blue-fabric", ["--set", "metallic=0"]),
        ("zeros", ["--set", "glossy=+0.05"]),
        ("tiny", ["--set", "rough=-0.05", "--hold", "glossy"]),
        ("pushed-gray-plastic", ["--set", "metallic=+0.05", "--chroma", "0.5"]),
        ("ggx-saturated-red-plastic", ["--set", "glossy=-0.05", "--ab", "3,-2"]),
        ("blue-fabric", ["--chroma", "0.001"]),
    ],
)
def test_edit_reports_what_the_saved_file_reads(
    files: dict[str, Path], tmp_path: Path, name: str, args: list[str]
) -> None:
    out = tmp_path / "out.binary"
    report = main_json("edit", str(files[name]), "-o", str(out), *args)
    saved = info(out)
    assert_same(report["after"], saved)
    assert report["after"]["gamut_distance"] == pytest.approx(saved["gamut_distance"], abs=EXACT)
    # "reached" is a statement about the file.
    for key, goal in report["targets"].items():
        assert report["reached"][key] == (abs(saved["attributes"][key] - goal) <= CARRY_TOL)


def test_zeros_edit_is_reached_in_the_file(files: dict[str, Path], tmp_path: Path) -> None:
    # The issue: "glossy -0.034 -> 0.016 (reached)", the file read 0.0132. The text
    # report now prints the file's value.
    out = tmp_path / "z.binary"
    status, stdout, stderr = run_main(
        "edit", str(files["zeros"]), "-o", str(out), "--set", "glossy=+0.05"
    )
    assert status == 0, stderr
    glossy = info(out)["attributes"]["glossy"]
    line = next(ln for ln in stdout.splitlines() if ln.startswith("glossy"))
    assert line.split("->")[1].split()[0] == f"{glossy:.3f}"


def test_an_edit_the_file_cannot_carry_names_the_nearest_value() -> None:
    # A target the solver reaches but whose table reads back off it is aimed again;
    # when no aim carries it, the refusal names the nearest value a file carried, and
    # the material is left as it was.
    material = Material.open("blue-fabric")
    before = material.lab
    with pytest.raises(InputError, match="nearest value it can carry") as caught:
        # An aim budget of nothing: a miss is refused at once (the rule, not the data).
        material.edit_carried({"glossy": 0.5}, what="--set glossy=0.5", tries=1, tol=1e-9)
    assert "--set glossy=0.5" in str(caught.value)
    np.testing.assert_array_equal(material.lab, before)
    assert material.history_index == 0 and len(material.history) == 1


# ----------------------------------------------------------------------------- sweep


@pytest.mark.parametrize("name", ["blue-fabric", "zeros"])
def test_sweep_reports_what_each_saved_step_reads(
    files: dict[str, Path], tmp_path: Path, name: str
) -> None:
    steps = tmp_path / "steps"
    report = main_json(
        "sweep",
        str(files[name]),
        "--attr",
        "glossy",
        "--to",
        "0.6",
        "--steps",
        "2",
        "-o",
        str(tmp_path / "s.png"),
        "--save-dir",
        str(steps),
        "--size",
        "24",
        "--spp",
        "1",
        "--quiet",
    )
    assert len(report["saved"]) == 3
    for step, path in zip(report["steps"], report["saved"], strict=True):
        saved = info(Path(path))
        for key in ATTRIBUTES:
            assert abs(step["attributes"][key] - saved["attributes"][key]) <= EXACT, key
        np.testing.assert_allclose([100.0 * v for v in step["x"]], saved["L"], rtol=0, atol=EXACT)
        assert step["achieved"] == pytest.approx(saved["attributes"]["glossy"], abs=EXACT)


# ----------------------------------------------------------------------------- gamut


@pytest.fixture(scope="module")
def generated() -> dict[str, Material]:
    space = load_space()
    out = {
        name: Material(source=table, name=name, space=space)
        for name, table in synthetic.iter_outside_materials()
    }
    out["zeros"] = Material(
        source=merl.MerlBRDF(stored=np.zeros((3, *merl.SHAPE))), name="zeros", space=space
    )
    return out


def _keeps(i: int) -> list[tuple[str, ...]]:
    """What to keep for the i-th material: one attribute on even i, two on odd i,
    varied over the attributes; the first two materials get the issue's own (``bright``,
    then ``glossy, bright``). Every material with one *and* two attributes is
    ``benchmarks/bench_gamut_readback.py`` (a few minutes)."""
    if i < 2:
        return [("bright",)] if i == 0 else [("glossy", "bright")]
    first = ATTRIBUTES[(3 * i) % len(ATTRIBUTES)]
    if i % 2 == 0:
        return [(first,)]
    return [(first, ATTRIBUTES[(3 * i + 5) % len(ATTRIBUTES)])]


def test_gamut_maps_every_generated_material_inside(
    generated: dict[str, Material], tmp_path: Path
) -> None:
    assert len(generated) >= len(synthetic.OUTSIDE_NAMES)
    for i, (name, source) in enumerate(generated.items()):
        assert source.outside_merl_gamut, name
        for keep in _keeps(i):
            material = Material(source=source.source, name=name, space=source.space)
            result = material.bring_into_gamut(keep)  # never refuses
            assert result.moved, (name, keep)
            path = tmp_path / "mapped.binary"
            material.save(path, overwrite=True)
            reopened = Material.open(path, space=source.space)
            # Inside, and the report is the file's.
            assert reopened.gamut_distance <= OUTSIDE_TOL, (name, keep)
            assert result.readback_distance == pytest.approx(reopened.gamut_distance, abs=EXACT)
            back = reopened.attributes()
            for key in ATTRIBUTES:
                assert abs(result.after[key] - back[key]) <= EXACT, (name, keep, key)
            np.testing.assert_allclose(100.0 * result.x, reopened.lab[:, 0], atol=EXACT)
            for key, kept in result.kept.items():
                assert kept == (abs(back[key] - result.before[key]) <= KEEP_TOL)
            # The history says what was kept and what was not.
            label = material.history[-1].label
            missed = [k for k, ok in result.kept.items() if not ok]
            assert ("not kept" in label) == bool(missed), label
            for key in missed:
                assert key in label.split("not kept")[1]
            path.unlink()


def test_cli_gamut_reports_the_file(files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "g.binary"
    report = main_json(
        "gamut", str(files["ggx-saturated-red-plastic"]), "-o", str(out), "--keep", "bright"
    )
    saved = info(out)
    assert_same({"attributes": report["after"], "L": report["L_after"]}, saved)
    assert not saved["outside_merl_gamut"]
    assert report["gamut_distance_after"] == pytest.approx(saved["gamut_distance"], abs=EXACT)


# ---------------------------------------------------------------------------- chroma


def test_every_chroma_scale_down_to_grey_works_and_moves_smoothly() -> None:
    # The issue: 0.001 was refused ("reaches x0.0105 at most") while 0 and 0.01 worked.
    material = Material.open("blue-fabric")
    source = material.lab
    scales = [0.5, 0.02, 0.005, 0.001, 0.0]
    factors = []
    for scale in scales:
        material.goto(0)
        factors.append(material.set_chroma(scale))
        t = material.lab[0, 1] / source[0, 1]
        assert 0.0 <= t <= 1.0
    # C* follows the scale where it can, and falls monotonically towards grey.
    for scale, factor in zip(scales, factors, strict=True):
        if scale >= 0.02:
            assert factor == pytest.approx(scale, rel=1e-6)
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(factors))
    assert factors[-1] < 0.02  # grey within the source residual's own colour


def test_chroma_refusal_names_the_maximum_found_by_search() -> None:
    # The issue: red-plastic --chroma 10 said "x6.07e+04 at most" (the last secant step).
    material = Material.open("red-plastic")
    with pytest.raises(InputError) as caught:
        material.set_chroma(10.0)
    figure = float(str(caught.value).rsplit("C* x", 1)[1].split()[0].rstrip(";)"))
    assert 1.0 < figure < 10.0
    assert len(material.history) == 1  # unchanged
    # A maximum: a little below it is carried, a little above it is refused.
    assert material.set_chroma(0.99 * figure) == pytest.approx(0.99 * figure, rel=1e-6)
    material.goto(0)
    with pytest.raises(InputError):
        material.set_chroma(1.05 * figure)


# ------------------------------------------------------------------------ the editor


def test_editor_save_message_is_the_read_back(tmp_path: Path) -> None:
    from brdfedit.gui import backend

    material = Material.open("blue-fabric")
    material.edit_carried({"metallic": 0.0})
    path = tmp_path / "e.binary"
    material.save(path)
    message = backend.saved_message(material, str(path))
    reopened = Material.open(path, space=material.space).attributes()
    shown = material.attributes()
    for key in ATTRIBUTES:
        differs = abs(reopened[key] - shown[key]) >= 5e-4
        assert (f"{backend.DISPLAY_NAMES[key]} {reopened[key]:.3f}" in message) == differs
