"""The editor's analytic-model view and its exports.

- **Fitted model** (a checkbox beside the A/B mode): the A/B view's B side is the
  edited table's fit to Lambert + Cook–Torrance (:mod:`brdfedit.fit`, GGX or
  Beckmann), tabulated on the MERL grid, with the fit's error; turning it on shows the
  split. The fit runs on a background thread whenever the table changed and the
  previous fit is done; the UI thread only picks the result up (:func:`b_picture`
  gives it to the window, which decides the B side). Turning the view off brings the
  original back.
- **Analytic model** panel (paper §7, Fig. 14): the 14 attribute sliders on the fit's
  parameters (ρd, ks, α, F0), solved inside the hull of the study materials' fitted
  parameters by :class:`brdfedit.analytic.AnalyticEditor`; the B side then shows the
  edited analytic material. The editor loads in the background on first use.
- **File ▸ Export**: the current material as a Mitsuba 3 scene (fitted model, or the
  table itself through the ``merl`` plugin), a glTF 2.0 sphere or a MaterialX
  document (:mod:`brdfedit.export`). The export runs as a job on the material's
  worker; its message (or error) comes back in the status bar. An existing file is
  replaced only after the user says so. With an analytic edit on screen, the fitted
  exports write the edited parameters.
"""

from __future__ import annotations

import concurrent.futures
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import fileio
from ..errors import BrdfEditError
from ..export_files import table_path_for
from ..fit import MODELS as FIT_CORE_MODELS
from . import display
from .state import ABMode, DialogKind, FileDialog
from .worker import Job, MaterialWorker

if TYPE_CHECKING:
    from .state import AppState

__all__ = [
    "DEFAULT_FIT_MODEL",
    "EXPORT_KINDS",
    "FIT_MODELS",
    "AnalyticEdits",
    "ExportKind",
    "FitView",
    "analytic_panel",
    "b_picture",
    "draw_controls",
    "enable",
    "export_check",
    "export_menu",
    "export_to",
    "finish_export_path",
    "labels",
    "replace_export_prompt",
    "request_export",
    "update",
    "view",
]

log = logging.getLogger(__name__)

#: The model the fitted view starts with (the choice offers every ``fit.MODELS``).
DEFAULT_FIT_MODEL = "ggx"
#: Analytic models the view can fit: the core's, the default first.
FIT_MODELS: tuple[str, ...] = (
    DEFAULT_FIT_MODEL,
    *(m for m in FIT_CORE_MODELS if m != DEFAULT_FIT_MODEL),
)
#: Seconds the table must stay unchanged before a new fit starts (dragging refits less).
REFIT_AFTER_S = 0.5


@dataclass(frozen=True)
class ExportKind:
    """One entry of the Export menu.

    Attributes
    ----------
    key
        Dialog kind suffix and :func:`export_to` argument.
    label
        Menu text.
    target, table
        The export format (``mitsuba``, ``gltf``, ``mtlx``) and, for Mitsuba, whether
        the scene renders the table through the ``merl`` plugin.
    suffix
        File name extension added when the user gives none.
    """

    key: str
    label: str
    target: str
    table: bool
    suffix: str


EXPORT_KINDS: tuple[ExportKind, ...] = (
    ExportKind("mitsuba", "Mitsuba 3 scene (fitted model)…", "mitsuba", False, ".xml"),
    ExportKind(
        "mitsuba-table", "Mitsuba 3 scene (the table, merl plugin)…", "mitsuba", True, ".xml"
    ),
    ExportKind("gltf", "glTF 2.0 sphere (fitted model)…", "gltf", False, ".gltf"),
    ExportKind("mtlx", "MaterialX document (fitted model)…", "mtlx", False, ".mtlx"),
)
_KINDS = {kind.key: kind for kind in EXPORT_KINDS}


