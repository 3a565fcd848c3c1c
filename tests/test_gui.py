"""Tests of the editor: its plain logic (no window) and, marked ``gui``, the real window.

The ``gui`` tests drive the editor through the ImGui Test Engine (imgui-bundle's
``immapp.testing``) inside an X display: ``x_display`` in ``conftest.py`` (a private
Xvfb for each xdist worker).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from brdfedit.gui import slicing
from brdfedit.gui.glstate import egl_released
from brdfedit.gui.library import filter_names
from brdfedit.gui.settings import (
    MAX_RECENT,
    Autosave,
    Settings,
    clear_autosave,
    load_autosave,
    write_autosave,
)
from brdfedit.gui.worker import Job, MaterialWorker

# ---------------------------------------------------------------------------- fixtures


@pytest.fixture()
def user_dirs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Config and data folders private to the test."""
    monkeypatch.setenv("BRDFEDIT_CONFIG", str(tmp_path / "config"))
    monkeypatch.setenv("BRDFEDIT_DATA", str(tmp_path / "data"))
    return tmp_path


def _random_hull(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(40, 5)) * np.array([0.3, 0.2, 0.15, 0.1, 0.08]) + 0.5
    hull = ConvexHull(points)
    A = hull.equations[:, :5]
    b = -hull.equations[:, 5]
    return A, b, points


# ---------------------------------------------------------------------------- slicing


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_slice_polygon_matches_membership_of_random_points(seed: int) -> None:
    A, b, points = _random_hull(seed)
    rng = np.random.default_rng(100 + seed)
    x = points.mean(axis=0)
    i, j = rng.choice(5, size=2, replace=False)
    ranges = slicing.axis_ranges(points)
    box = np.stack([ranges[i], ranges[j]])
    polygon = slicing.slice_polygon(A, b, x, int(i), int(j), box)
    assert polygon.shape[0] >= 3
    # Vertices lie in the hull (embedded back in 5-D).
    embedded = np.repeat(x[None, :], polygon.shape[0], axis=0)
    embedded[:, i], embedded[:, j] = polygon[:, 0], polygon[:, 1]
    assert np.all(embedded @ A.T <= b + 1e-9)
    # Counter-clockwise: positive shoelace area.
    u, v = polygon[:, 0], polygon[:, 1]
    assert 0.5 * np.sum(u * np.roll(v, -1) - np.roll(u, -1) * v) > 0
    # Random points of the box: inside the polygon iff the 5-D point is in the hull.
    samples = rng.uniform(box[:, 0], box[:, 1], size=(2000, 2))
    full = np.repeat(x[None, :], samples.shape[0], axis=0)
    full[:, i], full[:, j] = samples[:, 0], samples[:, 1]
    in_hull = np.all(full @ A.T <= b, axis=1)
    in_polygon = np.array([slicing.point_in_polygon(p, polygon) for p in samples])
    margin = np.min(np.abs(full @ A.T - b), axis=1)
    decided = margin > 1e-6  # ignore points on the boundary
    assert np.array_equal(in_hull[decided], in_polygon[decided])
    assert in_hull.any() and (~in_hull).any()


def test_slice_polygon_is_empty_when_the_plane_misses() -> None:
    A, b, points = _random_hull(3)
    x = points.max(axis=0) + 1.0  # far outside in every component
    ranges = slicing.axis_ranges(points)
    polygon = slicing.slice_polygon(A, b, x, 0, 1, np.stack([ranges[0], ranges[1]]))
    assert polygon.shape == (0, 2)


def test_line_interval_agrees_with_sampling() -> None:
    A, b, points = _random_hull(4)
    x = points.mean(axis=0)
    for k in range(5):
        interval = slicing.line_interval(A, b, x, k)
        assert interval is not None
        low, high = interval
        ts = np.linspace(points[:, k].min() - 1, points[:, k].max() + 1, 4001)
        line = np.repeat(x[None, :], ts.size, axis=0)
        line[:, k] = ts
        inside = ts[np.all(line @ A.T <= b, axis=1)]
        step = ts[1] - ts[0]
        assert abs(inside.min() - low) <= step and abs(inside.max() - high) <= step


def test_heat_grid_orientation_and_values() -> None:
    x = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    box = np.array([[0.0, 1.0], [10.0, 20.0]])

    def f(points: np.ndarray) -> np.ndarray:
        return points[..., 1] + 100.0 * points[..., 3] + 1000.0 * points[..., 0]

    grid = slicing.heat_grid(f, x, 1, 3, box, n=4)
    u = (np.arange(4) + 0.5) / 4
    v = 10.0 + (np.arange(4) + 0.5) / 4 * 10.0
    expected = u[None, :] + 100.0 * v[::-1, None] + 1000.0 * 0.1
    np.testing.assert_allclose(grid, expected)


