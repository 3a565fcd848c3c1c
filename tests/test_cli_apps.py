"""Tests of the application commands: compare, similar, sweep, interpolate, analysis.

Successful runs go through :func:`brdfedit.cli.main` in process (the space stays
loaded); one error per command runs as a real subprocess, to see what a user sees.
Renders are tiny (32×32, 2 samples per pixel). Independent expectations: the files and
pictures written are read back here; JSON numbers are checked against formulas.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from brdfedit import cli, merl, nbrdf
from cli_helpers import run_cli

FABRIC, METAL = "blue-fabric", "chrome"
TINY = ("--size", "32", "--spp", "2", "--quiet")
#: Title column and label height of a strip (brdfedit.commands._apps).
TITLE_W, LABEL_H = 150, 30


def main_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    capsys.readouterr()
    assert cli.main([*args, "--json"]) == 0
    captured = capsys.readouterr()
    data: dict[str, Any] = json.loads(captured.out)
    return data


def assert_one_line_error(capsys: pytest.CaptureFixture[str], args: list[str], needle: str) -> None:
    capsys.readouterr()
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and needle in err, err


def assert_subprocess_error(args: list[str], needle: str) -> None:
    proc = run_cli(*args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert needle in proc.stderr and proc.stdout == ""


@pytest.fixture(scope="module")
def fabric_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("materials")
    path = folder / "fabric.binary"
    merl.write(path, nbrdf.preset(FABRIC))
    merl.write(folder / "metal.binary", nbrdf.preset(METAL))
    (folder / "broken.binary").write_bytes(b"\x00" * 100)
    return path


# ---------------------------------------------------------------------------- compare


def test_compare_self_symmetry_and_file_vs_preset(
    capsys: pytest.CaptureFixture[str], fabric_file: Path
) -> None:
    same = main_json(capsys, "compare", str(fabric_file), FABRIC)
    assert same["attribute_space_distance"] == 0.0 and same["rmse"] == 0.0
    assert same["delta_e2000"] == pytest.approx(0.0, abs=1e-12)
    ab = main_json(capsys, "compare", FABRIC, METAL)
    ba = main_json(capsys, "compare", METAL, FABRIC)
    assert ab["attribute_distance"] == ba["attribute_distance"]
    assert ab["cube_root"] == pytest.approx(ba["cube_root"], rel=1e-12)
    dist = np.array(list(ab["attribute_distance"].values()))
    assert ab["attribute_space_distance"] == pytest.approx(float(np.linalg.norm(dist)))
    for key, value in ab["attribute_distance"].items():
        assert value == pytest.approx(abs(ab["attributes_a"][key] - ab["attributes_b"][key]))
    assert np.mean(ab["per_channel"]["rmse"]) == pytest.approx(ab["rmse"])
    capsys.readouterr()
    assert cli.main(["compare", FABRIC, METAL]) == 0
    text = capsys.readouterr().out
    assert "cube-root metric" in text and "ΔE2000" in text and "glossy" in text


def test_compare_text_table_shows_whole_names(
    capsys: pytest.CaptureFixture[str], fabric_file: Path, tmp_path: Path
) -> None:
    long_file = tmp_path / "a-rather-long-material-name.binary"  # not in the shared folder
    long_file.write_bytes(fabric_file.read_bytes())
    data = main_json(capsys, "compare", str(long_file), METAL)
    capsys.readouterr()
    assert cli.main(["compare", str(long_file), METAL]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[0].split()
    assert header[:3] == ["attribute", "a-rather-long-material-name", METAL], lines[0]
    # Each value ends where its column's name ends (right-aligned under it).
    a_end = lines[0].index("a-rather-long-material-name") + len("a-rather-long-material-name")
    b_end = lines[0].index(f" {METAL} ") + 1 + len(METAL)
    for key, line in zip(data["attribute_distance"], lines[1:15], strict=True):
        name, a, b, _ = line.split()
        assert name == key and float(a) == pytest.approx(data["attributes_a"][key], abs=5e-4)
        assert float(b) == pytest.approx(data["attributes_b"][key], abs=5e-4)
        assert line[:a_end].endswith(a) and line[:b_end].endswith(b)
    # Short names keep the narrowest columns; a name of 11 characters is not cut.
    capsys.readouterr()
    assert cli.main(["compare", FABRIC, METAL]) == 0
    assert capsys.readouterr().out.splitlines()[0].split()[1] == FABRIC


def test_compare_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.binary"
    bad.write_bytes(b"short")
    assert_one_line_error(capsys, ["compare", str(bad), FABRIC], "bad.binary")
    assert_one_line_error(capsys, ["compare", FABRIC, "no-such-preset"], "no-such-preset")
    assert_subprocess_error(["compare", str(tmp_path / "missing.binary"), FABRIC], "missing.binary")


# ---------------------------------------------------------------------------- similar


def test_similar_presets_and_folder(capsys: pytest.CaptureFixture[str], fabric_file: Path) -> None:
    data = main_json(capsys, "similar", FABRIC, "--top", "4", "--include-self")
    names = [r["name"] for r in data["results"]]
    assert names[0] == FABRIC and data["results"][0]["distance"] == 0.0 and len(names) == 4
    assert all("fabric" in n or "felt" in n for n in names[:3])
    dists = [r["distance"] for r in data["results"]]
    assert dists == sorted(dists)
    # Without --include-self, A itself is left out (issue 19: it ranked first at 0).
    plain = main_json(capsys, "similar", FABRIC, "--top", "3")
    assert [r["name"] for r in plain["results"]] == names[1:]
    by = main_json(capsys, "similar", METAL, "--by", "glossy,refstrng", "--top", "3")
    assert by["by"] == ["glossy", "refstrng"] and METAL not in [r["name"] for r in by["results"]]
    folder = main_json(capsys, "similar", str(fabric_file), "--in", str(fabric_file.parent))
    assert [r["name"] for r in folder["results"]] == ["metal"]
    folder = main_json(
        capsys, "similar", str(fabric_file), "--in", str(fabric_file.parent), "--include-self"
    )
    assert [r["name"] for r in folder["results"]] == ["fabric", "metal"]
    assert folder["results"][0]["distance"] == 0.0
    assert list(folder["skipped"]) == ["broken.binary"]


def test_similar_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert_one_line_error(capsys, ["similar", FABRIC, "--by", "glossy,shiny"], "shiny")
    assert_one_line_error(capsys, ["similar", FABRIC, "--top", "0"], "--top")
    assert_one_line_error(capsys, ["similar", FABRIC, "--in", str(tmp_path)], "no readable")
    assert_subprocess_error(["similar", FABRIC, "--in", str(tmp_path / "nowhere")], "nowhere")


# ------------------------------------------------------------------------------ sweep


@pytest.mark.gl
def test_sweep_strip_and_saved_steps(
    gl_ctx: Any, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "strip.png"
    save = tmp_path / "steps"
    save.mkdir()
    args = ["sweep", FABRIC, "--attr", "metallic", "--to", "0.8", "--steps", "3", "-o", str(out)]
    data = main_json(capsys, *args, "--save-dir", str(save), *TINY)
    values = [s["achieved"] for s in data["steps"]]
    start = values[0]
    expected = start + (0.8 - start) * np.arange(4) / 3
    if data["hull_stop"] is None:
        assert np.max(np.abs(np.array(values) - expected)) <= 0.01
    else:
        assert data["hull_stop"] >= 1 and not data["steps"][data["hull_stop"]]["reached"]
    assert np.all(np.diff(values[: data["hull_stop"]]) > 0)
    with Image.open(out) as im:
        assert im.size == (TITLE_W + 4 * 32, 32 + LABEL_H)
        strip = np.asarray(im.convert("RGB")).astype(int)
    # Frames differ: the material changes along the strip.
    first = strip[:32, TITLE_W : TITLE_W + 32]
    last = strip[:32, TITLE_W + 96 : TITLE_W + 128]
    assert np.abs(first - last).mean() > 1.0
    saved = sorted(save.iterdir())
    assert [p.name for p in saved] == [f"blue-fabric-metallic-{k:02d}.binary" for k in range(4)]
    # Step 0 is the material itself, bit for bit; the last has the swept attribute.
    assert np.array_equal(merl.read(saved[0]).stored, nbrdf.preset(FABRIC).stored)
    last_info = main_json(capsys, "info", str(saved[-1]))
    # A saved step is reported as its file reads (issue 19).
    assert last_info["attributes"]["metallic"] == pytest.approx(values[-1], abs=1e-6)
    # Existing outputs are not overwritten without --force.
    before = out.stat().st_mtime_ns
    assert_one_line_error(capsys, [*args, *TINY], "exists")
    other = [*args[:-1], str(tmp_path / "other.png")]
    assert_one_line_error(capsys, [*other, "--save-dir", str(save), *TINY], "metallic-00")
    assert not (tmp_path / "other.png").exists()
    # Without --save-dir only the strip is written.
    plain = main_json(capsys, *other, *TINY)
    assert plain["saved"] == [] and (tmp_path / "other.png").is_file()
    # (Those are the steps' own values; the saved files read back within a little.)
    assert [s["achieved"] for s in plain["steps"]] == pytest.approx(values, abs=0.01)
    assert out.stat().st_mtime_ns == before


def test_sweep_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = str(tmp_path / "s.png")
    base = ["sweep", FABRIC, "-o", out, *TINY]
    assert_one_line_error(capsys, [*base, "--attr", "shiny", "--to", "0.5"], "shiny")
    assert_one_line_error(capsys, [*base, "--attr", "glossy", "--to", "1.5"], "--to")
    assert_one_line_error(
        capsys, [*base, "--attr", "glossy", "--to", "0.5", "--steps", "0"], "steps"
    )
    (tmp_path / "x").write_text("a file")  # a missing --save-dir is made; a file is not
    assert_one_line_error(
        capsys,
        [*base, "--attr", "glossy", "--to", "0.5", "--save-dir", str(tmp_path / "x")],
        "x: is a file, not a folder",
    )
    # Checked with the other arguments: a bad one leaves no new folder behind.
    new_dir = tmp_path / "new" / "steps"
    assert_one_line_error(
        capsys, [*base, "--attr", "shiny", "--to", "0.5", "--save-dir", str(new_dir)], "shiny"
    )
    bad_out = ["sweep", FABRIC, "--attr", "glossy", "--to", "0.5", "-o", str(tmp_path / "s.txt")]
    assert_subprocess_error(bad_out, "s.txt")
    assert [p.name for p in tmp_path.iterdir()] == ["x"]


@pytest.mark.gl
def test_sweep_creates_a_missing_save_dir(
    gl_ctx: Any, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    save = tmp_path / "new" / "steps"  # neither folder exists
    args = ["sweep", FABRIC, "--attr", "glossy", "--to", "0.5", "--steps", "1"]
    out = tmp_path / "strip.png"
    data = main_json(capsys, *args, "-o", str(out), "--save-dir", str(save), *TINY)
    names = [f"blue-fabric-glossy-{k:02d}.binary" for k in range(2)]
    assert sorted(p.name for p in save.iterdir()) == names
    assert data["saved"] == [str(save / n) for n in names] and out.is_file()
    assert np.array_equal(merl.read(save / names[0]).stored, nbrdf.preset(FABRIC).stored)
    # Once made, the folder holds outputs like any other: not overwritten without --force.
    again = [*args, "-o", str(tmp_path / "other.png"), "--save-dir", str(save), *TINY]
    assert_one_line_error(capsys, again, "glossy-00.binary: file exists")


@pytest.mark.gl
def test_sweep_gamut_option_decides_where_an_outside_material_moves(
    gl_ctx: Any, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # A material from outside the MERL gamut (made here, never stored): "--gamut own"
    # sweeps it in its own edit hull, staying outside and near it; "--gamut merl" moves
    # every step into the MERL hull. Judged against the hull's half-spaces A·x <= b.
    from brdfedit import hull, synthetic
    from brdfedit.material import Material

    source = tmp_path / "silver.binary"
    merl.write(source, synthetic.outside_material("ggx-rough-silver"))
    opened = Material.open(str(source))
    x0 = np.asarray(opened.x, dtype=np.float64)
    merl_hull = hull.load_hull()
    assert np.max(merl_hull.A @ x0 - merl_hull.b) > 0.01  # the file lies outside
    goal = min(1.0, opened.attributes()["fabric"] + 0.4)
    base = ["sweep", str(source), "--attr", "fabric", "--to", f"{goal:.3f}", "--steps", "1"]
    runs = {
        gamut: main_json(
            capsys, *base, "-o", str(tmp_path / f"{gamut}.png"), "--gamut", gamut, *TINY
        )
        for gamut in ("own", "merl")
    }
    assert {g: r["gamut"] for g, r in runs.items()} == {"own": "own", "merl": "merl"}
    for gamut, run in runs.items():
        np.testing.assert_allclose(run["steps"][0]["x"], x0, atol=1e-9, err_msg=gamut)
    own = [np.asarray(s["x"]) for s in runs["own"]["steps"][1:]]
    clamped = [np.asarray(s["x"]) for s in runs["merl"]["steps"][1:]]
    # merl: every step inside the MERL hull (the solver's tolerance).
    assert max(float(np.max(merl_hull.A @ x - merl_hull.b)) for x in clamped) <= 1e-6
    # own: the first step moves locally and is still outside the MERL hull.
    assert float(np.max(merl_hull.A @ own[0] - merl_hull.b)) > 1e-3
    assert np.linalg.norm(own[0] - x0) < np.linalg.norm(clamped[0] - x0)


# ------------------------------------------------------------------------ interpolate


@pytest.mark.gl
def test_interpolate_rows_and_uniformity(
    gl_ctx: Any, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "rows.jpg"
    data = main_json(
        capsys, "interpolate", FABRIC, METAL, "--steps", "3", "-o", str(out), "--pc-row", *TINY
    )
    assert set(data["uniformity_cv"]) == {"linear", "perceptual", "pc_linear"}
    for row in ("linear", "perceptual", "pc_linear"):
        steps = np.array(data["delta_e2000_steps"][row])
        assert steps.shape == (3,) and np.all(steps > 0)
        assert data["uniformity_cv"][row] == pytest.approx(steps.std() / steps.mean())
        # ꟻLIP beside CIE 2000 (issue 19 part 6): one mean per step, in (0, 1].
        flips = np.array(data["flip_steps"][row])
        assert flips.shape == (3,) and np.all((flips > 0) & (flips <= 1))
        assert data["uniformity_cv_flip"][row] == pytest.approx(flips.std() / flips.mean())
    for metric, cvs in (
        ("delta_e2000", data["uniformity_cv"]),
        ("flip", data["uniformity_cv_flip"]),
    ):
        assert data["more_even"][metric] == min(cvs, key=cvs.__getitem__)
    xa, xb = np.array(data["linear"][0]["x"]), np.array(data["linear"][-1]["x"])
    for k, step in enumerate(data["linear"]):
        assert np.allclose(step["x"], (1 - k / 3) * xa + k / 3 * xb, atol=1e-12)
    assert np.allclose(data["perceptual"][-1]["x"], xb)
    with Image.open(out) as im:
        assert im.format == "JPEG" and im.size == (TITLE_W + 4 * 32, 3 * (32 + LABEL_H))
    capsys.readouterr()
    assert cli.main(["interpolate", FABRIC, METAL, "--steps", "3", "-o", str(out), *TINY]) == 2
    assert "exists" in capsys.readouterr().err


def test_interpolate_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "r.png"
    assert_one_line_error(
        capsys, ["interpolate", FABRIC, METAL, "--steps", "1", "-o", str(out)], "steps"
    )
    assert_subprocess_error(["interpolate", FABRIC, "nope", "-o", str(out), *TINY], "nope")
    assert not out.exists()


# --------------------------------------------------------------------------- analysis


def test_analysis_json_and_plots(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    data = main_json(
        capsys, "analysis", "--cluster", "metallic", "--resolution", "5", "--plots", str(tmp_path)
    )
    assert data["fig8"]["mos"]["n"] == 346 and data["fig8"]["functionals"]["n"] == 400
    for key in ("mos", "functionals"):
        r = np.array(data["fig8"][key]["pearson"])
        assert np.allclose(r, r.T) and np.allclose(np.diag(r), 1.0)
        assert "population" in data["fig8"][key]
    assert "population" in data["fig7"] and "population" in data["fig9"]
    assert list(data["fig7"]["clusters"]) == ["metallic"]
    assert np.array(data["fig9"]["values"]["metallic"]["low"]).shape == (5, 5)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(
        [
            "fig7-metallic.png",
            "fig8-correlation-functionals.png",
            "fig8-correlation-mos.png",
            "fig9-slices.png",
        ]
    )
    for p in tmp_path.iterdir():
        with Image.open(p) as im:
            assert im.format == "PNG"
    assert_one_line_error(capsys, ["analysis", "--plots", str(tmp_path)], "exists")
    capsys.readouterr()
    assert cli.main(["analysis", "--cluster", "acrylic", "--resolution", "3"]) == 0
    assert "Fig. 8 (mos, n = 346)" in capsys.readouterr().out


def test_analysis_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert_one_line_error(capsys, ["analysis", "--cluster", "wood"], "wood")
    assert_one_line_error(capsys, ["analysis", "--attrs", "shiny"], "shiny")
    # A missing --plots folder is created; one that is a file is refused.
    (tmp_path / "plots.png").write_bytes(b"not a folder")
    assert_subprocess_error(["analysis", "--plots", str(tmp_path / "plots.png")], "not a folder")
    assert_one_line_error(
        capsys, ["analysis", "--plots", str(tmp_path / "plots.png")], "is a file, not a folder"
    )
    assert [p.name for p in tmp_path.iterdir()] == ["plots.png"]


def test_help_of_every_new_command() -> None:
    for command in ("compare", "similar", "sweep", "interpolate", "analysis"):
        proc = run_cli(command, "--help")
        assert proc.returncode == 0 and "usage: brdfedit " + command in proc.stdout
