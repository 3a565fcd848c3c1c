"""What the worker hands the viewport for display, and which reconstruction path makes it.

The worker thread publishes a :class:`DisplayTable` per edit. On the CPU path it holds
the texture data, reconstructed in float32 straight into the interleaved RGBA layout
the renderer uploads (no preparation pass); on the GPU path it holds only the
coordinates, and the viewport's compute shader writes the texture
(:mod:`brdfedit.render.gpu_reconstruct`). The path is chosen once at start-up by timing
both on the first material (:func:`choose`), or forced with the environment variable
``BRDFEDIT_RECONSTRUCT=cpu|gpu``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["RECONSTRUCT_ENV", "RING_SIZE", "DisplayMode", "DisplayTable", "choose", "display_table"]

#: Environment variable forcing the display reconstruction path (``cpu``, ``gpu``, ``auto``).
RECONSTRUCT_ENV = "BRDFEDIT_RECONSTRUCT"
_log = logging.getLogger(__name__)
_SHAPE = (90, 90, 180)  # the MERL grid (θh, θd, φd)


@dataclass(frozen=True, eq=False)
class DisplayTable:
    """One state of the material for display.

    Attributes
    ----------
    fast
        The material's :class:`~brdfedit.space.FastReconstructor`.
    lab, weight
        Coordinates (5, 3) and residual share of the state.
    rgba
        Texture data (90, 90, 180, 4) float32 (CPU path), or ``None`` when the GPU is
        to reconstruct it.
    """

    fast: Any
    lab: NDArray[np.float64]
    weight: float
    rgba: NDArray[np.float32] | None

    def planar(self) -> NDArray[np.float32]:
        """The table as (3, 90, 90, 180) float32 (for the CPU preview)."""
        if self.rgba is None:
            return np.asarray(self.fast.table(self.lab, self.weight), dtype=np.float32)
        return np.ascontiguousarray(np.moveaxis(self.rgba[..., :3], -1, 0))


#: Texture-data buffers reused in turn for the edits of a material (no 23 MB allocation
#: per edit). The window uploads the newest published table in the frame that picks it
#: up, milliseconds later, so a buffer is only rewritten after three newer tables were
#: published; the first table of a material (the A/B original) is never reused.
RING_SIZE = 4


@dataclass
class DisplayMode:
    """The path in use: ``gpu`` once :func:`choose` decided (``chosen``) that it is faster."""

    gpu: bool = False
    chosen: bool = False
    reason: str = ""
    _ring: list[NDArray[np.float32]] = field(default_factory=list, repr=False)
    _next: int = 0
    _fast: Any = field(default=None, repr=False)

    def buffer(self, fast: Any) -> NDArray[np.float32] | None:
        """A reusable output for the next table of ``fast``'s material, or ``None`` for
        the first table of a material (a fresh array: it is kept as the original)."""
        if fast is not self._fast:
            self._fast = fast
            return None
        if len(self._ring) < RING_SIZE:
            data = np.empty((*_SHAPE, 4), dtype=np.float32)
            data[..., 3] = 1.0
            self._ring.append(data)
            return data
        data = self._ring[self._next]
        self._next = (self._next + 1) % RING_SIZE
        return data


def display_table(material: Any, mode: DisplayMode) -> DisplayTable:
    """The display state of ``material`` on the path ``mode`` says (worker thread)."""
    fast = material._fast()
    lab = np.array(material.lab, dtype=np.float64)
    weight = float(material.residual_weight)
    rgba = None if mode.gpu else fast.table_rgba(lab, weight, out=mode.buffer(fast))
    return DisplayTable(fast=fast, lab=lab, weight=weight, rgba=rgba)


def choose(ctx: Any, table: DisplayTable, mode: DisplayMode) -> None:
    """Decide the path once (UI thread, owning GL): forced, or the faster of the two."""
    if mode.chosen:
        return
    mode.chosen = True
    forced = os.environ.get(RECONSTRUCT_ENV, "auto").strip().lower()
    from ..render.gpu_reconstruct import choose_path, compute_available

    if forced == "cpu" or ctx is None:
        mode.gpu, mode.reason = False, f"CPU ({RECONSTRUCT_ENV}={forced})"
    elif forced == "gpu" and compute_available(ctx):
        mode.gpu, mode.reason = True, f"GPU ({RECONSTRUCT_ENV}=gpu)"
    else:
        try:
            choice = choose_path(ctx, table.fast, table.lab, table.weight)
        except Exception as exc:  # a driver that fails the compute path: stay on the CPU
            _log.warning("display path: timing failed (%s); using the CPU", exc)
            mode.gpu, mode.reason = False, f"CPU (GPU timing failed: {exc})"
            return
        mode.gpu = choice.gpu
        mode.reason = f"{'GPU' if choice.gpu else 'CPU'}: {choice.reason}"
    _log.info("display reconstruction path: %s", mode.reason)
