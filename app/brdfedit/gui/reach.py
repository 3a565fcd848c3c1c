"""What an attribute edit may ask for: one rule for the sliders and for the edits.

A material from outside the MERL gamut (DESIGN §5.1) may reach values beyond the MERL
scale [0, 1]: its sliders span the reachable range (:attr:`Snapshot.reachable`), and
:func:`brdfedit.gui.actions.begin_edit` accepts targets over that same span. No imgui
here, so the actions can use it.
"""

from __future__ import annotations

from .worker import Snapshot

__all__ = ["SCALE_TOL", "outside_scale", "slider_range", "target_range"]

#: How far beyond [0, 1] a normalised value must lie to count as off the MERL scale
#: (the round-off of the reachable-range search, about 1e-12, does not).
SCALE_TOL = 5e-4


def outside_scale(value: float) -> bool:
    """Whether a normalised value lies outside the MERL scale [0, 1] (by > SCALE_TOL)."""
    return value < -SCALE_TOL or value > 1.0 + SCALE_TOL


def target_range(snap: Snapshot | None, key: str) -> tuple[float, float]:
    """The targets an edit of attribute ``key`` may ask for: [0, 1], widened to the
    material's reachable range where that lies off the MERL scale."""
    low, high = 0.0, 1.0
    if snap is not None and key in snap.reachable:
        reach_low, reach_high = snap.reachable[key]
        if outside_scale(reach_low):
            low = reach_low
        if outside_scale(reach_high):
            high = reach_high
    return low, high


def slider_range(snap: Snapshot | None, key: str, value: float) -> tuple[float, float]:
    """The slider's span: :func:`target_range`, widened to the shown value when that
    lies off the MERL scale (so the slider can show it)."""
    low, high = target_range(snap, key)
    if outside_scale(value):
        low, high = min(low, value), max(high, value)
    return low, high
