"""Perceptual functionals of analytic parameters (brdfedit.analytic) and their report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from brdfedit import analytic, fit, nbrdf
from brdfedit.functionals import ATTRIBUTES, fit_all
from brdfedit.space import load_space
from cli_helpers import run_cli

LUM = np.array([0.2126, 0.7152, 0.0722])
COLOURED = fit.FitResult("ggx", (0.3, 0.2, 0.1), (0.6, 0.4, 0.2), 0.05, 0.3, source="c")


def test_input_vector_formulas_and_round_trip() -> None:
    x = analytic.to_vector(COLOURED)
    assert x[0] == pytest.approx(LUM @ COLOURED.diffuse)
    assert x[1] == pytest.approx((math.log10(LUM @ COLOURED.specular) + 3) / 4)
    assert x[2] == pytest.approx((math.log10(0.05) + 3) / 3)
    assert x[3] == pytest.approx(0.3)
    assert x[4] == pytest.approx((0.6 - 0.2) / 0.6)
    back = analytic.from_vector(x, COLOURED)
    assert np.allclose(back.diffuse, COLOURED.diffuse)
    assert np.allclose(back.specular, COLOURED.specular)
    assert back.roughness == pytest.approx(COLOURED.roughness)
    assert back.f0 == pytest.approx(COLOURED.f0)


def test_from_vector_keeps_colours_and_moves_the_rest() -> None:
    x = analytic.to_vector(COLOURED)
    x[0] *= 0.5  # half the diffuse luminance
    x[2] -= 1 / 3  # α ten times smaller
    x[4] = 0.0  # a grey specular
    new = analytic.from_vector(x, COLOURED)
    assert np.allclose(new.diffuse, 0.5 * np.asarray(COLOURED.diffuse))
    assert new.roughness == pytest.approx(0.005)
    assert np.ptp(new.specular) == pytest.approx(0.0, abs=1e-12)
    assert LUM @ new.specular == pytest.approx(LUM @ COLOURED.specular)


def test_stimulus_names_map_to_batch_materials() -> None:
    assert analytic.stimulus_material("alum-bronze_5PCs.png") == ("alum-bronze", "preset")
    assert analytic.stimulus_material("017.png") == ("017", "synthesized")
    with pytest.raises(analytic.DatasetError):
        analytic.stimulus_material("readme.txt")


def test_batch_fits_a_reconstructed_stimulus_and_a_preset() -> None:
    preset, synth = sorted(
        analytic.fit_study_materials("ggx", ["001", "blue-fabric"]), key=lambda f: f.kind
    )
    # Published coordinates only: L with a = b = 0, an achromatic table, a grey fit.
    assert synth.kind == "synthesized" and synth.in_study
    assert np.ptp(synth.fit.diffuse) <= 1e-6 * max(synth.fit.diffuse.max(), 1e-9)
    assert np.ptp(synth.fit.specular) <= 1e-6 * synth.fit.specular.max()
    assert 0 < synth.eval_relative_error < 0.5
    # The preset's batch fit (2,500 entries) against `fit` on its full table (20,000).
    full = fit.fit(nbrdf.preset("blue-fabric"), "ggx", use_cache=False)
    assert preset.fit.roughness == pytest.approx(full.roughness, rel=0.05)
    assert preset.fit.f0 == pytest.approx(full.f0, abs=0.02)
    assert preset.eval_relative_error == pytest.approx(full.relative_error, rel=0.1)


def test_batch_reconstruction_is_the_space_reconstruction() -> None:
    # The batch's table of a synthesised stimulus is Space.reconstruct_entries of (L, 0, 0).
    space = load_space()
    from brdfedit import survey

    lab = np.zeros((5, 3))
    lab[:, 0] = survey.stimulus_inputs(["001.png"])[0] * 100.0
    table = space.reconstruct(lab)
    direct = fit.fit(table, "ggx", n_entries=analytic.BATCH_ENTRIES, use_cache=False)
    (batch,) = analytic.fit_study_materials("ggx", ["001"])
    assert batch.fit.roughness == pytest.approx(direct.roughness, rel=1e-6)
    assert np.allclose(batch.fit.diffuse, direct.diffuse, rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------- editing (synthetic data)


@pytest.fixture(scope="module")
def synthetic_editor() -> analytic.AnalyticEditor:
    # 80 random input vectors; "glossy" falls with log roughness and "bright" rises with
    # diffuse luminance (exactly linear, so the functionals learn them well); the other
    # attributes are smooth functions too.
    rng = np.random.default_rng(1)
    x = rng.uniform(0.05, 0.95, size=(80, 5))
    y = np.column_stack([0.5 + 0.3 * np.sin(3 * x[:, k % 5] + k) for k in range(len(ATTRIBUTES))])
    y[:, ATTRIBUTES.index("glossy")] = 1.0 - x[:, 2]
    y[:, ATTRIBUTES.index("bright")] = x[:, 0]
    networks = fit_all(x, y)
    return analytic.AnalyticEditor("ggx", points=x, functionals=networks)


def _inside_template() -> fit.FitResult:
    x = np.array([0.5, 0.5, 0.5, 0.5, 0.5])
    return analytic.from_vector(x, COLOURED)


def test_editor_reaches_a_target_inside_the_hull(synthetic_editor) -> None:
    start = _inside_template()
    before = synthetic_editor.attributes(start)
    goal = min(before["glossy"] + 0.2, 0.95)
    edit = synthetic_editor.edit(start, {"glossy": goal})
    assert edit.reached["glossy"] and edit.inside_hull and not edit.start_clamped
    assert abs(edit.attributes["glossy"] - goal) <= 0.01
    assert edit.params.roughness < start.roughness  # glossier = smoother here
    # Colours kept: the diffuse chromaticity and the specular's hue shape.
    chroma = lambda c: np.asarray(c) / (LUM @ np.asarray(c))  # noqa: E731
    assert np.allclose(chroma(edit.params.diffuse), chroma(start.diffuse), rtol=1e-6)


def test_editor_holds_an_attribute(synthetic_editor) -> None:
    start = _inside_template()
    before = synthetic_editor.attributes(start)
    edit = synthetic_editor.edit(
        start, {"glossy": min(before["glossy"] + 0.15, 0.95)}, hold=["bright"]
    )
    assert edit.reached["glossy"]
    assert abs(edit.attributes["bright"] - before["bright"]) <= 0.01


def test_editor_clamps_a_start_outside_the_hull_and_says_so(synthetic_editor) -> None:
    outside = analytic.from_vector(np.array([0.99, 0.99, 0.99, 0.99, 0.99]), COLOURED)
    edit = synthetic_editor.edit(outside, {"glossy": 0.5})
    assert edit.start_clamped and "outside the hull" in edit.message and edit.inside_hull
    with pytest.raises(analytic.InputError):
        synthetic_editor.edit(
            fit.FitResult("beckmann", (0.1, 0.1, 0.1), (1, 1, 1), 0.1, 0.5), {"glossy": 0.5}
        )


def test_normalisation_covers_the_hull_points(synthetic_editor) -> None:
    values = synthetic_editor.solver.values(synthetic_editor.hull.points)
    assert values.min() >= -1e-9 and values.max() <= 1 + 1e-9


def test_functional_slice_is_the_functional_on_a_grid(synthetic_editor) -> None:
    base = analytic.to_vector(_inside_template())
    nets = synthetic_editor.functionals
    ks, alpha, grid = analytic.functional_slice(nets, "glossy", base, n=9)
    assert grid.shape == (9, 9) and ks[0] == pytest.approx(1e-3) and alpha[-1] == 1.0
    i, j = 4, 6
    x = base.copy()
    x[1] = (math.log10(ks[j]) + 3) / 4
    x[2] = (math.log10(alpha[i]) + 3) / 3
    assert grid[i, j] == pytest.approx(nets.evaluate(x)[ATTRIBUTES.index("glossy")])
    assert np.all(np.diff(grid[:, j]) < 0)  # the learned glossy falls with roughness
    with pytest.raises(analytic.InputError):
        analytic.functional_slice(nets, "shiny", base)


# ---------------------------------------------------- the study's data (cached batch)


@pytest.mark.slow
def test_study_editor_and_report(tmp_path: Path) -> None:
    # Needs the cached batch (`brdfedit fit --all --model ggx`; about a minute of CPU).
    editor = analytic.editor("ggx")
    values = editor.solver.values(editor.hull.points)
    assert editor.hull.points.shape == (400, 5)
    assert values.min() >= -1e-9 and values.max() <= 1 + 1e-9
    fabric = next(f.fit for f in analytic.study_fits("ggx") if f.name == "blue-fabric")
    before = editor.attributes(fabric)
    goal = min(before["glossy"] + 0.2, 1.0)
    edit = editor.edit(fabric, {"glossy": goal})
    assert edit.inside_hull and edit.reached["glossy"]
    proc = run_cli("functionals", "report", "--model", "ggx", "--json", "--plots", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert set(report["cv"]["analytic_mse"]) == set(ATTRIBUTES)
    assert report["n_stimuli"] == 346
    assert all(0 < v < 0.1 for v in report["cv"]["analytic_mse"].values())
    for path in report["plots"]:
        assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_cli_fit_set_edits_the_parameters() -> None:
    # Needs the cached batch, as above.
    proc = run_cli("fit", "red-plastic", "--set", "glossy=+0.2", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    edit = data["edit"]
    assert edit["reached"]["glossy"] and edit["inside_hull"]
    assert edit["after"]["glossy"] == pytest.approx(edit["before"]["glossy"] + 0.2, abs=0.01)
    assert edit["params"]["roughness"] < data["roughness"]  # glossier is smoother


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--plots", "{tmp}"), "--plots needs --model"),
        (("--model", "ggx", "--plots", "{tmp}/f/sub"), "not a folder"),
        (("--model", "phong"), "invalid choice"),
    ],
)
def test_report_bad_input(tmp_path: Path, args: tuple[str, ...], needle: str) -> None:
    (tmp_path / "f").write_text("a file, not a folder")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = run_cli("functionals", "report", *argv)
    assert proc.returncode == 2 and needle in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
