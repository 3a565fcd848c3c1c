"""GUI tests of the fitted-model view and the File ▸ Export menu (:mod:`brdfedit.gui.fitted`).

They drive the real window with the ImGui Test Engine, like ``test_gui.py`` (whose
fixtures and helpers they reuse), and check the results against independent
computations made after the window closed: the fit of the very table the window
fitted, redone with :func:`brdfedit.fit.fit`, and the exported files read back by
their consumers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import merl
from brdfedit.gui import fitted
from brdfedit.gui.display import DisplayTable
from brdfedit.gui.state import ABMode, BSide, Prompt
from test_gui import _settled, _wait, gui, run_gui
from test_gui import user_dirs as user_dirs  # fixtures, re-exported for this module

FIT_TIMEOUT_S = 300.0  # a fit plus its tabulation, on a busy 2-core machine
#: Cells of the MERL grid the checks compare.
N_CHECKED = 500


def _planar(table: Any) -> Any:
    """The (3, 90, 90, 180) table the window published (a DisplayTable or an array)."""
    return table.planar() if isinstance(table, DisplayTable) else table


def _b_side(state: Any) -> BSide | None:
    """What the viewport has as its B picture."""
    return None if state.view.b_key is None else state.view.b_key[0]


def _show_the_fit(ctx: Any, state: Any) -> fitted.FitView:
    """Tick "Fitted model" and wait until the fit is the B side of the split."""
    fv = fitted.view(state)
    ctx.item_check("//Viewport/Fitted model")
    assert fv.enabled
    _wait(ctx, lambda: _b_side(state) is BSide.FIT, FIT_TIMEOUT_S, "the fit")
    return fv


def _cells(seed: int) -> tuple[Any, Any, Any]:
    """Random cells of the MERL grid with both directions above the surface: their flat
    indices and their directions (wi, wo)."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, merl.N_ENTRIES, N_CHECKED)
    th, td, pd = (g.reshape(-1)[idx] for g in merl.reference_grid())
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    above = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    return idx[above], wi[above], wo[above]


