"""The Mitsuba 3 ``merl`` BSDF plugin (:mod:`brdfedit.mitsuba`), checked by Mitsuba itself.

Expectations are independent of the plugin:

- (the evaluator and the sampling math alone are tested in ``test_merl_bsdf.py``);
- Mitsuba's render of the plugin's sphere under one directional light against
  :func:`render_reference.render_sphere_reference`: median relative error over lit
  pixels ≤ 2 % (the issue's bar; measured ≈ 2e-7 with pixel-centre samples, float32);
- a constant environment (furnace) rendered with Mitsuba's path tracer, i.e. through the
  plugin's sampling and MIS, against the directional albedo integrated in numpy;
- the plugin's sampling through Mitsuba's interface: a χ² test of drawn directions
  against its pdf integrated per bin, and sample weights equal to eval/pdf.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from brdfedit import merl, merl_bsdf
from render_reference import (
    directional_albedo,
    ggx_table,
    ortho_sphere,
    probe_table,
    render_sphere_reference,
)

mi_mod = pytest.importorskip("mitsuba", reason="Mitsuba 3 is not installed (the 'export' extra)")
# Imported plainly: an ImportError inside brdfedit's own plugin is a failure, not a skip.
import brdfedit.mitsuba as bm  # noqa: E402

mi: Any = bm.mi

LIGHT = np.array([0.4, 0.5, 1.0]) / np.linalg.norm([0.4, 0.5, 1.0])
# The bar for the directional-light sphere.
MEDIAN_TOLERANCE = 0.02


def _write(tmp_path: Path, name: str, rgb: npt.ArrayLike, valid: Any = None) -> Path:
    path = tmp_path / f"{name}.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(rgb, valid=valid))
    return path


def _preset_file(tmp_path: Path, name: str) -> Path:
    from brdfedit import nbrdf
    from brdfedit.errors import DatasetError

    try:
        brdf = nbrdf.preset(name)
    except DatasetError as exc:  # no datasets folder: the analytic tables still run
        pytest.skip(f"preset {name} unavailable: {exc}")
    path = tmp_path / f"{name}.binary"
    merl.write(path, brdf)
    return path


def _random_directions(rng: np.random.Generator, n: int) -> npt.NDArray[np.float64]:
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2]) + 1e-3
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("name", ["ggx-0.2", "probe", "gold-metallic-paint"])
def test_directional_light_sphere_matches_numpy_reference(tmp_path: Path, name: str) -> None:
    if name == "gold-metallic-paint":
        path = _preset_file(tmp_path, name)
    else:
        table = (
            ggx_table(0.2, (0.9, 0.6, 0.3), (0.05, 0.05, 0.05))
            if name == "ggx-0.2"
            else (probe_table())
        )
        path = _write(tmp_path, name, table)
    physical = merl.read(path).rgb
    size = 64
    scene = bm.sphere_scene(
        {"type": "merl", "filename": str(path)}, size, light=LIGHT, irradiance=1.5
    )
    img = np.array(mi.render(scene), dtype=np.float64)
    ref, inside, radius = render_sphere_reference(physical, size, LIGHT, 1.5)
    assert np.all(img[~inside] == 0)
    lit = inside & (radius < 0.97) & (ref.mean(axis=-1) > 1e-4)
    rel = np.abs(img[lit] - ref[lit]) / np.maximum(ref[lit], 1e-6)
    assert np.median(rel) <= MEDIAN_TOLERANCE
    assert abs(img[lit].sum() / ref[lit].sum() - 1.0) < 0.01


def test_furnace_through_sampling_equals_directional_albedo(tmp_path: Path) -> None:
    table = ggx_table(0.3, (0.9, 0.7, 0.4), (0.2, 0.2, 0.2))
    path = _write(tmp_path, "ggx-0.3", table)
    size = 24
    scene = bm.sphere_scene(
        {"type": "merl", "filename": str(path)}, size, environment=1.0, samples=64
    )
    img = np.array(mi.render(scene, seed=3), dtype=np.float64)
    normals, inside, radius = ortho_sphere(size)
    theta_o = np.arccos(np.clip(normals[..., 2], 0.0, 1.0))
    grid = np.linspace(0.0, np.radians(89.0), 24)
    albedo = directional_albedo(merl.read(path).rgb, grid)
    ref = np.stack([np.interp(theta_o, grid, albedo[:, c]) for c in range(3)], axis=-1)
    m = inside & (radius < 0.95)
    assert abs(img[m].mean() / ref[m].mean() - 1.0) < 0.02
    assert np.median(np.abs(img[m] - ref[m]) / ref[m]) < 0.05


def _hemisphere_grid(n_mu: int, n_phi: int) -> tuple[npt.NDArray[np.float64], float]:
    """Midpoint directions in (μ = cosθ, φ) with their equal solid angle dμ·dφ."""
    mu = (np.arange(n_mu) + 0.5) / n_mu
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2.0 * np.pi
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - m**2)
    dirs = np.stack([s * np.cos(p), s * np.sin(p), m], axis=-1)
    return dirs, (1.0 / n_mu) * (2.0 * np.pi / n_phi)


def _merl_bsdf(tmp_path: Path, **lobe: Any) -> Any:
    table = ggx_table(0.25, (0.8, 0.6, 0.4), (0.1, 0.2, 0.3))
    path = _write(tmp_path, "ggx-0.25", table)
    return mi.load_dict({"type": "merl", "filename": str(path), **lobe})


def _interaction(wi: npt.NDArray[np.float64]) -> Any:
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(*wi)
    return si


def test_sampled_directions_follow_the_pdf_chi2(tmp_path: Path) -> None:
    from scipy import stats

    bsdf = _merl_bsdf(tmp_path, distribution="ggx", alpha=0.35, specular_probability=0.5)
    ctx = mi.BSDFContext()
    wi = np.array([math.sin(0.6), 0.0, math.cos(0.6)])
    si = _interaction(wi)
    rng = np.random.default_rng(4)
    n = 20000
    u = rng.random((n, 3))
    hits = []
    for s1, s2, s3 in u:
        bs, _ = bsdf.sample(ctx, si, float(s1), mi.Point2f(float(s2), float(s3)))
        if bs.pdf > 0:
            hits.append((bs.wo.x, bs.wo.y, bs.wo.z))
    wo = np.array(hits)
    n_mu, n_phi = 8, 16
    mu_bin = np.minimum((wo[:, 2] * n_mu).astype(int), n_mu - 1)
    phi = np.mod(np.arctan2(wo[:, 1], wo[:, 0]), 2 * np.pi)
    phi_bin = np.minimum((phi / (2 * np.pi) * n_phi).astype(int), n_phi - 1)
    observed = np.zeros((n_mu, n_phi))
    np.add.at(observed, (mu_bin, phi_bin), 1)
    # Expected counts: the pdf integrated over each bin (8×8 midpoints per bin).
    dirs, d_omega = _hemisphere_grid(n_mu * 8, n_phi * 8)
    pdf = np.array([bsdf.pdf(ctx, si, mi.Vector3f(*d)) for d in dirs.reshape(-1, 3)]).reshape(
        n_mu, 8, n_phi, 8
    )
    expected = pdf.sum(axis=(1, 3)) * d_omega * n
    assert abs(observed.sum() / expected.sum() - 1.0) < 0.02  # lost samples match too
    keep = expected > 5
    chi2 = float(np.sum((observed[keep] - expected[keep]) ** 2 / expected[keep]))
    p_value = float(stats.chi2.sf(chi2, int(keep.sum()) - 1))
    assert p_value > 1e-3


def test_sample_weight_is_eval_over_pdf(tmp_path: Path) -> None:
    bsdf = _merl_bsdf(tmp_path)  # lobe fitted to the table
    ctx = mi.BSDFContext()
    rng = np.random.default_rng(5)
    checked = 0
    for wi in _random_directions(rng, 60):
        si = _interaction(wi)
        for s1, s2, s3 in rng.random((10, 3)):
            bs, weight = bsdf.sample(ctx, si, float(s1), mi.Point2f(float(s2), float(s3)))
            if bs.pdf <= 0:
                continue
            value, pdf = bsdf.eval_pdf(ctx, si, bs.wo)
            assert pdf == pytest.approx(bs.pdf, rel=1e-6)
            np.testing.assert_allclose(np.array(weight), np.array(value) / pdf, rtol=1e-5)
            checked += 1
    assert checked > 300


def test_scene_file_parameters_and_relative_filename(tmp_path: Path) -> None:
    _write(tmp_path, "lambert", np.full((3, *merl.SHAPE), 0.5 / np.pi))
    scene_xml = tmp_path / "scene.xml"
    scene_xml.write_text(
        '<scene version="3.0.0">'
        '<bsdf type="merl" id="m"><string name="filename" value="lambert.binary"/>'
        '<string name="distribution" value="beckmann"/><float name="alpha" value="0.2"/>'
        '<float name="specular_probability" value="0.3"/></bsdf>'
        '<shape type="sphere"><ref id="m"/></shape></scene>'
    )
    scene = mi.load_file(str(scene_xml))
    bsdf = scene.shapes()[0].bsdf()
    assert bsdf.lobe == merl_bsdf.SamplingLobe("beckmann", 0.2, 0.3)
    value = bsdf.eval(
        mi.BSDFContext(), _interaction(np.array([0.0, 0.0, 1.0])), mi.Vector3f(0, 0.6, 0.8)
    )
    np.testing.assert_allclose(np.array(value), 0.5 / np.pi * 0.8, rtol=1e-6)


def test_missing_file_and_missing_filename_are_reported(tmp_path: Path) -> None:
    with pytest.raises(Exception, match="no such file"):
        mi.load_dict({"type": "merl", "filename": str(tmp_path / "absent.binary")})
    with pytest.raises(Exception, match="'filename' parameter"):
        mi.load_dict({"type": "merl"})


def test_missing_mitsuba_names_the_extra() -> None:
    code = (
        "import sys; sys.modules['mitsuba'] = None\n"
        "try:\n"
        "    import brdfedit.mitsuba\n"
        "except ImportError as exc:\n"
        "    print(type(exc).__name__, exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    line = out.stdout.strip()
    assert line.startswith("MitsubaUnavailableError") and "'export' extra" in line
    assert "\n" not in line