def test_profiles_vary_one_component_each() -> None:
    x = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    ranges = np.array([[0.0, 1.0]] * 5)
    weights = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    ts, values = slicing.profiles(lambda p: p @ weights, x, ranges, n=5)
    for k in range(5):
        expected = x @ weights + (ts[k] - x[k]) * weights[k]
        np.testing.assert_allclose(values[k], expected)


# ---------------------------------------------------------------------------- settings


def test_settings_round_trip_and_bad_file(user_dirs: Path) -> None:
    settings = Settings(mesh="teapot", exposure=1.5, pair=(2, 4), attribute="glossy")
    for k in range(MAX_RECENT + 3):
        settings.add_recent(f"file{k}.binary")
    settings.add_recent("file5.binary")
    assert settings.recent[0] == "file5.binary"
    assert len(settings.recent) == MAX_RECENT
    assert len(set(settings.recent)) == MAX_RECENT
    settings.save()
    loaded = Settings.load()
    assert loaded == settings
    Settings.path().write_text('{"exposure": "not a number", "pair": [1, 1], "mesh": "sphere"}')
    fallback = Settings.load()
    assert fallback.exposure == Settings().exposure and fallback.pair == Settings().pair
    Settings.path().write_text("{ not json")
    assert Settings.load() == Settings()


def test_autosave_round_trip(user_dirs: Path) -> None:
    assert load_autosave() is None
    history = {"index": 1, "entries": [{"label": "open", "lab": [[50.0, 1.0, 2.0]] * 5}] * 2}
    write_autosave(Autosave("blue-fabric", history, None))
    record = load_autosave()
    assert record is not None and record.source == "blue-fabric" and record.n_states == 2
    assert record.history == history
    clear_autosave()
    assert load_autosave() is None
    # A damaged file is ignored, not an error.
    write_autosave(Autosave("blue-fabric", {"entries": []}, None))
    assert load_autosave() is None


def test_filter_names() -> None:
    names = ["blue-fabric", "red-fabric", "gold-metallic-paint", "blue-metallic-paint2"]
    assert filter_names(names, "fabric") == ["blue-fabric", "red-fabric"]
    assert filter_names(names, "Blue paint") == ["blue-metallic-paint2"]
    assert filter_names(names, "") == names
    assert filter_names(names, "metallic_paint") == ["gold-metallic-paint", "blue-metallic-paint2"]


# ---------------------------------------------------------------------------- worker


class _Counter:
    """A tiny 'material' for the worker tests."""

    def __init__(self) -> None:
        self.value = 0.0
        self.x = np.zeros(5)
        self.lab = np.zeros((5, 3))
        self.solved: list[float] = []
        self.tables = 0


def _describe(m: _Counter) -> dict[str, Any]:
    return {
        "name": "counter",
        "source": "",
        "x": m.x.copy(),
        "lab": m.lab.copy(),
        "attributes": {"value": m.value},
        "can_undo": False,
        "can_redo": False,
        "dirty": False,
    }


def _table(m: _Counter) -> np.ndarray:
    m.tables += 1
    return np.full((3, 2, 2, 2), m.value, dtype=np.float32)


def test_worker_drops_stale_edits_and_publishes_newest() -> None:
    worker = MaterialWorker(_describe, _table)
    gate = threading.Event()
    try:
        worker.submit(Job("open", lambda m, w: w.replace_material(_Counter())))
        worker.submit(Job("block", lambda m, w: gate.wait(5.0)))

        def edit(value: float) -> Callable[[Any, MaterialWorker], str]:
            def run(m: _Counter, w: MaterialWorker) -> str:
                m.value = value
                m.solved.append(value)
                w.invalidate_table()
                return f"set {value}"

            return run

        seqs = [worker.submit(Job("edit", edit(v), coalesce="g1")) for v in (0.1, 0.2, 0.3, 0.4)]
        gate.set()
        assert worker.wait_idle(10.0)
        material = worker.material
        # Only the newest pending value of the gesture was solved.
        assert material.solved == [0.4]
        snap = worker.latest()
        assert snap is not None and snap.seq == seqs[-1]
        assert snap.attributes == {"value": 0.4}
        taken = worker.take_table(0)
        assert taken is not None and taken[0] == seqs[-1]
        assert float(taken[1].ravel()[0]) == pytest.approx(0.4)
        # A second gesture is not merged into the first.
        worker.submit(Job("edit", edit(0.5), coalesce="g2"))
        worker.submit(Job("edit", edit(0.6), coalesce="g3"))
        assert worker.wait_idle(10.0)
        assert material.solved == [0.4, 0.5, 0.6]
        assert worker.take_table(taken[0]) is not None
        assert worker.take_table(worker.latest().table_seq) is None
    finally:
        gate.set()
        worker.stop()


