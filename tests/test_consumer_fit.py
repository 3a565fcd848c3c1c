"""Fits of each export target's own BRDF (:mod:`brdfedit.consumer_fit`), on synthetic data.

The data come from independent implementations: glTF 2.0's Appendix B written out here
from the specification's formulas, and Mitsuba 3's own ``roughconductor`` and
``roughplastic`` plugins evaluated through Mitsuba. A fit of data its model can
represent must give the parameters back; the exported Mitsuba element must render as
the fit evaluates.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
import pytest

from brdfedit import consumer_fit, export, fit
from brdfedit.errors import InputError

N_ENTRIES = 3000


def _geo() -> fit.EntrySample:
    return fit.EntrySample.from_index(fit.sample_entries(N_ENTRIES))


def _appendix_b(geo: fit.EntrySample, base: Any, metallic: float, roughness: float) -> Any:
    """glTF 2.0 Appendix B (B.3.5 "Complete model"), written from the specification."""
    a = roughness**2
    nl, nv, nh, vh = geo.cos_i, geo.cos_o, geo.cos_h, geo.cos_d
    d = a * a / (math.pi * ((nh * nh) * (a * a - 1.0) + 1.0) ** 2)
    v = 1.0 / (
        (nl + np.sqrt(a * a + (1 - a * a) * nl * nl))
        * (nv + np.sqrt(a * a + (1 - a * a) * nv * nv))
    )
    specular_brdf = v * d
    out = []
    for c in np.asarray(base, dtype=float):
        f_metal = c + (1 - c) * (1 - vh) ** 5
        metal_brdf = specular_brdf * f_metal
        f_dielectric = 0.04 + (1 - 0.04) * (1 - vh) ** 5
        dielectric_brdf = (1 - f_dielectric) * c / math.pi + f_dielectric * specular_brdf
        out.append((1 - metallic) * dielectric_brdf + metallic * metal_brdf)
    return np.array(out)


@pytest.mark.parametrize(
    ("base", "metallic", "roughness"),
    [((0.9, 0.7, 0.4), 1.0, 0.3), ((0.6, 0.1, 0.1), 0.0, 0.5), ((0.55, 0.55, 0.55), 1.0, 0.12)],
)
def test_gltf_fit_recovers_appendix_b_parameters(
    base: tuple[float, ...], metallic: float, roughness: float
) -> None:
    geo = _geo()
    result = consumer_fit.fit_target(_appendix_b(geo, base, metallic, roughness), geo, "gltf")
    p = result.params
    assert result.plugin == "pbrMetallicRoughness"
    assert p["metallicFactor"] == pytest.approx(metallic, abs=1e-3)
    assert p["baseColorFactor"] == pytest.approx(list(base), abs=2e-3)
    assert p["roughnessFactor"] == pytest.approx(roughness, rel=1e-3)
    assert result.relative_error < 1e-3
    assert export.gltf_material(result)["metallicFactor"] == pytest.approx(metallic, abs=1e-3)


def test_gltf_dark_specular_is_a_dielectric_not_a_metal() -> None:
    # A black plastic whose specular is weaker than glTF's 0.04: the free fit's best is
    # a "metal" of base 0.02, which no metal is; the dielectric must be chosen.
    geo = _geo()
    rho = _appendix_b(geo, (0.02, 0.02, 0.02), 1.0, 0.3) + 0.003 / math.pi
    result = consumer_fit.fit_target(rho, geo, "gltf")
    assert result.params["metallicFactor"] <= 0.2


def _mitsuba() -> Any:
    from consumers import mitsuba_scalar_rgb

    mi = mitsuba_scalar_rgb()
    import brdfedit.mitsuba  # noqa: F401  (registers the plugins, sets the variant)

    return mi


def _mitsuba_values(bsdf_dict: dict[str, Any], geo: fit.EntrySample, n: int) -> Any:
    """f = eval/cosθo of a Mitsuba BSDF at the first ``n`` pairs of ``geo``."""
    mi = _mitsuba()
    bsdf = mi.load_dict(bsdf_dict)
    ctx = mi.BSDFContext()
    th = np.arccos(np.clip(geo.cos_h[:n], -1, 1))
    td = np.arccos(np.clip(geo.cos_d[:n], -1, 1))
    from brdfedit import merl

    index = geo.index[:n] if geo.index is not None else None
    assert index is not None
    _, _, pd = (g.reshape(-1)[index] for g in merl.reference_grid())
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    out = np.zeros((3, n))
    for j in range(n):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*wi[j])
        si.n = mi.Normal3f(0, 0, 1)
        si.sh_frame = mi.Frame3f(si.n)
        value = bsdf.eval(ctx, si, mi.Vector3f(*wo[j]))
        out[:, j] = [float(value[c]) / wo[j][2] for c in range(3)]
    return out


def _subset(geo: fit.EntrySample, n: int) -> fit.EntrySample:
    assert geo.index is not None
    return fit.EntrySample.from_index(geo.index[:n])


def test_roughconductor_fit_recovers_mitsubas_own_plugin() -> None:
    geo = _subset(_geo(), 1500)
    f0 = np.array([0.9, 0.6, 0.3])
    eta = consumer_fit.eta_from_f0(f0)
    rho = _mitsuba_values(
        {
            "type": "roughconductor",
            "distribution": "ggx",
            "alpha": 0.2,
            "eta": {"type": "rgb", "value": eta.tolist()},
            "k": {"type": "rgb", "value": [0.0, 0.0, 0.0]},
        },
        geo,
        geo.n,
    )
    result = consumer_fit.fit_target(rho, geo, "mitsuba")
    assert result.plugin == "roughconductor"
    assert result.params["alpha"] == pytest.approx(0.2, rel=1e-2)
    assert result.params["f0"] == pytest.approx(f0.tolist(), abs=5e-3)
    assert not result.at_bound


def test_roughplastic_fit_recovers_mitsubas_own_plugin() -> None:
    geo = _subset(_geo(), 1500)
    rho = _mitsuba_values(
        {
            "type": "roughplastic",
            "distribution": "ggx",
            "alpha": 0.15,
            "int_ior": 1.6,
            "nonlinear": False,
            "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.3, 0.1]},
        },
        geo,
        geo.n,
    )
    result = consumer_fit.fit_target(rho, geo, "mitsuba")
    p = result.params
    assert result.plugin == "roughplastic" and "diffuse_factor" in p
    assert p["alpha"] == pytest.approx(0.15, rel=2e-2)
    assert p["eta"] == pytest.approx(1.6, rel=2e-2)
    assert p["diffuse_reflectance"] == pytest.approx([0.6, 0.3, 0.1], rel=2e-2)
    assert result.relative_error < 0.01


def test_exported_plugin_renders_as_the_fit_evaluates(tmp_path: Any) -> None:
    """The exported element, loaded by Mitsuba, evaluates to the fitted model's values."""
    mi = _mitsuba()
    geo = _subset(_geo(), 1500)
    rho = _appendix_b(geo, (0.3, 0.2, 0.1), 0.0, 0.4) + _appendix_b(geo, (0.8, 0.5, 0.2), 1.0, 0.2)
    result = consumer_fit.fit_target(rho, geo, "mitsuba")
    element = export.mitsuba_bsdf(result)
    assert element.get("type") == result.plugin
    text = ET.tostring(element, encoding="unicode").replace("<bsdf ", '<bsdf version="3.0.0" ', 1)
    bsdf = mi.load_string(text)
    assert bsdf is not None
    small = _subset(geo, 200)
    from brdfedit import merl

    assert small.index is not None
    th, td, pd = (g.reshape(-1)[small.index] for g in merl.reference_grid())
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    expected = result.values(small)
    ctx = mi.BSDFContext()
    got = np.zeros_like(expected)
    for j in range(small.n):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*wi[j])
        si.n = mi.Normal3f(0, 0, 1)
        si.sh_frame = mi.Frame3f(si.n)
        value = bsdf.eval(ctx, si, mi.Vector3f(*wo[j]))
        got[:, j] = [float(value[c]) / wo[j][2] for c in range(3)]
    keep = expected.mean(axis=0) > 1e-3
    rel = np.abs(got[:, keep] - expected[:, keep]) / expected[:, keep]
    assert float(np.median(rel)) < 0.01


