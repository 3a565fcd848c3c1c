"""The core's colour science (brdfedit.colours) against the standards' formulas and
published values: IEC 61966-2-1 (sRGB), CIE 15 (L*a*b*), Sharma et al. 2005 (ΔE2000)."""

from __future__ import annotations

import numpy as np
import pytest

from brdfedit import colours

# IEC 61966-2-1 linear sRGB → XYZ (D65), and the CIE L*a*b* formula, written out here.
_M = np.array(
    [
        [0.4124, 0.3576, 0.1805],
        [0.2126, 0.7152, 0.0722],
        [0.0193, 0.1192, 0.9505],
    ]
)


def _lab_reference(rgb: np.ndarray) -> np.ndarray:
    xyz = rgb @ _M.T
    white = _M.sum(axis=1)
    t = xyz / white
    eps, kappa = (6 / 29) ** 3, (29 / 6) ** 2 / 3
    f = np.where(t > eps, np.cbrt(t), kappa * t + 4 / 29)
    return np.stack(
        [116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])],
        axis=-1,
    )


def _encode_reference(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def test_lab_of_linear_srgb_matches_the_cie_formula() -> None:
    rng = np.random.default_rng(3)
    rgb = np.vstack([rng.uniform(0.0, 1.0, (200, 3)), rng.uniform(0.0, 0.005, (20, 3))])
    # The matrices differ in the 4th decimal between IEC's and colour-science's
    # (derived from the primaries): about 0.05 in a*, b*.
    np.testing.assert_allclose(colours.srgb_to_cielab(rgb), _lab_reference(rgb), atol=0.1)
    # White is neutral (to the rounding of the D65 chromaticity in the matrix).
    white = colours.srgb_to_cielab([1.0, 1.0, 1.0])
    np.testing.assert_allclose(white, [100.0, 0.0, 0.0], atol=0.01)


def test_lab_of_srgb_red_is_the_published_value() -> None:
    # sRGB #FF0000 in CIELab (D65): L* 53.24, a* 80.09, b* 67.20 (e.g. Lindbloom's calculator,
    # whose 4-decimal matrix moves a*, b* by about 0.02).
    np.testing.assert_allclose(
        colours.srgb_to_cielab([1.0, 0.0, 0.0]), [53.24, 80.09, 67.20], atol=0.05
    )
    np.testing.assert_allclose(
        colours.display_srgb_to_cielab(np.array([255, 0, 0], np.uint8)),
        [53.24, 80.09, 67.20],
        atol=0.05,
    )


def test_encoding_is_the_srgb_curve_and_clips() -> None:
    x = np.concatenate([np.linspace(0.0, 0.004, 9), np.linspace(0.004, 1.0, 50)])
    np.testing.assert_allclose(colours.encode_srgb(x), _encode_reference(x), atol=1e-6)
    assert colours.encode_srgb([0.5])[0] == pytest.approx(0.735357, abs=1e-5)
    np.testing.assert_allclose(colours.encode_srgb([-1.0, 2.0]), [0.0, 1.0], atol=1e-12)


def test_display_pixels_decode_with_the_srgb_curve() -> None:
    pixels = np.array([[0, 64, 128], [200, 255, 17]], np.uint8)
    encoded = pixels / 255.0
    linear = np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(
        colours.display_srgb_to_cielab(pixels), _lab_reference(linear), atol=0.1
    )
    # Integers are 8-bit, floats already in [0, 1].
    np.testing.assert_allclose(
        colours.display_srgb_to_cielab(pixels), colours.display_srgb_to_cielab(encoded)
    )


@pytest.mark.parametrize(
    ("lab1", "lab2", "published"),
    [
        # Sharma, Wu and Dalal (2005), test data pairs 1, 2 and 7.
        ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
        ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
        ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
    ],
)
def test_delta_e2000_matches_sharma_pairs(
    lab1: tuple[float, ...], lab2: tuple[float, ...], published: float
) -> None:
    assert float(colours.delta_e2000(lab1, lab2)) == pytest.approx(published, abs=1e-4)
    assert float(colours.delta_e2000(lab2, lab1)) == pytest.approx(published, abs=1e-4)