@dataclass
class AnalyticEdits:
    """The analytic editing of the fit (see the module docstring).

    Attributes
    ----------
    editor, editor_model
        The loaded :class:`brdfedit.analytic.AnalyticEditor` and its model.
    loading
        Its background load, while running.
    base_key
        :attr:`FitView.key` of the fit the edits started from.
    params, attributes
        The edited parameters and their 14 normalised attributes.
    table
        ``params`` tabulated (float32 (3, 90, 90, 180)), None while unedited.
    version
        Increases with each new ``table`` (so the viewport is fed once).
    pending, queued
        The running solve and the newest targets waiting for it.
    dragging, drag_value
        The slider being dragged and its value.
    """

    editor: Any = None
    editor_model: str = ""
    loading: concurrent.futures.Future[Any] | None = None
    error: str | None = None
    base_key: tuple[int, int, str] | None = None
    params: Any = None
    attributes: dict[str, float] = field(default_factory=dict)
    table: NDArray[np.float32] | None = None
    version: int = 0
    pending: concurrent.futures.Future[Any] | None = None
    queued: dict[str, float] | None = None
    dragging: str | None = None
    drag_value: float = 0.0
    message: str = ""


@dataclass
class FitView:
    """State of the fitted-model view (one per window).

    Attributes
    ----------
    enabled
        Whether the B side of the A/B view shows the fit.
    model
        ``"ggx"`` or ``"beckmann"``.
    key
        ``(generation, table_seq, model)`` of :attr:`table`.
    result, table
        The newest fit and its tabulation (float32 (3, 90, 90, 180), physical).
    pending, pending_key
        The running fit, if any, and what it fits.
    error, failed
        Why the last fit failed (shown instead of the error figure), and what it fitted.
    export_check, pending_check, pending_check_key, pending_rgb
        The Mitsuba export of the fitted table judged in image space (:func:`export_check`),
        the check running, the fit it belongs to and the table it checks.
    """

    enabled: bool = False
    model: str = FIT_MODELS[0]
    key: tuple[int, int, str] | None = None
    result: Any = None
    table: NDArray[np.float32] | None = None
    pending: concurrent.futures.Future[Any] | None = None
    pending_key: tuple[int, int, str] | None = None
    error: str | None = None
    failed: tuple[int, int, str] | None = None
    last_table_seq: int = 0
    table_changed_at: float = field(default_factory=time.perf_counter)
    analytic: AnalyticEdits = field(default_factory=AnalyticEdits)
    export_check: dict[str, Any] | None = None
    pending_check: concurrent.futures.Future[Any] | None = None
    pending_check_key: tuple[int, int, str] | None = None
    pending_rgb: Any = None


def _background(
    name: str, function: Callable[..., Any], *args: Any
) -> concurrent.futures.Future[Any]:
    """Run ``function(*args)`` on a daemon thread; its result comes back in a Future.

    Daemon threads, not an executor: quitting must not wait for a fit or for the first
    build of the analytic editor (minutes). Callers keep at most one job of each kind
    in flight, so no queue is needed.
    """
    future: concurrent.futures.Future[Any] = concurrent.futures.Future()

    def run() -> None:
        if not future.set_running_or_notify_cancel():
            return
        try:
            future.set_result(function(*args))
        except BaseException as exc:  # handed to the UI thread, which reports it
            future.set_exception(exc)

    threading.Thread(target=run, name=f"brdfedit-{name}", daemon=True).start()
    return future


def view(state: AppState) -> FitView:
    """The window's :class:`FitView` (made on first use)."""
    if state.view.fit_view is None:
        state.view.fit_view = FitView()
    assert isinstance(state.view.fit_view, FitView)
    return state.view.fit_view


# ---------------------------------------------------------------------- fitting


def _fit_table(rgb: NDArray[np.float32], model: str) -> tuple[Any, NDArray[np.float32]]:
    """Fit (background thread): the result and its float32 tabulation."""
    from .. import fit, merl

    table = merl.MerlBRDF.from_rgb(np.asarray(rgb, dtype=np.float64))
    # Edited states are transient: keep them out of the fit cache.
    result = fit.fit(table, model, use_cache=False, source="editor")
    return result, np.asarray(result.table().rgb, dtype=np.float32)