def test_worker_reports_input_errors_without_dying() -> None:
    from brdfedit.errors import InputError

    worker = MaterialWorker(_describe, _table)
    try:
        worker.submit(Job("open", lambda m, w: w.replace_material(_Counter())))

        def bad(m: Any, w: MaterialWorker) -> None:
            raise InputError("bad target")

        worker.submit(Job("edit", bad))
        assert worker.wait_idle(10.0)
        snap = worker.latest()
        assert snap is not None and snap.error == "bad target"
        worker.submit(Job("edit", lambda m, w: "fine"))
        assert worker.wait_idle(10.0)
        snap = worker.latest()
        assert snap is not None and snap.error is None and snap.message == "fine"
    finally:
        worker.stop()


def test_worker_survives_a_failing_description() -> None:
    # A state that cannot be described (here: a module missing, as in a frozen app
    # built without it) is reported as the job's error; the worker goes on.
    calls = {"n": 0}

    def describe(material: Any) -> dict[str, Any]:
        calls["n"] += 1
        if calls["n"] == 2:
            raise ModuleNotFoundError("No module named 'colour'")
        return _describe(material)

    worker = MaterialWorker(describe, _table)
    try:
        worker.submit(Job("open", lambda m, w: w.replace_material(_Counter())))
        assert worker.wait_idle(10.0)
        worker.submit(Job("edit", lambda m, w: "changed"))
        assert worker.wait_idle(10.0)
        snap = worker.latest()
        assert snap is not None and snap.error is not None and "colour" in snap.error
        worker.submit(Job("edit", lambda m, w: "fine"))
        assert worker.wait_idle(10.0)
        snap = worker.latest()
        assert snap is not None and snap.error is None and snap.message == "fine"
    finally:
        worker.stop()


@pytest.mark.gl
def test_thumbnails_are_rendered_once_and_cached(tmp_path: Path) -> None:
    from brdfedit.gui.library import THUMBNAIL_SIZE, Thumbnails
    from brdfedit.render import create_headless_context

    ctx = create_headless_context()
    thumbs = Thumbnails(ctx, folder=tmp_path)
    try:
        assert thumbs.texture_id("blue-fabric") is None  # scheduled
        deadline = time.time() + 300.0
        while thumbs.texture_id("blue-fabric") is None:
            assert time.time() < deadline, "thumbnail not made"
            thumbs.step(50.0)
            time.sleep(0.01)
    finally:
        thumbs.stop()
    files = list(tmp_path.glob("blue-fabric-*.png"))
    assert len(files) == 1
    from PIL import Image

    with Image.open(files[0]) as image:
        assert image.size == (THUMBNAIL_SIZE, THUMBNAIL_SIZE)
        pixels = np.asarray(image.convert("RGB"), dtype=np.float64)
    c = THUMBNAIL_SIZE // 2
    centre = pixels[c - 4 : c + 4, c - 4 : c + 4]
    assert centre[..., 2].mean() > centre[..., 0].mean()  # a blue fabric looks blue
    # A new session finds it in the cache: no rendering, the texture is there at once.
    again = Thumbnails(ctx, folder=tmp_path)
    try:
        assert again.texture_id("blue-fabric") is not None
        assert again.pending == 0
    finally:
        again.stop()


# ------------------------------------------------------------------------- gui tests


READY_TIMEOUT_S = 900.0  # the first launch may build the space


