"""Evaluation and sampling of MERL tables as a BSDF (:mod:`brdfedit.merl_bsdf`), no Mitsuba.

Independent expectations: :func:`render_reference.trilinear_lookup` (numpy) for the
values, a constant table with holes for the hole filling, closed forms of the fraction
of microfacet samples that stay above the horizon for the pdf's integral, and the
Mitsuba scene-file grammar (parsed back with ElementTree) for the XML element.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from brdfedit import merl
from brdfedit.errors import InputError
from brdfedit.merl_bsdf import (
    SamplingLobe,
    TableEvaluator,
    bsdf_xml,
    lobe_from_fit,
    mixture_pdf,
)
from render_reference import probe_table, trilinear_lookup


def _random_directions(rng: np.random.Generator, n: int) -> npt.NDArray[np.float64]:
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2]) + 1e-3
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_values_equal_numpy_trilinear_lookup() -> None:
    table = merl.MerlBRDF.from_rgb(probe_table())
    evaluator = TableEvaluator(table)
    rng = np.random.default_rng(1)
    wi, wo = _random_directions(rng, 400), _random_directions(rng, 400)
    # Near-specular pairs exercise the dense θh bins and the θh = 0 frame.
    wo[:50] = wi[:50] * [-1, -1, 1] + rng.normal(scale=1e-3, size=(50, 3))
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    ref = trilinear_lookup(table.rgb, wi, wo)
    got = np.array([evaluator(tuple(a), tuple(b)) for a, b in zip(wi, wo, strict=True)])
    # The table is float32 (as on the GPU); the reference float64.
    np.testing.assert_allclose(got, ref, rtol=2e-6, atol=1e-7)
    assert evaluator((0.0, 0.6, -0.8), (0.0, 0.0, 1.0)) == (0.0, 0.0, 0.0)
    # Reciprocity: swapping the directions changes nothing.
    for a, b in zip(wi[:20], wo[:20], strict=True):
        np.testing.assert_allclose(evaluator(tuple(a), tuple(b)), evaluator(tuple(b), tuple(a)))


def test_unmeasured_entries_are_filled_not_read() -> None:
    # Constant 0.2 everywhere except a block of unmeasured entries (stored −1).
    rgb = np.full((3, *merl.SHAPE), 0.2)
    valid = np.ones(merl.SHAPE, dtype=bool)
    valid[10:30, 40:70, :] = False
    evaluator = TableEvaluator(merl.MerlBRDF.from_rgb(rgb, valid=valid))
    rng = np.random.default_rng(2)
    for a, b in zip(_random_directions(rng, 200), _random_directions(rng, 200), strict=True):
        np.testing.assert_allclose(evaluator(tuple(a), tuple(b)), 0.2, rtol=1e-6)


def _hemisphere_grid(n_mu: int, n_phi: int) -> tuple[npt.NDArray[np.float64], float]:
    """Midpoint directions in (μ = cosθ, φ) with their equal solid angle dμ·dφ."""
    mu = (np.arange(n_mu) + 0.5) / n_mu
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2.0 * np.pi
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - m**2)
    return np.stack([s * np.cos(p), s * np.sin(p), m], axis=-1), (1.0 / n_mu) * (
        2.0 * np.pi / n_phi
    )


@pytest.mark.parametrize(
    ("distribution", "alpha", "expected_spec_fraction"),
    [
        # At normal incidence the reflection stays above the horizon iff θh < 45°, i.e.
        # tan²θh < 1: P = 1/(1 + α²) for GGX, 1 − exp(−1/α²) for Beckmann.
        ("ggx", 0.5, 1.0 / (1.0 + 0.25)),
        ("beckmann", 0.6, 1.0 - math.exp(-1.0 / 0.36)),
    ],
)
def test_pdf_integrates_to_the_probability_of_a_valid_sample(
    distribution: str, alpha: float, expected_spec_fraction: float
) -> None:
    lobe = SamplingLobe(distribution, alpha, 0.6)
    dirs, d_omega = _hemisphere_grid(400, 200)
    wi = (0.0, 0.0, 1.0)
    total = sum(mixture_pdf(lobe, wi, tuple(d)) for d in dirs.reshape(-1, 3)) * d_omega
    expected = 0.4 + 0.6 * expected_spec_fraction
    assert total == pytest.approx(expected, rel=5e-3)
    # The same fraction, counted from the sampler itself.
    rng = np.random.default_rng(3)
    drawn = [lobe.sample(wi, *u) for u in rng.random((20000, 3))]
    valid = sum(d is not None for d in drawn) / len(drawn)
    assert valid == pytest.approx(expected, abs=0.01)


def test_lobe_parameters_are_checked_and_clamped() -> None:
    assert SamplingLobe("ggx", 5.0, 1.5) == SamplingLobe("ggx", 1.0, 0.98)
    assert SamplingLobe("beckmann", 0.0, -1.0) == SamplingLobe("beckmann", 1e-3, 0.02)
    with pytest.raises(InputError, match="one of ggx, beckmann"):
        SamplingLobe("phong", 0.2, 0.5)
    with pytest.raises(InputError, match="finite"):
        SamplingLobe("ggx", math.nan, 0.5)


def test_lobe_from_fit_shares_the_albedo() -> None:
    from brdfedit.fit import FitResult

    grey = np.full(3, 0.1)
    fit = FitResult("beckmann", grey, np.full(3, 0.3), 0.15, 1.0)
    lobe = lobe_from_fit(fit)
    assert lobe.distribution == "beckmann" and lobe.alpha == pytest.approx(0.15)
    # F0 = 1: the microfacet albedo is ks = 0.3 against ρd = 0.1.
    assert lobe.specular_probability == pytest.approx(0.75)
    matte = lobe_from_fit(FitResult("beckmann", grey, np.zeros(3), 0.15, 1.0))
    assert matte.specular_probability == pytest.approx(0.02)
    # F0 = 0: Schlick's F averages 1/21 over the cosine-weighted hemisphere.
    dielectric = lobe_from_fit(FitResult("ggx", grey, np.full(3, 2.1), 0.2, 0.0))
    assert (dielectric.distribution, dielectric.alpha) == ("ggx", 0.2)
    assert dielectric.specular_probability == pytest.approx(0.5)


def test_bsdf_xml_is_a_mitsuba_bsdf_element(tmp_path: Path) -> None:
    text = bsdf_xml('a "b" & c.binary', SamplingLobe("ggx", 0.25, 0.4), bsdf_id="m1")
    element = ET.fromstring(text)
    assert element.tag == "bsdf" and element.attrib == {"type": "merl", "id": "m1"}
    values = {child.attrib["name"]: (child.tag, child.attrib["value"]) for child in element}
    assert values == {
        "filename": ("string", 'a "b" & c.binary'),
        "distribution": ("string", "ggx"),
        "alpha": ("float", "0.25"),
        "specular_probability": ("float", "0.4"),
    }
    bare = ET.fromstring(bsdf_xml("x.binary"))
    assert [child.attrib["name"] for child in bare] == ["filename"]


def test_table_scene_replaces_the_material_only() -> None:
    from brdfedit.merl_bsdf import table_scene_xml

    scene = (
        '<scene version="3.0.0"><integrator type="direct"/>'
        '<bsdf type="blendbsdf" id="material"><float name="weight" value="0.5"/></bsdf>'
        '<shape type="sphere"><ref id="material"/></shape></scene>'
    )
    text = table_scene_xml(scene, "mat.binary", SamplingLobe("beckmann", 0.1, 0.7))
    assert text.startswith("<!--") and "import brdfedit.mitsuba" in text.splitlines()[0]
    root = ET.fromstring(text)
    assert [child.tag for child in root] == ["integrator", "bsdf", "shape"]
    bsdf = root[1]
    assert bsdf.attrib == {"type": "merl", "id": "material"}
    assert {c.attrib["name"]: c.attrib["value"] for c in bsdf}["filename"] == "mat.binary"
    assert root[2][0].attrib == {"id": "material"}
    with pytest.raises(InputError, match="no top-level <bsdf id='other'>"):
        table_scene_xml(scene, "mat.binary", bsdf_id="other")