def export_check(table: Any, model: str) -> dict[str, Any] | None:
    """The Mitsuba export's fit of ``table`` judged in image space (ꟻLIP, energy ratio).

    ``table`` is a :class:`brdfedit.merl.MerlBRDF` or planar RGB (3, 90, 90, 180).
    None when Mitsuba or ꟻLIP is not installed (logged).
    """
    from .. import consumer_fit, merl

    if not isinstance(table, merl.MerlBRDF):
        table = merl.MerlBRDF.from_rgb(np.asarray(table, dtype=np.float64))
    try:
        from .. import mitsuba as bm

        fitted = consumer_fit.consumer_fit(table, "mitsuba", model, use_cache=False)
        check = bm.check_fit(table, fitted).to_dict()
    except ImportError as exc:
        log.info("no image-space check of the export: %s", exc)
        return None
    check["plugin"] = fitted.plugin
    check["at_bound"] = fitted.bound_note()
    return check


def enable(state: AppState) -> None:
    """Turn the fitted view on: fit at once, and show the A/B split (the user may then
    choose another A/B mode)."""
    fv = view(state)
    fv.enabled = True
    fv.table_changed_at = 0.0
    state.view.ab_mode = ABMode.SPLIT


def update(state: AppState) -> None:
    """Once per frame (UI thread): start fits and analytic solves, pick up results."""
    fv = view(state)
    worker = state.worker
    if worker is None or state.viewport is None or not state.ready or state.snap is None:
        return
    if fv.pending is not None and fv.pending.done():
        future, key = fv.pending, fv.pending_key
        fv.pending = fv.pending_key = None
        try:
            result, table = future.result()
        except BrdfEditError as exc:
            fv.error, fv.failed = str(exc), key
            state.say(f"fit failed: {exc}")
        except Exception as exc:  # a bug in the fit must not take the window down
            log.exception("fit of the edited table failed")
            fv.error, fv.failed = f"fit failed: {exc}", key
            state.say(fv.error)
        else:
            fv.result, fv.table, fv.key, fv.error = result, table, key, None
            state.say(f"fitted {result.model}: relative error {_percent(result)}")
            # Then the Mitsuba export of the same table, judged in image space (a few
            # seconds more: the fit is shown first).
            fv.export_check = None
            if fv.pending_rgb is not None and key is not None:
                fv.pending_check = _background("export check", export_check, fv.pending_rgb, key[2])
                fv.pending_check_key = key
    if fv.pending_check is not None and fv.pending_check.done():
        future_check, check_key = fv.pending_check, fv.pending_check_key
        fv.pending_check = fv.pending_check_key = None
        fv.pending_rgb = None
        try:
            found = future_check.result()
        except Exception:  # the check is extra information: a failure must not stop the view
            log.exception("image-space check of the export failed")
        else:
            if check_key == fv.key:
                fv.export_check = found
    if not fv.enabled:
        return
    taken = worker.take_table(0)
    if taken is None:
        return
    seq, rgb = taken
    now = time.perf_counter()
    if seq != fv.last_table_seq:
        fv.last_table_seq, fv.table_changed_at = seq, now
    want = (state.snap.generation, seq, fv.model)
    if (
        fv.key != want
        and fv.pending is None
        and now - fv.table_changed_at >= REFIT_AFTER_S
        and want != fv.failed  # a table whose fit failed is not retried
    ):
        fv.pending_key = want
        # A display table's buffers are reused for later edits: copy it out here, on
        # the UI thread, before the fit runs in the background.
        planar = rgb.planar() if isinstance(rgb, display.DisplayTable) else rgb
        fv.pending = _background("fit", _fit_table, planar, fv.model)
        fv.pending_rgb = planar
    _update_analytic(state, fv)