def _wait(ctx: Any, condition: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.perf_counter() + timeout
    while not condition():
        if time.perf_counter() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        ctx.yield_()


def _settled(state: Any) -> bool:
    """Worker idle, newest table uploaded and drawn."""
    worker = state.worker
    if worker is None or worker.busy or state.snap is None:
        return False
    return (
        state.viewport is not None
        and state.view.uploaded_table_seq == state.snap.table_seq
        and state.viewport.displayed_version == state.view.uploaded_table_seq
    )


def run_gui(
    body: Callable[[Any, Any], None],
    source: str | None = "blue-fabric",
    settings: Settings | None = None,
    autosave: bool = False,
    remember: bool = False,
) -> Any:
    """Open the editor on ``source`` and run ``body(ctx, state)`` once it is ready.

    With ``remember`` the window uses (and writes) the preferences and layout in the
    config folder, as a normal start does.
    """
    from imgui_bundle.immapp import testing

    from brdfedit.gui.app import build_runner
    from brdfedit.gui.state import AppState

    state = AppState(initial_source=source)
    state.prefs.settings = settings or (Settings.load() if remember else Settings())
    state.prefs.remember = remember
    state.prefs.autosave_enabled = autosave
    params, addons = build_runner(state, ini=remember)

    def register() -> None:
        from imgui_bundle import hello_imgui, imgui

        io = imgui.test_engine.get_io(hello_imgui.get_imgui_test_engine())
        # The first launch may build the space: let the test run that long.
        io.config_watchdog_warning = READY_TIMEOUT_S
        io.config_watchdog_kill_test = READY_TIMEOUT_S + 300.0

    params.callbacks.register_tests = register

    def test(ctx: Any) -> None:
        _wait(ctx, lambda: state.ready, READY_TIMEOUT_S, "the material to open")
        _wait(ctx, lambda: _settled(state), 60.0, "the first picture")
        body(ctx, state)

    # The rendering tests' headless EGL context may be current on this thread.
    with egl_released():
        testing.run(
            test_function=test,
            runner_params=params,
            add_ons_params=addons,
            run_speed=testing.TestRunSpeed.fast,
        )
    assert not state.panel_errors, state.panel_errors
    return state


def _slider(key: str) -> str:
    from brdfedit.gui import backend

    return f"//Attributes/{backend.DISPLAY_NAMES[key]}"


def _picture(ctx: Any, state: Any) -> np.ndarray:
    """The viewport picture at a fixed 64×64 (the render size adapts to the machine).

    The test function may run on another thread than the GL context: the window reads
    the pixels for us on its own thread.
    """
    from PIL import Image

    state.view.picture_request = True
    _wait(ctx, lambda: not state.view.picture_request, 10.0, "the picture")
    image = Image.fromarray(state.view.picture).convert("RGB").resize((64, 64))
    return np.asarray(image, dtype=np.float64)


gui = pytest.mark.gui


@gui
def test_dragging_an_attribute_changes_the_material_and_the_picture(
    x_display: str, user_dirs: Path
) -> None:
    from imgui_bundle import imgui

    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        before_value = state.snap.attributes["metallic"]
        before_x = state.snap.x.copy()
        before_pixels = _picture(ctx, state)
        # A real drag: press on the slider's left end, move right in steps; the
        # material and the picture must follow while the button is still down.
        rect = ctx.item_info(_slider("metallic")).rect_full
        y = 0.5 * (rect.min.y + rect.max.y)
        width = rect.max.x - rect.min.x
        ctx.mouse_move_to_pos(imgui.ImVec2(rect.min.x + 0.05 * width, y))
        ctx.mouse_down(0)
        values = []
        for fraction in (0.3, 0.55, 0.8):
            ctx.mouse_move_to_pos(imgui.ImVec2(rect.min.x + fraction * width, y))
            _wait(ctx, lambda: _settled(state), 60.0, "the edit while dragging")
            values.append(state.snap.attributes["metallic"])
        seen["active_while_dragging"] = state.view.active_attr
        seen["pixels_while_dragging"] = float(np.abs(_picture(ctx, state) - before_pixels).mean())
        ctx.mouse_up(0)
        _wait(ctx, lambda: _settled(state), 60.0, "the end of the drag")
        seen.update(
            values=values,
            before_value=before_value,
            moved=float(np.abs(state.snap.x - before_x).max()),
            history=len(state.snap.history),
            active_after=state.view.active_attr,
        )

    run_gui(body)
    values = seen["values"]
    assert seen["active_while_dragging"] == "metallic" and seen["active_after"] is None
    assert values[0] > seen["before_value"] and values[2] > values[0] + 0.05
    assert seen["moved"] > 1e-4
    assert seen["pixels_while_dragging"] > 0.5
    assert seen["history"] == 2  # the whole drag is one history entry


@gui
def test_undo_and_redo_restore_the_material(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from imgui_bundle import imgui

        x0 = state.snap.x.copy()
        ctx.item_input_value(_slider("glossy"), 0.9)
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the edit")
        x1 = state.snap.x.copy()
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        _wait(ctx, lambda: _settled(state) and not state.snap.can_undo, 60.0, "undo")
        x_undo = state.snap.x.copy()
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.y)
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "redo")
        seen.update(x0=x0, x1=x1, x_undo=x_undo, x_redo=state.snap.x.copy())

    run_gui(body)
    assert np.abs(seen["x1"] - seen["x0"]).max() > 1e-4
    np.testing.assert_allclose(seen["x_undo"], seen["x0"], atol=1e-12)
    np.testing.assert_allclose(seen["x_redo"], seen["x1"], atol=1e-12)