@gui
def test_fitted_model_toggle_shows_the_fit_in_the_split(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        fv = _show_the_fit(ctx, state)
        _wait(ctx, lambda: state.viewport.original is not None, 30.0, "the B picture")
        taken = state.worker.take_table(0)
        seen.update(
            ab_mode=state.view.ab_mode,
            key=fv.key,
            generation=state.snap.generation,
            table_seq=taken[0],
            fitted_rgb=np.array(_planar(taken[1])),
            fit_table=np.array(fv.table),
            relative_error=fv.result.relative_error,
            b_is_fit=state.viewport._original_rgb is fv.table,
            labels=fitted.labels(state),
        )
        # Another A/B mode stays chosen (the view no longer forces the split), and the
        # fit stays the B picture.
        state.view.ab_mode = ABMode.TOGGLE
        ctx.yield_(3)
        seen["chosen_mode"] = state.view.ab_mode
        seen["b_still_fit"] = state.viewport._original_rgb is fv.table
        ctx.item_uncheck("//Viewport/Fitted model")
        _wait(ctx, lambda: _b_side(state) is BSide.ORIGINAL, 10.0, "the original back")
        seen["b_is_original"] = state.viewport._original_rgb is state.worker.original[1]
        seen["labels_off"] = fitted.labels(state)

    run_gui(body)
    assert seen["ab_mode"] is ABMode.SPLIT  # the toggle shows the split
    assert seen["chosen_mode"] is ABMode.TOGGLE and seen["b_still_fit"]
    assert seen["key"] == (seen["generation"], seen["table_seq"], "ggx")
    assert seen["b_is_fit"] and seen["b_is_original"]
    left, right = seen["labels"]
    assert right == "table"
    assert left == f"GGX fit: error {100 * seen['relative_error']:.1f} %"
    assert seen["labels_off"] == ("original", "edited")
    # The same fit, redone here on the table the window showed.
    from brdfedit import fit

    table = merl.MerlBRDF.from_rgb(seen["fitted_rgb"].astype(np.float64))
    again = fit.fit(table, "ggx", use_cache=False)
    assert again.relative_error == pytest.approx(seen["relative_error"], rel=1e-6)
    idx, wi, wo = _cells(0)
    shown = seen["fit_table"].reshape(3, -1)[:, idx].T
    np.testing.assert_allclose(shown, again.evaluate_dirs(wi, wo), rtol=1e-5, atol=1e-7)


def _shown(state: Any) -> bool:
    """The worker is idle and the window has taken its newest snapshot (so the status
    bar shows what the last job said). The file existing is not enough: the job writes
    it before its snapshot is published and taken."""
    worker = state.worker
    return _settled(state) and state.snap is worker.latest() and not worker.busy


@gui
def test_export_menu_writes_gltf_and_a_table_scene(
    x_display: str, user_dirs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("BRDFEDIT_NO_NATIVE_DIALOGS", "1")
    gltf_out = user_dirs / "sphere.gltf"
    scene_out = user_dirs / "scene.xml"
    seen: dict[str, Any] = {}

    def export(ctx: Any, state: Any, label: str, path: Path) -> None:
        ctx.set_ref("")
        ctx.menu_click(f"//##MainMenuBar/File/Export/{label}")
        _wait(ctx, lambda: state.dialogs.dialog is not None, 5.0, "the export dialog")
        ctx.set_ref("//Export")
        ctx.item_input_value("##path", str(path))  # typed, then Enter: the dialog's OK
        ctx.set_ref("")

    def body(ctx: Any, state: Any) -> None:
        labels = {kind.key: kind.label for kind in fitted.EXPORT_KINDS}
        export(ctx, state, labels["gltf"], gltf_out)
        _wait(ctx, lambda: _shown(state) and gltf_out.exists(), 300.0, "the glTF export")
        seen["gltf_message"] = state.status
        export(ctx, state, labels["mitsuba-table"], scene_out)
        _wait(ctx, lambda: _shown(state) and scene_out.exists(), 300.0, "the scene export")
        seen["scene_message"] = state.status
        seen["table"] = state.worker.material.to_merl().stored.copy()
        # Exporting onto an existing file asks first; cancelling leaves it alone.
        seen["mtime"] = gltf_out.stat().st_mtime_ns
        export(ctx, state, labels["gltf"], gltf_out)
        dialogs = state.dialogs
        _wait(ctx, lambda: dialogs.confirm_export is not None, 5.0, "the replace question")
        ctx.set_ref(f"//{Prompt.REPLACE_EXPORT.value}")
        ctx.item_click("Cancel")
        ctx.set_ref("")
        _wait(ctx, lambda: dialogs.confirm_export is None, 5.0, "the cancel")

    run_gui(body)
    assert seen["gltf_message"].startswith(f"exported {gltf_out}")
    assert gltf_out.stat().st_mtime_ns == seen["mtime"]
    import pygltflib

    gltf = pygltflib.GLTF2().load(str(gltf_out))
    assert len(gltf.materials) == 1 and gltf.materials[0].pbrMetallicRoughness is not None
    assert len(gltf.meshes) == 1
    # The scene and the table beside it: the editor's material, bit for bit.
    beside = user_dirs / "scene.binary"
    assert seen["scene_message"].startswith(f"exported {scene_out} and {beside}")
    assert np.array_equal(merl.read(beside).stored, seen["table"])
    import xml.etree.ElementTree as ET

    bsdf = ET.parse(scene_out).getroot().find("bsdf")
    assert bsdf is not None and bsdf.get("type") == "merl"


@gui
def test_analytic_sliders_edit_the_fit(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        fv = _show_the_fit(ctx, state)
        edits = fv.analytic
        ctx.window_focus("//Analytic model")
        # The editor's hull ranges are cached after the first build (which takes minutes).
        _wait(
            ctx,
            lambda: edits.editor is not None and edits.base_key == fv.key,
            1800.0,
            "the analytic editor",
        )
        before = dict(edits.attributes)
        target = min(1.0, before["glossy"] + 0.15)
        ctx.item_input_value("//Analytic model/Glossy##analytic", target)
        _wait(
            ctx,
            lambda: edits.table is not None and edits.pending is None and not edits.queued,
            FIT_TIMEOUT_S,
            "the analytic edit",
        )
        for _ in range(3):
            ctx.yield_()
        seen.update(
            fit=fv.result,
            target=target,
            before=before,
            after=dict(edits.attributes),
            params=edits.params,
            table=np.array(edits.table),
            b_is_edited=state.viewport._original_rgb is edits.table,
            label=fitted.labels(state)[0],
        )

    run_gui(body)
    assert seen["b_is_edited"] and "edited" in seen["label"]
    after, before = seen["after"], seen["before"]
    assert after["glossy"] > before["glossy"] + 0.05
    # The same edit, redone here from the same fit.
    from brdfedit import analytic

    # ImGui's sliders hold float32: the window solved for the float32 target.
    target = float(np.float32(seen["target"]))
    again = analytic.AnalyticEditor("ggx").edit(seen["fit"], {"glossy": target})
    assert again.params.roughness == pytest.approx(seen["params"].roughness, rel=1e-4)
    np.testing.assert_allclose(again.params.specular, seen["params"].specular, rtol=1e-4)
    np.testing.assert_allclose(again.params.diffuse, seen["params"].diffuse, rtol=1e-4)
    assert again.attributes["glossy"] == pytest.approx(after["glossy"], abs=1e-4)
    idx, wi, wo = _cells(1)
    shown = seen["table"].reshape(3, -1)[:, idx].T
    np.testing.assert_allclose(shown, seen["params"].evaluate_dirs(wi, wo), rtol=1e-5, atol=1e-7)