def test_a_parameter_at_its_bound_is_reported() -> None:
    # Lambertian data: roughplastic's specular scale ends at 0, the conductor is far off;
    # glTF's dielectric specular cannot go below 0.04, so a white Lambertian at albedo
    # 1 pins the base colour at its upper bound.
    geo = _geo()
    rho = np.full((3, geo.n), 1.0 / math.pi)
    result = consumer_fit.fit_target(rho, geo, "gltf")
    assert any(v == "upper" for k, v in result.at_bound.items() if k.startswith("baseColor"))
    assert "at its upper bound" in result.bound_note()


def test_round_trip_of_a_consumer_fit() -> None:
    geo = _geo()
    result = consumer_fit.fit_target(_appendix_b(geo, (0.5, 0.4, 0.3), 1.0, 0.3), geo, "mtlx")
    again = consumer_fit.ConsumerFit.from_dict(result.to_dict())
    assert np.allclose(again.values(geo), result.values(geo))
    with pytest.raises(InputError):
        consumer_fit.ConsumerFit.from_dict({"target": "gltf"})


def test_image_comparison_figures() -> None:
    pytest.importorskip("flip_evaluator", reason="flip-evaluator not installed")
    _mitsuba()
    from brdfedit.mitsuba import compare_images

    rng = np.random.default_rng(3)
    table = rng.random((32, 32, 3))
    assert compare_images(table, table) == (0.0, 1.0)
    flip, ratio = compare_images(table, 1.5 * table)
    assert ratio == pytest.approx(1.5) and 0.0 < flip < 1.0
    # A black table (e.g. an all-zero file): FLIP's exposure range comes from the fit's
    # picture instead of aborting, and the energy ratio is infinite.
    flip, ratio = compare_images(np.zeros_like(table), table)
    assert 0.0 < flip <= 1.0 and ratio == math.inf


def test_editor_fitted_view_judges_the_mitsuba_export() -> None:
    """The Fitted-model view's figures are the image-space check of the Mitsuba export."""
    _mitsuba()
    from brdfedit import merl
    from brdfedit import mitsuba as bm
    from brdfedit.gui.fitted import export_check
    from render_reference import ggx_table

    table = merl.MerlBRDF.from_rgb(ggx_table(0.15, (0.1, 0.1, 0.1), (0.4, 0.2, 0.1)))
    shown = export_check(table, "ggx")
    assert shown is not None
    fitted = consumer_fit.consumer_fit(table, "mitsuba", "ggx", use_cache=False)
    check = bm.check_fit(table, fitted)
    assert shown["plugin"] == fitted.plugin
    assert shown["flip"] == pytest.approx(check.flip, abs=1e-6)
    assert shown["energy_ratio"] == pytest.approx(check.energy_ratio, rel=1e-9)