def _edit_shown(fv: FitView) -> bool:
    """Whether the view shows an analytic edit of its current fit (not the fit itself)."""
    edits = fv.analytic
    return (
        fv.enabled
        and edits.table is not None
        and edits.params is not None
        and edits.base_key == fv.key
    )


def b_picture(state: AppState) -> tuple[Any, NDArray[np.float32]] | None:
    """``(version, table)`` of the B picture the fitted view asks for: the analytic
    edit, else the fit, of the shown material; ``None`` while the view is off or has no
    fit of this material yet (the window then shows another B)."""
    fv = view(state)
    snap = state.snap
    if not fv.enabled or fv.table is None or fv.key is None or snap is None:
        return None
    if fv.key[0] != snap.generation:
        return None
    edits = fv.analytic
    if _edit_shown(fv) and edits.table is not None:
        return (fv.key, edits.version), edits.table
    return (fv.key, -1), fv.table


def _percent(result: Any) -> str:
    value = float(getattr(result, "relative_error", float("nan")))
    return "–" if not np.isfinite(value) else f"{100.0 * value:.1f} %"


def status_text(state: AppState) -> str:
    """What the view shows about the fit: model, error, and whether it is up to date."""
    fv = view(state)
    if fv.error is not None and fv.pending is None:
        return fv.error
    if fv.result is None:
        return f"fitting {fv.model}…"
    text = f"{fv.result.model.upper()} fit: error {_percent(fv.result)}"
    check = fv.export_check
    if check is not None:
        text += (
            f"; Mitsuba export ({check['plugin']}): ꟻLIP {check['flip']:.3f}, "
            f"energy x{check['energy_ratio']:.2f}"
        )
        if check.get("at_bound"):
            text += f" ({check['at_bound']})"
    current = state.snap is not None and fv.key == (
        state.snap.generation,
        fv.last_table_seq,
        fv.model,
    )
    return text if current else text + " (refitting…)"


def labels(state: AppState) -> tuple[str, str]:
    """Labels of the A/B view's two sides: B (the split's left) and the edited table."""
    fv = view(state)
    if _edit_shown(fv):
        return f"{fv.analytic.params.model.upper()} fit, edited (Analytic model panel)", "table"
    if fv.enabled:
        return status_text(state), "table"
    return state.apps.ab_label(), "edited"


def draw_controls(state: AppState) -> None:
    """The "Fitted model" checkbox and model choice (viewport panel, after A/B)."""
    from imgui_bundle import imgui

    fv = view(state)
    imgui.same_line()
    changed, enabled = imgui.checkbox("Fitted model", fv.enabled)
    imgui.set_item_tooltip(
        "A/B split: the fitted Lambert + Cook–Torrance model (left) against the table"
    )
    if changed and enabled:
        enable(state)
    elif changed:
        fv.enabled = False
    if fv.enabled:
        imgui.same_line()
        imgui.set_next_item_width(90.0)
        if imgui.begin_combo("##fitmodel", fv.model.upper()):
            for model in FIT_MODELS:
                if imgui.selectable(model.upper(), model == fv.model)[0] and model != fv.model:
                    fv.model = model
                    fv.table_changed_at = 0.0
            imgui.end_combo()
        imgui.same_line()
        imgui.text_disabled(status_text(state))


# ------------------------------------------------------------- analytic editing


def _load_editor(model: str) -> Any:
    """Build the analytic editor (background thread; slow only the first time: cached)."""
    from .. import analytic

    return analytic.AnalyticEditor(model)


def _solve(
    editor: Any, params: Any, targets: dict[str, float], hold: tuple[str, ...] = ()
) -> tuple[Any, Any]:
    """One analytic edit holding ``hold`` (the locks) and its tabulation (background thread)."""
    edit = editor.edit(params, targets, hold)
    return edit, np.asarray(edit.params.table().rgb, dtype=np.float32)


