"""The one place where the editor meets the core and the renderer.

Everything the window needs from :mod:`brdfedit.material`, :mod:`brdfedit.space`,
:mod:`brdfedit.hull`, :mod:`brdfedit.functionals` and :mod:`brdfedit.render` goes
through the functions here, so a change of those APIs is one edit.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import functionals, merl, nbrdf
from ..errors import BrdfEditError, InputError
from ..gamut import INSIDE_TOL

log = logging.getLogger(__name__)

__all__ = [
    "ATTRIBUTES",
    "DISPLAY_NAMES",
    "TOOLTIPS",
    "CoreModels",
    "attach_context",
    "bring_into_gamut",
    "create_renderer",
    "default_material",
    "describe",
    "describe_context",
    "describe_gamut",
    "edit",
    "history_record",
    "load_core",
    "material_table",
    "open_material",
    "presets",
    "restore_history",
    "saved_message",
    "saved_path_of",
    "set_colour",
    "set_saved_path",
    "source_of",
]

ATTRIBUTES: tuple[str, ...] = functionals.ATTRIBUTES
DISPLAY_NAMES: dict[str, str] = functionals.DISPLAY_NAMES
TOOLTIPS: dict[str, str] = functionals.TOOLTIPS

ProgressFn = Callable[[str, float], None]


@functools.lru_cache(maxsize=1)
def presets() -> tuple[str, ...]:
    """The names of the 100 MERL presets, sorted."""
    return tuple(sorted(nbrdf.list_materials()))


def default_material() -> str:
    """The material the editor opens with when given none."""
    names = presets()
    for preferred in ("blue-fabric", "red-fabric", "gold-metallic-paint"):
        if preferred in names:
            return preferred
    return names[0]


class CoreModels:
    """The hull, the attribute functionals and their normalisation, for the space view.

    Attributes
    ----------
    A, b
        The hull's half-spaces ``A·x ≤ b``.
    vertices
        The hull's vertices ``(n, 5)``.
    """

    def __init__(self) -> None:
        from .. import hull

        self._hull = hull.load_hull()
        self._norm = hull.load_normalisation()
        self._networks = functionals.load_released()
        self.A: NDArray[np.float64] = np.asarray(self._hull.A, dtype=np.float64)
        self.b: NDArray[np.float64] = np.asarray(self._hull.b, dtype=np.float64)
        self.vertices: NDArray[np.float64] = np.asarray(self._hull.vertices, dtype=np.float64)
        self._order = [self._norm.index(a) for a in ATTRIBUTES]

    def attributes(self, x: ArrayLike) -> NDArray[np.float64]:
        """Normalised attribute values ``(..., 14)`` at ``x`` ``(..., 5)``."""
        raw = self._networks.evaluate(np.asarray(x, dtype=np.float64))
        return np.asarray(self._norm.normalise(raw), dtype=np.float64)[..., self._order]

    def attribute(self, x: ArrayLike, key: str) -> NDArray[np.float64]:
        """One normalised attribute ``(...)`` at ``x`` ``(..., 5)``."""
        return self.attributes(x)[..., ATTRIBUTES.index(key)]

    def contains(self, x: ArrayLike, tol: float = INSIDE_TOL) -> bool:
        """Whether ``x`` ``(5,)`` is inside the hull."""
        return bool(np.all(self.A @ np.asarray(x, dtype=np.float64) <= self.b + tol))


def load_core(progress: ProgressFn | None = None) -> CoreModels:
    """Load (or build on first launch, reporting progress) the space and the models."""
    from .. import space

    space.load_space(progress=progress)
    return CoreModels()


def open_material(source: str | os.PathLike[str]) -> Any:
    """Open a MERL file or a preset as an editable :class:`brdfedit.material.Material`.

    The returned material remembers where it came from in ``gui_source``.

    Raises
    ------
    InputError
        If ``source`` is neither an existing file nor a preset name.
    """
    from ..material import Material

    text = os.fspath(source)
    if not os.path.exists(text) and text not in presets():
        raise InputError(f"{text}: no such file or preset")
    material = Material.open(text)
    # Where it came from, for the recent list and the autosave (a MerlBRDF has no name).
    material.gui_source = os.path.abspath(text) if os.path.exists(text) else text  # type: ignore[attr-defined]
    return material


def source_of(material: Any) -> str:
    """The path or preset name the material was opened from."""
    return str(getattr(material, "gui_source", "") or "")


def saved_path_of(material: Any) -> str | None:
    """Where the editor last saved the material (``None``: not saved since opened).

    Kept on the material, which the worker owns: the one record of it, which the
    autosave (worker thread) reads and snapshots carry to the window.
    """
    path = getattr(material, "gui_saved_path", None)
    return path if isinstance(path, str) else None


def set_saved_path(material: Any, path: str | None) -> None:
    """Remember where the material was saved (worker thread, from a job)."""
    material.gui_saved_path = path


def _name_of(material: Any) -> str:
    return str(getattr(material, "name", "") or "untitled")


def describe(material: Any) -> dict[str, Any]:
    """The snapshot fields of a material (called on the worker thread)."""
    history = material.history
    return {
        "name": _name_of(material),
        "source": source_of(material),
        "x": np.asarray(material.x, dtype=np.float64).copy(),
        "lab": np.asarray(material.lab, dtype=np.float64).copy(),
        "attributes": {k: float(v) for k, v in material.attributes().items()},
        "can_undo": bool(material.can_undo),
        "can_redo": bool(material.can_redo),
        "dirty": bool(material.dirty),
        "history": tuple(str(e.label) for e in history),
        "history_index": int(material.history_index),
        "colour": np.asarray(material.colour(), dtype=np.float64).copy(),
        "swatch": tuple(float(c) for c in material.swatch_srgb()),
        "saved_path": saved_path_of(material),
        "intervals": _intervals_of(material),
        **describe_gamut(material),
    }


def _intervals_of(material: Any) -> dict[str, tuple[float, float]]:
    """The attributes' 90 % prediction intervals (normalised); empty without the study data."""
    try:
        return dict(material.attribute_intervals())
    except (BrdfEditError, OSError, AttributeError) as exc:
        log.info("no attribute intervals: %s", exc)
        return {}


