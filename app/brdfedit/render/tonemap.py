"""HDR → display: exposure, tone curve, sRGB encoding (numpy reference of the shader).

``display = srgb(curve(radiance · 2^EV))`` with the curves

- ``linear``: clamp to [0, 1];
- ``filmic``: the ACES fit of Narkowicz (2015), x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14),
  clamped to [0, 1] — a soft shoulder that keeps highlights from clipping.

The shader ``shaders/resolve.frag`` implements the same functions; tests compare them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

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


def encode_srgb(x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The sRGB transfer function (IEC 61966-2-1) on values in [0, 1]."""
    v = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)


def to_display(linear: npt.ArrayLike, exposure: float = 0.0, curve: str = "filmic") -> Any:
    """Linear radiance → display values in [0, 1] (exposure in EV stops)."""
    return encode_srgb(tone_curve(np.asarray(linear, dtype=np.float64) * 2.0**exposure, curve))


def to_display_uint8(
    linear: npt.ArrayLike, exposure: float = 0.0, curve: str = "filmic"
) -> npt.NDArray[np.uint8]:
    """Like :func:`to_display`, quantised to 8 bits (round to nearest)."""
    return np.asarray(np.floor(to_display(linear, exposure, curve) * 255.0 + 0.5), dtype=np.uint8)
