"""Small widgets several panels share (imgui, UI thread)."""

from __future__ import annotations

from imgui_bundle import imgui

from . import backend
from .settings import Settings
from .worker import Snapshot

__all__ = ["ATTRIBUTE_COMBO_WIDTH", "attribute_combo", "material_or_notice"]

#: Width of the attribute choosers, pixels.
ATTRIBUTE_COMBO_WIDTH = 180.0


def attribute_combo(settings: Settings, label: str, width: float = ATTRIBUTE_COMBO_WIDTH) -> None:
    """A combo choosing the selected attribute (``settings.attribute``, shared by the
    space view, the sweep and the similar list)."""
    names = [backend.DISPLAY_NAMES[k] for k in backend.ATTRIBUTES]
    current = settings.attribute
    index = backend.ATTRIBUTES.index(current) if current in backend.ATTRIBUTES else 0
    imgui.set_next_item_width(width)
    changed, index = imgui.combo(label, index, names)
    if changed:
        settings.attribute = backend.ATTRIBUTES[index]


def material_or_notice(snap: Snapshot | None) -> Snapshot | None:
    """``snap`` if a material with attributes is shown; else say so in the panel."""
    if snap is None or not snap.attributes:
        imgui.text_disabled("no material")
        return None
    return snap
