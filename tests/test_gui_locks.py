"""Locks bind every action of the window (issue 20), and the sliders show how sure each
value is. Uses the window driver of ``test_gui`` (marked ``gui``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit.gui.settings import Settings
from test_gui import _plot_to_screen, _settled, _wait, run_gui
from test_gui import user_dirs as user_dirs  # fixtures, re-exported for this module
from test_gui_apps import _show

gui = pytest.mark.gui

LOCKS = ("ceramic", "soft")
#: No action may move a locked attribute by more than this (normalised).
LOCK_TOL = 0.005


@gui
def test_locks_bind_the_pick_the_contour_walk_and_the_sweep_step(
    x_display: str, user_dirs: Path
) -> None:
    # One window for the three actions (and the sliders' interval bands): each window
    # start costs tens of seconds.
    from brdfedit.material import Material

    seen: dict[str, Any] = {}
    shot = user_dirs / "locks.png"

    def step(ctx: Any, state: Any, name: str, act: Any) -> None:
        before = dict(state.snap.attributes)
        x_before = state.snap.x.copy()
        n = len(state.snap.history)
        act()
        _wait(
            ctx,
            lambda: _settled(state) and len(state.snap.history) > n,
            300.0,
            name,
        )
        seen[name] = (before, dict(state.snap.attributes), x_before, state.snap.x.copy())

    def body(ctx: Any, state: Any) -> None:
        from brdfedit.gui import panels

        for key in LOCKS:
            ctx.item_check(f"//Attributes/##lock-{key}")
        assert set(LOCKS) <= state.doc.locks
        seen["bands"] = dict(state.view.interval_bands)
        seen["intervals"] = dict(state.snap.intervals)
        # 1. A click inside the hull in the space view.
        data = panels._space_data(state)
        assert data is not None
        i, j = state.settings.pair
        x0 = state.snap.x
        target = 0.5 * (data["polygon"].mean(axis=0) + np.array([x0[i], x0[j]]))

        def pick() -> None:
            ctx.mouse_move_to_pos(_plot_to_screen(ctx, state, target))
            ctx.mouse_click(0)

        step(ctx, state, "pick", pick)
        # 2. One step along the iso-contour.
        step(ctx, state, "contour", lambda: ctx.item_click("//Space/##contour-forward"))
        # 3. Apply a sweep step.
        _show(ctx, "Sweep")
        state.apps.sweep_steps = 2
        ctx.set_ref("//Sweep")
        ctx.item_click("Make strip")
        _wait(
            ctx,
            lambda: state.apps.sweep is not None and state.apps.thumbs.pending == 0,
            300.0,
            "the strip",
        )
        step(ctx, state, "sweep", lambda: ctx.item_click("##sweep-2"))
        seen["history"] = state.snap.history
        state.auto.screenshot_requests.append((str(shot), "window"))
        _wait(ctx, lambda: not state.auto.screenshot_requests and shot.is_file(), 30.0, "shot")

    run_gui(body, source="red-fabric", settings=Settings(attribute="glossy", pair=(0, 1)))
    for name in ("pick", "contour", "sweep"):
        before, after, x_before, x_after = seen[name]
        drift = {k: abs(after[k] - before[k]) for k in LOCKS}
        assert max(drift.values()) <= LOCK_TOL, (name, drift)
        assert np.linalg.norm(x_after - x_before) > 1e-3, name  # the action did move it
    # The contour walk also kept its own attribute.
    before, after, _, _ = seen["contour"]
    assert abs(after["glossy"] - before["glossy"]) <= 0.01
    assert seen["history"][-3].startswith("pick in the space view")
    # Each slider's orange band is the attribute's 90 % interval (attribute_intervals).
    expected = Material.open("red-fabric").attribute_intervals()
    bands = seen["bands"]
    assert set(bands) == set(expected)
    for key, (lo, hi) in expected.items():
        b_lo, b_hi, left, right = bands[key]
        assert (b_lo, b_hi) == pytest.approx((lo, hi), abs=1e-12), key
        assert right > left, key
