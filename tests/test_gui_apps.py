"""The application panels in the real window (marked ``gui``): contour, compare, sweep,
similar presets and the analysis window. Uses the window driver of ``test_gui``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit.gui.settings import Settings
from test_gui import _picture, _settled, _wait, run_gui
from test_gui import user_dirs as user_dirs  # fixtures, re-exported for this module
from test_gui import x_display as x_display

gui = pytest.mark.gui


@gui
def test_moving_along_the_contour_holds_the_attribute(
    x_display: str,
    user_dirs: Path,
) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        seen["x0"] = state.snap.x.copy()
        seen["before"] = dict(state.snap.attributes)
        seen["segments"] = state.apps.contour_cache["segments"].copy()
        seen["box"] = state.space_cache["space"]["box"].copy()
        pixels = _picture(ctx, state)
        ctx.item_click("//Space/##contour-forward")
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the contour move")
        seen["x1"] = state.snap.x.copy()
        seen["after"] = dict(state.snap.attributes)
        seen["origin"] = state.apps.contour_origin
        seen["history"] = state.snap.history
        seen["picture"] = float(np.abs(_picture(ctx, state) - pixels).mean())

    run_gui(body, source="red-fabric", settings=Settings(attribute="glossy", pair=(0, 1)))
    x0, x1 = seen["x0"], seen["x1"]
    before, after = seen["before"], seen["after"]
    # The drawn contour passes through the material's point (within a grid cell).
    ends = seen["segments"].reshape(-1, 2)
    cell = (seen["box"][0, 1] - seen["box"][0, 0]) / 48
    assert np.hypot(ends[:, 0] - x0[0], ends[:, 1] - x0[1]).min() < cell
    # The move held the attribute and changed the material (and its look).
    assert abs(after["glossy"] - before["glossy"]) <= 0.01
    assert np.hypot(x1[0] - x0[0], x1[1] - x0[1]) > 0.02
    np.testing.assert_allclose(x1[2:], x0[2:], atol=1e-12)
    assert max(abs(after[k] - before[k]) for k in before if k != "glossy") > 0.01
    assert seen["picture"] > 0.5
    np.testing.assert_allclose(seen["origin"][0], x0)
    assert seen["history"][-1].startswith("along the contour of glossy")