def describe_gamut(material: Any) -> dict[str, Any]:
    """Where the material stands against the MERL gamut (snapshot fields, worker thread).

    The edit hull and the reachable ranges are cached by the material; the current
    state's distance costs a small QP only when it lies outside the MERL hull.
    """
    return {
        "gamut_distance": float(material.gamut_distance),
        "merl_distance": float(material.distance_to_merl_gamut()),
        "reachable": {
            k: (float(lo), float(hi)) for k, (lo, hi) in material.reachable_ranges().items()
        },
        "edit_hull": material.edit_hull,
    }


def bring_into_gamut(material: Any, keep: Sequence[str] | str | None) -> str:
    """Map the current state into the MERL hull keeping ``keep`` (worker thread).

    Returns the message for the status bar (which kept attributes were held).
    """
    result = material.bring_into_gamut(keep)
    if not result.moved:
        return "already inside the MERL gamut"
    # The result is the saved file's read-back (Material.bring_into_gamut): what was
    # kept and what not, as the file will show them.
    return f"into the MERL gamut (moved {result.distance:.3f} in x): {result.message}"


#: Attribute differences below this do not show at the sliders' 3 decimals.
_SHOWN = 5e-4


def saved_message(material: Any, target: str) -> str:
    """The status line after :meth:`Material.save` (worker thread): where, and what
    re-opening the file reads where that differs from the state shown (the written
    table's own projection, :meth:`Material.saved_info`)."""
    saved = material.saved_info()["attributes"]
    shown = material.attributes()
    moved = [k for k in ATTRIBUTES if abs(saved[k] - shown[k]) >= _SHOWN]
    if not moved:
        return f"saved {target}; re-opened, it reads every attribute as shown"
    reads = ", ".join(f"{DISPLAY_NAMES[k]} {saved[k]:.3f} (shown {shown[k]:.3f})" for k in moved)
    return f"saved {target}; re-opened, it reads {reads}"


def material_table(material: Any) -> NDArray[np.float32]:
    """The material's physical table ``(3, 90, 90, 180)`` float32 (worker thread)."""
    return np.asarray(material.rgb_table(), dtype=np.float32)