def _update_analytic(state: AppState, fv: FitView) -> None:
    """Pick up the editor and solves; start the next solve (UI thread, per frame)."""
    edits = fv.analytic
    if edits.loading is not None and edits.loading.done():
        future, edits.loading = edits.loading, None
        try:
            edits.editor = future.result()
            edits.error = None
        except Exception as exc:  # missing data or a bug: say so, keep the window
            log.exception("analytic editor failed to load")
            edits.error = f"analytic editor unavailable: {exc}"
            state.say(edits.error)
    if edits.pending is not None and edits.pending.done():
        future, edits.pending = edits.pending, None
        try:
            edit, table = future.result()
        except Exception as exc:
            log.exception("analytic edit failed")
            edits.message = f"analytic edit failed: {exc}"
            state.say(edits.message)
        else:
            if edits.base_key == fv.key:
                edits.params, edits.attributes = edit.params, dict(edit.attributes)
                edits.table, edits.message = table, edit.message
                edits.version += 1
    editor = edits.editor
    if editor is None or fv.result is None or editor.model != fv.result.model:
        return
    if edits.base_key != fv.key:
        # A new fit: the analytic edits start again from it.
        edits.base_key, edits.params, edits.table = fv.key, fv.result, None
        edits.attributes = editor.attributes(fv.result)
        edits.queued, edits.message = None, ""
    if edits.queued and edits.pending is None:
        targets, edits.queued = edits.queued, None
        edits.pending = _background(
            "analytic",
            _solve,
            editor,
            edits.params,
            targets,
            tuple(sorted(k for k in state.doc.locks if k not in targets)),
        )


def _ensure_editor(fv: FitView) -> None:
    edits = fv.analytic
    wanted = fv.model
    if edits.loading is None and (edits.editor is None or edits.editor.model != wanted):
        if edits.error is None or edits.editor_model != wanted:
            edits.editor_model = wanted
            edits.error = None
            edits.loading = _background("analytic-load", _load_editor, wanted)


def analytic_panel(state: AppState) -> None:
    """The 14 attribute sliders on the fitted model's parameters."""
    from imgui_bundle import imgui

    from . import backend

    fv = view(state)
    edits = fv.analytic
    if not fv.enabled:
        imgui.text_wrapped(
            "Edit the material's analytic fit (Lambert + Cook–Torrance) with the attributes."
        )
        if imgui.button("Show the fitted model"):
            enable(state)
        return
    _ensure_editor(fv)
    if edits.error is not None:
        imgui.text_wrapped(edits.error)
        return
    if edits.editor is None or edits.editor.model != fv.model:
        imgui.text_wrapped(
            f"loading the {fv.model.upper()} functionals (the first time fits the study's "
            "400 materials; cached)…"
        )
        return
    if fv.result is None or edits.params is None or edits.base_key != fv.key:
        imgui.text_disabled(status_text(state))
        return
    p = edits.params
    imgui.text(f"{p.model.upper()}: α {p.roughness:.3g} · F0 {p.f0:.2f}")
    imgui.text_disabled(
        "ρd "
        + " ".join(f"{v:.3f}" for v in p.diffuse)
        + " · ks "
        + " ".join(f"{v:.3f}" for v in p.specular)
    )
    width = -imgui.calc_text_size("Sharpness of reflections").x - 8.0
    for key in backend.ATTRIBUTES:
        value = edits.drag_value if edits.dragging == key else edits.attributes.get(key, 0.0)
        imgui.set_next_item_width(width)
        moved, new = imgui.slider_float(
            f"{backend.DISPLAY_NAMES[key]}##analytic", value, 0.0, 1.0, "%.3f"
        )
        if moved:
            edits.dragging, edits.drag_value = key, float(new)
            edits.queued = {key: float(new)}
        if imgui.is_item_deactivated() and edits.dragging == key:
            edits.dragging = None
    busy = edits.pending is not None or edits.queued is not None
    if imgui.button("Back to the fit") and not busy:
        edits.base_key = None  # restarts from the fit on the next frame
    imgui.same_line()
    imgui.text_disabled("solving…" if busy else (edits.message or ""))


# ---------------------------------------------------------------------- exports


