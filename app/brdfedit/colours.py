"""The core's colour science in one place, by colour-science (``colour``) but for the
sRGB curve, which is written out.

- :func:`srgb_to_cielab`: CIE L*a*b* (D65) of *linear* sRGB colours, e.g. an albedo
  (:meth:`brdfedit.material.Material.colour`, the colour the a*/b* edits move);
- :func:`encode_srgb`: linear sRGB to display sRGB (the IEC 61966-2-1 curve), for
  swatches;
- :func:`display_srgb_to_cielab`: L*a*b* of *display* sRGB pixels (8-bit or [0, 1]),
  for comparing rendered frames;
- :func:`delta_e2000`: CIE ΔE2000 between L*a*b* colours;
- :data:`LUMINANCE`: the Rec. 709 luminance weights of linear RGB.

colour-science is imported on first use (it takes about a second and warns that
matplotlib is absent, which does not matter here).
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "LUMINANCE",
    "delta_e2000",
    "display_srgb_to_cielab",
    "encode_srgb",
    "srgb_to_cielab",
]

#: Rec. 709 / sRGB luminance weights: Y = 0.2126 R + 0.7152 G + 0.0722 B of linear RGB
#: (read-only: every module shares this one array).
LUMINANCE: npt.NDArray[np.float64] = np.array([0.2126, 0.7152, 0.0722])
LUMINANCE.setflags(write=False)

#: Below this linear value the sRGB curve is the straight line of this slope.
_SRGB_LINEAR_KNEE = 0.0031308
_SRGB_LINEAR_SLOPE = 12.92

#: Largest value of an 8-bit channel: integer pixels are divided by it.
_UINT8_MAX = 255.0


@functools.lru_cache(maxsize=1)
def colour_science() -> Any:
    """The ``colour`` module (imported once, its import-time warnings silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import colour
    return colour


def _srgb_space() -> Any:
    return colour_science().RGB_COLOURSPACES["sRGB"]


def srgb_to_cielab(rgb: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """CIE L*a*b* (D65 white) of linear sRGB colours ``(..., 3)``.

    L* is in [0, 100] for colours in [0, 1]; a*, b* are unbounded. Non-finite or
    negative inputs give what colour-science gives, without warnings.
    """
    space = _srgb_space()
    xyz = np.asarray(rgb, dtype=np.float64) @ np.asarray(space.matrix_RGB_to_XYZ).T
    with np.errstate(invalid="ignore", over="ignore"):
        lab = colour_science().XYZ_to_Lab(xyz, space.whitepoint)
    return np.asarray(lab, dtype=np.float64)


def encode_srgb(rgb: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Display sRGB in [0, 1] of linear sRGB ``(..., 3)`` (clipped to [0, 1] first).

    The IEC 61966-2-1 curve, written out (the same values as colour-science's
    ``cctf_encoding(..., function="sRGB")``, bit for bit, without importing it): this is
    the one sRGB encoder of the package, which :mod:`brdfedit.render.tonemap` and the
    shader ``shaders/resolve.frag`` follow.
    """
    v = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    return np.where(
        v <= _SRGB_LINEAR_KNEE, _SRGB_LINEAR_SLOPE * v, 1.055 * np.power(v, 1 / 2.4) - 0.055
    )


def display_srgb_to_cielab(pixels: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """CIE L*a*b* (D65) of display sRGB pixels ``(..., 3)``: integers are 8-bit
    (0..255), floats in [0, 1]; decoded with the sRGB curve."""
    arr = np.asarray(pixels)
    rgb = arr.astype(np.float64)
    if np.issubdtype(arr.dtype, np.integer):
        rgb = rgb / _UINT8_MAX
    colour = colour_science()
    return np.asarray(colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb)), dtype=np.float64)


def delta_e2000(lab_a: npt.ArrayLike, lab_b: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """CIE ΔE2000 between L*a*b* colours ``(..., 3)`` (shape ``(...)``)."""
    return np.asarray(colour_science().delta_E(lab_a, lab_b, method="CIE 2000"), dtype=np.float64)
