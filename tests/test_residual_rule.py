"""The residual rule (brdfedit.material.residual_weight_for), chosen by measurement."""

from __future__ import annotations

import numpy as np
import pytest

from brdfedit import nbrdf, synthetic
from brdfedit.material import (
    RESIDUAL_ATTRIBUTE_RANGE,
    Material,
    residual_fade,
    residual_weight_for,
)
from brdfedit.solver import default_solver
from brdfedit.space import load_space


def _rms_change(x: np.ndarray, x_source: np.ndarray) -> float:
    values = default_solver().values(np.stack([x, x_source]))
    return float(np.sqrt(np.mean((values[0] - values[1]) ** 2)))


def test_fade_is_smoothstep() -> None:
    # 1 − (3t² − 2t³), clamped: independent values of the cubic.
    assert residual_fade(0.0, 0.25) == 1.0
    assert residual_fade(0.125, 0.25) == pytest.approx(0.5)
    assert residual_fade(0.05, 0.25) == pytest.approx(1 - (3 * 0.2**2 - 2 * 0.2**3))
    assert residual_fade(0.25, 0.25) == 0.0
    assert residual_fade(1.0, 0.25) == 0.0


def test_weight_is_one_at_source_and_flat_there() -> None:
    space = load_space()
    x_source = space.project(nbrdf.preset("gray-plastic")).x
    assert residual_weight_for(x_source, x_source) == 1.0
    direction = np.array([0.3, -0.2, 0.1, 0.4, 0.2])
    direction /= np.linalg.norm(direction)
    losses = [1.0 - residual_weight_for(x_source + t * direction, x_source) for t in (0.004, 0.008)]
    # Quadratic start: doubling a small step about quadruples the loss (the old
    # exp(−d/0.15) doubled it: a first-step jump).
    assert 0.0 < losses[0] < 1e-2
    assert losses[1] / losses[0] == pytest.approx(4.0, rel=0.1)


def test_weight_follows_attribute_change_and_is_monotone() -> None:
    space = load_space()
    x_source = space.project(nbrdf.preset("blue-fabric")).x
    x_other = space.project(nbrdf.preset("chrome")).x
    weights = []
    for t in np.linspace(0.0, 1.0, 21):
        x = x_source + t * (x_other - x_source)
        w = residual_weight_for(x, x_source)
        expected = residual_fade(_rms_change(x, x_source), RESIDUAL_ATTRIBUTE_RANGE)
        assert w == pytest.approx(expected, abs=1e-12)
        weights.append(w)
    # Continuous (no step bigger than the smoothstep's steepest slope allows) and
    # down to 0 at a material this different (attribute RMS > 0.25).
    assert np.max(np.abs(np.diff(weights))) < 0.35
    assert weights[-1] == 0.0


@pytest.mark.parametrize("name", ["gray-plastic", "pushed-blue-fabric", "ggx-rough-gold"])
def test_small_edit_keeps_most_of_the_residual(name: str) -> None:
    table = (
        nbrdf.preset(name) if name in nbrdf.list_materials() else (synthetic.outside_material(name))
    )
    m = Material(source=table, name=name)
    start = m.attributes()["metallic"]
    for delta in (0.05, -0.05):
        target = start + delta
        lo, hi = m.reachable_ranges()["metallic"]
        if not max(lo, 0.0) <= target <= min(hi, 1.0):
            continue
        result = m.edit({"metallic": target})
        assert result.reached["metallic"], result.message
        assert m.residual_weight >= 0.5
        # The colour-only edit keeps it where it is.
        m.shift_ab(2.0, 0.0)
        assert m.residual_weight == pytest.approx(residual_weight_for(m.x, m.x_source))
        m.reset()
        assert m.residual_weight == 1.0