@gui
def test_a_lock_holds_its_attribute(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        before = dict(state.snap.attributes)
        ctx.item_check("//Attributes/##lock-bright")
        assert "bright" in state.doc.locks
        target = min(1.0, before["glossy"] + 0.25)
        ctx.item_input_value(_slider("glossy"), target)
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the edit")
        seen.update(before=before, after=dict(state.snap.attributes), target=target)

    run_gui(body)
    before, after = seen["before"], seen["after"]
    assert abs(after["bright"] - before["bright"]) <= 0.01
    assert after["glossy"] > before["glossy"] + 0.05


@gui
def test_save_writes_a_file_info_reads_back(x_display: str, user_dirs: Path) -> None:
    out = user_dirs / "edited.binary"
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from imgui_bundle import imgui

        ctx.item_input_value(_slider("metallic"), 0.7)
        _wait(ctx, lambda: _settled(state) and state.snap.dirty, 60.0, "the edit")
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.mod_shift | imgui.Key.s)
        _wait(ctx, lambda: state.dialogs.dialog is not None, 5.0, "the save dialog")
        ctx.set_ref("//Save as")
        ctx.item_input_value("##path", str(out))  # typed, then Enter: the dialog's OK
        _wait(ctx, lambda: _settled(state) and not state.snap.dirty, 60.0, "the save")
        seen["attributes"] = dict(state.snap.attributes)
        seen["mtime"] = out.stat().st_mtime_ns
        # "Save as" onto an existing file asks first; cancelling leaves the file alone.
        ctx.set_ref("")
        ctx.item_input_value(_slider("metallic"), 0.5)
        _wait(ctx, lambda: _settled(state) and state.snap.dirty, 60.0, "the second edit")
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.mod_shift | imgui.Key.s)
        _wait(ctx, lambda: state.dialogs.dialog is not None, 5.0, "the save dialog")
        ctx.set_ref("//Save as")
        ctx.item_input_value("##path", str(out))  # typed, then Enter: the dialog's OK
        _wait(
            ctx, lambda: state.dialogs.confirm_overwrite is not None, 5.0, "the overwrite question"
        )
        ctx.set_ref("//Replace file?")
        ctx.item_click("Cancel")
        _wait(ctx, lambda: _settled(state), 60.0, "the cancel")
        seen["still_dirty"] = state.snap.dirty

    os.environ["BRDFEDIT_NO_NATIVE_DIALOGS"] = "1"
    try:
        run_gui(body)
    finally:
        del os.environ["BRDFEDIT_NO_NATIVE_DIALOGS"]
    assert out.is_file()
    assert out.stat().st_mtime_ns == seen["mtime"]
    assert seen["still_dirty"]
    proc = subprocess.run(
        [sys.executable, "-m", "brdfedit.cli", "info", str(out), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    info = json.loads(proc.stdout)
    for key, value in seen["attributes"].items():
        assert info["attributes"][key] == pytest.approx(value, abs=0.01), key


@gui
def test_picking_in_the_space_view_moves_the_material(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from brdfedit.gui import panels

        data = panels._space_data(state)
        assert data is not None
        polygon = data["polygon"]
        centre = polygon.mean(axis=0)
        i, j = state.settings.pair
        x0 = state.snap.x.copy()
        target = 0.5 * (centre + np.array([x0[i], x0[j]]))
        if np.hypot(*(target - [x0[i], x0[j]])) < 1e-3:
            target = 0.5 * (polygon[0] + centre)
        pos = _plot_to_screen(ctx, state, target)
        ctx.mouse_move_to_pos(pos)
        ctx.mouse_click(0)
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the jump")
        seen.update(x0=x0, x1=state.snap.x.copy(), target=target, pair=(i, j))

    run_gui(body)
    i, j = seen["pair"]
    x0, x1 = seen["x0"], seen["x1"]
    assert np.abs(x1 - x0).max() > 1e-3
    # The other components did not move; the picked ones moved to the click.
    others = [k for k in range(5) if k not in (i, j)]
    np.testing.assert_allclose(x1[others], x0[others], atol=1e-6)
    np.testing.assert_allclose([x1[i], x1[j]], seen["target"], atol=0.02)


def _plot_to_screen(ctx: Any, state: Any, point: np.ndarray) -> Any:
    from imgui_bundle import imgui

    rect = state.view.space_cache.get("plot_rect")
    box = state.view.space_cache["space"]["box"]
    assert rect is not None, "the space view did not record its plot rectangle"
    (x0, y0), (x1, y1) = rect
    u = (point[0] - box[0, 0]) / (box[0, 1] - box[0, 0])
    v = (point[1] - box[1, 0]) / (box[1, 1] - box[1, 0])
    return imgui.ImVec2(x0 + u * (x1 - x0), y1 - v * (y1 - y0))


@gui
def test_the_library_loads_a_preset(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        ctx.set_ref("//Library")
        ctx.item_input_value("##search", "gold")
        ctx.yield_(2)
        ctx.item_click("##preset-gold-metallic-paint")  # a thumbnail button
        _wait(
            ctx,
            lambda: _settled(state) and state.snap.source == "gold-metallic-paint",
            120.0,
            "the preset",
        )
        seen["name"] = state.snap.name
        seen["source"] = state.snap.source

    run_gui(body)
    assert seen["source"] == "gold-metallic-paint"


@gui
def test_screenshot_command_writes_the_window(x_display: str, user_dirs: Path) -> None:
    from PIL import Image

    out = user_dirs / "shot.png"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "brdfedit.cli",
            "gui",
            "blue-fabric",
            "--screenshot",
            str(out),
            "--frames",
            "3",
            "--fresh",
        ],
        capture_output=True,
        text=True,
        timeout=READY_TIMEOUT_S,
        env={**os.environ, "DISPLAY": x_display},
    )
    assert proc.returncode == 0, proc.stderr
    with Image.open(out) as image:
        assert image.size[0] >= 800 and image.size[1] >= 600
        pixels = np.asarray(image.convert("RGB"), dtype=np.float64)
    # Not a blank frame: the window has text, panels and a picture.
    assert pixels.std() > 10.0


@gui
def test_dropping_a_binary_opens_it(x_display: str, user_dirs: Path) -> None:
    from brdfedit import merl, nbrdf

    path = user_dirs / "dropped.binary"
    merl.write(path, nbrdf.preset("red-fabric"))
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        seen["callback"] = bool(state.keep_alive)
        state.dialogs.dropped.append(str(user_dirs / "notes.txt"))  # ignored: not a .binary
        ctx.yield_(2)
        seen["ignored"] = state.snap.source
        state.dialogs.dropped.append(str(path))
        _wait(ctx, lambda: _settled(state) and state.snap.source == str(path), 120.0, "the drop")
        seen["name"] = state.snap.name
        seen["recent"] = list(state.settings.recent)

    run_gui(body)
    assert seen["callback"], "no drop callback was installed on the window"
    assert seen["ignored"] == "blue-fabric"
    assert seen["name"] == "dropped"
    assert seen["recent"][0] == str(path)


@gui
def test_quitting_with_unsaved_edits_asks_first(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from brdfedit.gui import actions

        ctx.item_input_value(_slider("rough"), 0.2)
        _wait(ctx, lambda: _settled(state) and state.snap.dirty, 60.0, "the edit")
        seen["allowed"] = actions.confirm_exit(state)  # what closing the window calls
        ctx.yield_(3)
        seen["prompt"] = state.dialogs.quit_prompt
        ctx.set_ref("//Unsaved changes")
        ctx.item_click("Cancel")
        ctx.yield_(3)
        seen["after_cancel"] = state.dialogs.quit_prompt

    run_gui(body)
    assert seen["allowed"] is False and seen["prompt"] is True
    assert seen["after_cancel"] is False


@gui
def test_f12_and_exr_write_pictures(
    x_display: str, user_dirs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import OpenEXR
    from PIL import Image

    folder = user_dirs / "pictures"
    monkeypatch.setenv("BRDFEDIT_PICTURES", str(folder))
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from imgui_bundle import imgui

        ctx.key_press(imgui.Key.f12)
        ctx.item_click("//Viewport/EXR")
        _wait(ctx, lambda: len(list(folder.glob("*"))) >= 2, 30.0, "the pictures")
        io = imgui.get_io()
        seen["window"] = (round(io.display_size.x), round(io.display_size.y))

    run_gui(body)
    pngs = list(folder.glob("*-window.png"))
    exrs = list(folder.glob("*-exr.exr"))
    assert len(pngs) == 1 and len(exrs) == 1
    with Image.open(pngs[0]) as image:
        assert image.size == seen["window"]
    with OpenEXR.File(str(exrs[0])) as exr:
        rgb = np.asarray(exr.channels()["RGB"].pixels, dtype=np.float32)
    assert rgb.ndim == 3 and rgb.shape[2] == 3
    assert np.all(np.isfinite(rgb)) and rgb.max() > 0.0


@gui
def test_edits_are_recovered_after_a_crash(x_display: str, user_dirs: Path) -> None:
    from brdfedit.gui import settings as gui_settings

    first: dict[str, Any] = {}

    def edit(ctx: Any, state: Any) -> None:
        ctx.item_input_value(_slider("glossy"), 0.8)
        _wait(ctx, lambda: _settled(state) and state.snap.dirty, 60.0, "the edit")
        ctx.item_input_value(_slider("bright"), 0.6)
        _wait(ctx, lambda: _settled(state) and len(state.snap.history) == 3, 60.0, "edit 2")
        first["x"] = state.snap.x.copy()
        first["history"] = state.snap.history

    # The window closes with unsaved edits, as after a crash: the autosave stays.
    run_gui(edit, autosave=True)
    record = gui_settings.load_autosave()
    assert record is not None and record.source == "blue-fabric" and record.n_states == 3
    second: dict[str, Any] = {}

    def restore(ctx: Any, state: Any) -> None:
        _wait(ctx, lambda: state.dialogs.recover is not None, 30.0, "the recovery question")
        ctx.yield_(3)
        ctx.set_ref("//Recover edits?")
        ctx.item_click("Recover")
        _wait(ctx, lambda: _settled(state) and len(state.snap.history) == 3, 120.0, "recovery")
        second["x"] = state.snap.x.copy()
        second["history"] = state.snap.history
        second["dirty"] = state.snap.dirty

    run_gui(restore, source=None, autosave=True)
    np.testing.assert_allclose(second["x"], first["x"], atol=1e-12)
    assert second["history"] == first["history"]
    assert second["dirty"]


@gui
def test_orbit_zoom_and_mesh_change_the_view(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from imgui_bundle import imgui

        camera = state.viewport.camera
        yaw, zoom = camera.yaw, camera.zoom
        before = _picture(ctx, state)
        ctx.item_drag_with_delta("//Viewport/viewport-canvas", imgui.ImVec2(80.0, 0.0))
        ctx.mouse_move("//Viewport/viewport-canvas")
        ctx.mouse_wheel_y(2.0)
        ctx.yield_(3)
        seen.update(yaw=(yaw, camera.yaw), zoom=(zoom, camera.zoom))
        ctx.set_ref("//Viewport")
        ctx.combo_click("Mesh/teapot")
        full = state.viewport.full

        def teapot_shown() -> bool:
            return full.mesh_spec == "teapot" and state.viewport.shown is full and full.samples > 0

        _wait(ctx, teapot_shown, 60.0, "the teapot")
        seen["mesh"] = state.settings.mesh
        seen["diff"] = float(np.abs(_picture(ctx, state) - before).mean())
        seen["triangles"] = int(state.viewport.full.renderer.mesh.triangles.shape[0])

    run_gui(body)
    assert seen["yaw"][1] != pytest.approx(seen["yaw"][0])
    assert seen["zoom"][1] < seen["zoom"][0]  # wheel up moves closer
    assert seen["mesh"] == "teapot"
    assert seen["triangles"] > 1000
    assert seen["diff"] > 1.0


@gui
def test_an_unreachable_target_is_reported(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        for key in ("glossy", "matte", "bright", "rough", "refsharp"):
            ctx.item_check(f"//Attributes/##lock-{key}")
        ctx.item_input_value(_slider("metallic"), 1.0)
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the edit")
        seen["unreachable"] = state.snap.unreachable
        seen["value"] = state.snap.attributes["metallic"]

    run_gui(body)
    assert "metallic" in seen["unreachable"]
    assert seen["value"] < 0.99


@gui
def test_preferences_and_layout_are_remembered(x_display: str, user_dirs: Path) -> None:
    from brdfedit.gui.settings import layout_ini_path

    def first(ctx: Any, state: Any) -> None:
        ctx.set_ref("//Viewport")
        ctx.combo_click("Mesh/teapot")
        ctx.item_input_value("EV", 1.5)
        ctx.yield_(2)

    run_gui(first, remember=True)
    assert layout_ini_path().is_file()
    assert "Attributes" in layout_ini_path().read_text(errors="replace")
    saved = Settings.load()
    assert saved.mesh == "teapot" and saved.exposure == pytest.approx(1.5)
    assert saved.recent == []  # nothing was opened from a file or the library
    seen: dict[str, Any] = {}

    def second(ctx: Any, state: Any) -> None:
        seen["mesh"] = state.viewport.shown.mesh_spec
        seen["exposure"] = state.settings.exposure

    run_gui(second, remember=True)
    assert seen["mesh"] == "teapot" and seen["exposure"] == pytest.approx(1.5)


@gui
def test_ctrl_o_opens_a_file(
    x_display: str, user_dirs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from brdfedit import merl, nbrdf

    monkeypatch.setenv("BRDFEDIT_NO_NATIVE_DIALOGS", "1")
    path = user_dirs / "opened.binary"
    merl.write(path, nbrdf.preset("gold-metallic-paint"))
    missing = user_dirs / "missing.binary"
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from imgui_bundle import imgui

        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.o)
        _wait(ctx, lambda: state.dialogs.dialog is not None, 5.0, "the open dialog")
        ctx.set_ref("//Open a MERL BRDF")
        ctx.item_input_value("##path", str(missing))  # Enter: OK
        _wait(ctx, lambda: state.error is not None, 30.0, "the error")
        seen["error"] = state.error
        seen["still"] = state.snap.source
        ctx.set_ref("")
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.o)
        _wait(ctx, lambda: state.dialogs.dialog is not None, 5.0, "the open dialog")
        ctx.set_ref("//Open a MERL BRDF")
        ctx.item_input_value("##path", str(path))
        _wait(ctx, lambda: _settled(state) and state.snap.source == str(path), 120.0, "the file")
        seen["name"] = state.snap.name

    run_gui(body)
    assert "missing.binary" in seen["error"] and seen["still"] == "blue-fabric"
    assert seen["name"] == "opened"


@gui
def test_colour_controls_move_a_and_b_keeping_the_attributes(
    x_display: str, user_dirs: Path
) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        before = state.snap.colour.copy()
        attributes = dict(state.snap.attributes)
        ctx.item_input_value("//Colour/a*", float(before[1] + 10.0))
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the colour change")
        seen.update(before=before, after=state.snap.colour.copy())
        seen.update(attributes=attributes, attributes_after=dict(state.snap.attributes))
        ctx.item_input_value("//Colour/Chroma", 0.0)
        _wait(ctx, lambda: _settled(state) and len(state.snap.history) == 3, 60.0, "grey")
        seen["grey"] = state.snap.colour.copy()
        seen["swatch"] = state.snap.swatch

    run_gui(body)
    before, after = seen["before"], seen["after"]
    assert after[1] == pytest.approx(before[1] + 10.0, abs=0.5)  # a* moved as asked
    assert after[2] == pytest.approx(before[2], abs=0.5)  # b* kept
    for key, value in seen["attributes"].items():
        assert seen["attributes_after"][key] == pytest.approx(value, abs=1e-9), key
    grey = seen["grey"]
    assert np.hypot(grey[1], grey[2]) < 0.5
    r, g, b = seen["swatch"]
    assert max(r, g, b) - min(r, g, b) < 0.02  # a grey swatch


@gui
def test_two_prompts_at_once_are_answered_one_after_the_other(
    x_display: str, user_dirs: Path
) -> None:
    # E.g. quitting while "Replace exported file?" is open: both are wanted at once.
    from brdfedit.gui.state import Prompt

    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        _wait(ctx, lambda: _settled(state), 120.0, "the material")
        dialogs = state.dialogs
        dialogs.confirm_export = ("gltf", str(user_dirs / "x.gltf"))
        dialogs.quit_prompt = True
        ctx.yield_(3)
        # Each Cancel must be reachable (with both modals opened at once, neither was:
        # the test engine could not hover either button).
        ctx.set_ref(f"//{Prompt.UNSAVED.value}")
        ctx.item_click("Cancel")
        ctx.set_ref("")
        _wait(ctx, lambda: not dialogs.quit_prompt, 5.0, "the first answer")
        ctx.yield_(3)
        ctx.set_ref(f"//{Prompt.REPLACE_EXPORT.value}")
        ctx.item_click("Cancel")
        ctx.set_ref("")
        _wait(ctx, lambda: dialogs.confirm_export is None, 5.0, "the second answer")
        seen["left"] = state.prompts()

    run_gui(body)
    assert seen["left"] == []
