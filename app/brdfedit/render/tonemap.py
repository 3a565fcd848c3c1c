"""HDR → display: exposure, tone curve, sRGB encoding (numpy reference of the shader).

``display = srgb(curve(radiance · 2^EV))`` with the curves

- ``linear``: clamp to [0, 1];
- ``filmic``: the ACES fit of Narkowicz (2015), x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14),
  clamped to [0, 1] — a soft shoulder that keeps highlights from clipping.

The shader ``shaders/resolve.frag`` implements the same functions; tests compare them.
The sRGB curve is the core's :func:`brdfedit.colours.encode_srgb` (re-exported here).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ..colours import encode_srgb
from ..errors import InputError

__all__ = ["TONEMAPS", "encode_srgb", "to_display", "to_display_uint8", "tone_curve"]

TONEMAPS: tuple[str, ...] = ("linear", "filmic")


def tone_curve(x: npt.ArrayLike, curve: str = "filmic") -> npt.NDArray[np.float64]:
    """Apply a tone curve to exposed linear values (≥ 0), result in [0, 1]."""
    v = np.maximum(np.asarray(x, dtype=np.float64), 0.0)
    if curve == "linear":
        return np.minimum(v, 1.0)
    if curve == "filmic":
        return np.clip(v * (2.51 * v + 0.03) / (v * (2.43 * v + 0.59) + 0.14), 0.0, 1.0)
    raise InputError(f"tone curve must be one of {TONEMAPS}, got {curve!r}")


def to_display(linear: npt.ArrayLike, exposure: float = 0.0, curve: str = "filmic") -> Any:
    """Linear radiance → display values in [0, 1] (exposure in EV stops)."""
    return encode_srgb(tone_curve(np.asarray(linear, dtype=np.float64) * 2.0**exposure, curve))


def to_display_uint8(
    linear: npt.ArrayLike, exposure: float = 0.0, curve: str = "filmic"
) -> npt.NDArray[np.uint8]:
    """Like :func:`to_display`, quantised to 8 bits (round to nearest)."""
    return np.asarray(np.floor(to_display(linear, exposure, curve) * 255.0 + 0.5), dtype=np.uint8)