def edit(
    material: Any,
    targets: dict[str, float],
    hold: Sequence[str],
    others: str = "free",
    colour: str = "follow",
) -> dict[str, Any]:
    """Run one attribute edit; returns the snapshot fields it decides (``others`` and
    ``colour`` as for :meth:`brdfedit.material.Material.edit`)."""
    result = material.edit(dict(targets), hold=tuple(hold), others=others, colour=colour)
    reached = dict(getattr(result, "reached", {}) or {})
    unreachable = tuple(k for k, ok in reached.items() if not ok)
    return {
        "message": str(getattr(result, "message", "") or ""),
        "unreachable": unreachable,
        "inside_hull": bool(getattr(result, "inside_hull", True)),
        "stopped_local": bool(getattr(result, "stopped_local", False)),
        "solve_ms": float(getattr(result, "solve_ms", float("nan"))),
        "others_moved": dict(getattr(result, "others_moved", {}) or {}),
    }


def set_colour(material: Any, channel: str, value: float) -> None:
    """Set the albedo colour's ``"a"``, ``"b"`` (CIELab a*, b*) or ``"chroma"`` (C*).

    Acts on the current state: a*/b* by :meth:`Material.shift_ab` with the difference,
    C* by :meth:`Material.set_chroma` with the ratio (lightness and attributes kept).
    """
    lab = np.asarray(material.colour(), dtype=np.float64)
    if channel == "a":
        material.shift_ab(float(value) - lab[1], 0.0)
    elif channel == "b":
        material.shift_ab(0.0, float(value) - lab[2])
    elif channel == "chroma":
        current = float(np.hypot(lab[1], lab[2]))
        material.set_chroma(max(float(value), 0.0) / current if current > 1e-6 else 1.0)
    else:
        raise InputError(f"unknown colour control {channel!r}")


def history_record(material: Any) -> dict[str, Any]:
    """The material's history as plain data (for the autosave)."""
    return dict(material.history_dict())


def restore_history(material: Any, record: dict[str, Any]) -> None:
    """Put a recovered history back into a freshly opened material."""
    material.restore_history(record)


def create_renderer(ctx: Any, size: tuple[int, int]) -> Any:
    """The moderngl renderer drawing into ``ctx`` (the window's context)."""
    from ..render import Renderer

    return Renderer(ctx, size)


def describe_context(ctx: Any) -> str:
    """One line naming the GL renderer and version (call on the context's thread)."""
    from ..render.context import describe

    return str(describe(ctx))


def attach_context() -> Any:
    """Wrap the window's current OpenGL context for moderngl (needs GL 3.3+)."""
    from ..render import attach_current_context

    return attach_current_context()


def lookup_preview(rgb: NDArray[np.float32], size: int = 96) -> NDArray[np.uint8]:
    """A small CPU-shaded sphere (head light), for when no GL renderer is available.

    Parameters
    ----------
    rgb
        Physical table ``(3, 90, 90, 180)``.
    size
        Image side in pixels.

    Returns
    -------
    ndarray
        ``(size, size, 4)`` sRGB uint8 image, first row at the top.
    """
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    xx, yy = np.meshgrid(c, -c)
    r2 = xx * xx + yy * yy
    inside = r2 < 1.0
    n = np.stack([xx, yy, np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))], axis=-1)
    light = np.array([0.4, 0.5, 0.77])
    light /= np.linalg.norm(light)
    view = np.broadcast_to(np.array([0.0, 0.0, 1.0]), n.shape)
    # Local frame with the normal as +z.
    t = np.cross(n, np.array([0.0, 1.0, 0.0]))
    t /= np.linalg.norm(t, axis=-1, keepdims=True) + 1e-12
    bt = np.cross(n, t)
    wi = np.stack([(light * t).sum(-1), (light * bt).sum(-1), (light * n).sum(-1)], -1)
    wo = np.stack([(view * t).sum(-1), (view * bt).sum(-1), (view * n).sum(-1)], -1)
    value = merl.lookup(np.asarray(rgb, dtype=np.float64), wi, wo)
    radiance = np.clip(value, 0.0, None) * np.clip(wi[..., 2:3], 0.0, None) * 3.0
    from ..render.tonemap import encode_srgb  # the one sRGB curve of the renderer

    srgb = encode_srgb(radiance)
    image = np.zeros((size, size, 4), dtype=np.uint8)
    image[..., :3] = np.clip(srgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
    image[..., 3] = 255
    image[~inside] = (30, 30, 34, 255)
    return image