def export_menu(state: AppState) -> None:
    """The File ▸ Export submenu."""
    from imgui_bundle import imgui

    if imgui.begin_menu("Export", state.snap is not None):
        for kind in EXPORT_KINDS:
            if imgui.menu_item(kind.label, "", False)[0]:
                request_export(state, kind.key)
        imgui.end_menu()


def request_export(state: AppState, key: str) -> None:
    """Ask where to export (native dialog if possible, else the in-app path dialog)."""
    kind = _KINDS[key]
    name = state.snap.name if state.snap is not None else "material"
    suggestion = str(Path.cwd() / f"{name}{kind.suffix}")
    if state.prefs.native_dialogs:
        from imgui_bundle import portable_file_dialogs as pfd

        filters = [kind.label.rstrip("…"), f"*{kind.suffix}", "All files", "*"]
        # pfd asks before replacing; the answer still goes through our own check.
        native = pfd.save_file("Export", suggestion, filters)
        state.dialogs.dialog = FileDialog(DialogKind.EXPORT, native, export=key)
    else:
        state.dialogs.dialog = FileDialog(DialogKind.EXPORT, path=suggestion, export=key)


def finish_export_path(state: AppState, key: str, path: str) -> None:
    """A path came back from the dialog of export ``key``: ask before replacing, then export."""
    if not path or key not in _KINDS:
        return
    if not Path(path).suffix:
        path += _KINDS[key].suffix
    taken = [path] + ([str(table_path_for(path))] if _KINDS[key].table else [])
    exists = False
    for target in taken:
        try:
            fileio.check_target(target, force=False, inputs=[state.source_file()])
        except fileio.TargetExistsError:
            exists = True
        except BrdfEditError as exc:
            state.say(f"cannot export: {exc}")  # a folder, a device, the material's source…
            return
    if exists:
        state.dialogs.confirm_export = (key, path)  # never replace a file without asking
        return
    export_to(state, key, path, overwrite=False)


def export_to(state: AppState, key: str, path: str, overwrite: bool) -> int:
    """Export the current material as a worker job; returns the job's number."""
    kind = _KINDS[key]
    target = os.fspath(path)
    fv = view(state)
    model = fv.model
    # An analytic edit on screen is what a fitted export writes.
    edited = fv.analytic.params if _edit_shown(fv) else None
    source_file = state.source_file()

    def job(material: Any, w: MaterialWorker) -> str:
        from .. import export_files

        name = getattr(material, "name", "") or "material"
        written = export_files.write_export(
            material.to_merl(),
            target,
            kind.target,
            model,
            with_table=kind.table,
            overwrite=overwrite,
            source=name,
            result=edited,
            inputs=[source_file] if source_file is not None else [],
        )
        files = " and ".join(str(p) for p in written.paths)
        if edited is not None:
            return f"exported {files} (the edited {edited.model} model)"
        bound = f"; {written.fit.bound_note()}" if written.fit.at_bound else ""
        return f"exported {files} ({written.fit.plugin} fit, error {_percent(written.fit)}{bound})"

    if state.worker is None:
        raise RuntimeError("the editor has not started")
    return state.worker.submit(Job("export", job))


def replace_export_prompt(state: AppState) -> None:
    """The body of the "replace exported file?" prompt (:attr:`Prompt.REPLACE_EXPORT`)."""
    from imgui_bundle import imgui

    if state.dialogs.confirm_export is None:
        return
    key, path = state.dialogs.confirm_export
    if _KINDS[key].table:
        imgui.text(f"{path} or the table {table_path_for(path).name} already exists.")
    else:
        imgui.text(f"{path} already exists.")
    imgui.text("Replace it with the export?")
    if imgui.button("Replace"):
        state.dialogs.confirm_export = None
        imgui.close_current_popup()
        export_to(state, key, path, overwrite=True)
    imgui.same_line()
    if imgui.button("Cancel"):
        state.dialogs.confirm_export = None
        imgui.close_current_popup()
        state.say("export cancelled")
