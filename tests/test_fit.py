"""Fits to analytic microfacet models (brdfedit.fit) and the ``fit`` command."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.special import erf

from brdfedit import config, fit, merl
from cli_helpers import run_cli
from render_reference import ggx_table

SMALL = 3000  # entries for the quick fits of the tests


@pytest.fixture()
def cache(tmp_path: Path):
    """A private cache folder for one test."""
    config.set_cache_dir(tmp_path / "cache")
    yield tmp_path / "cache"
    config.set_cache_dir(None)


def _hemisphere(n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    mu = (np.arange(n) + 0.5) / n
    phi = (np.arange(n) + 0.5) / n * 2 * np.pi
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1 - m**2)
    return np.stack([s * np.cos(p), s * np.sin(p), m], -1), m


@pytest.mark.parametrize("model", fit.MODELS)
@pytest.mark.parametrize("alpha", [0.05, 0.3])
def test_distribution_is_normalised(model: str, alpha: float) -> None:
    # ∫ D(h) cosθh dωh = 1 over the hemisphere (midpoint rule in μ = cosθh, fine near 1).
    n = 4000
    mu = 1.0 - ((np.arange(n) + 0.5) / n) ** 3  # dense near the peak
    dmu = np.abs(np.gradient(mu))
    integral = np.sum(fit.distribution(model, mu, alpha) * mu * dmu) * 2 * np.pi
    assert integral == pytest.approx(1.0, rel=2e-3)


def test_beckmann_g1_matches_the_exact_smith_term() -> None:
    # Exact Beckmann Λ(a) = (erf(a) − 1)/2 + exp(−a²)/(2a√π); G1 = 1/(1 + Λ).
    cos_t = np.linspace(0.05, 0.999, 200)
    alpha = 0.4
    a = cos_t / (alpha * np.sqrt(1 - cos_t**2))
    lam = (erf(a) - 1) / 2 + np.exp(-(a**2)) / (2 * a * np.sqrt(np.pi))
    exact = 1 / (1 + lam)
    assert np.max(np.abs(fit.smith_g1("beckmann", cos_t, alpha) - exact)) < 4e-3


def test_ggx_model_matches_the_independent_reference_table() -> None:
    alpha, f0, diffuse = 0.2, 0.35, (0.1, 0.2, 0.3)
    ref = ggx_table(alpha, (f0, f0, f0), diffuse)
    ours = fit.FitResult("ggx", diffuse, (1.0, 1.0, 1.0), alpha, f0).table().rgb
    # The reference clamps cosines at 1e-3: compare where neither direction is that low.
    th, td, pd = merl.reference_grid()
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    mask = (wi[..., 2] > 1e-3) & (wo[..., 2] > 1e-3)
    assert np.allclose(ours[:, mask], ref[:, mask], rtol=1e-9, atol=1e-12)


def test_evaluate_dirs_agrees_with_evaluate_and_is_reciprocal() -> None:
    result = fit.FitResult("beckmann", (0.2, 0.3, 0.4), (0.5, 0.4, 0.3), 0.15, 0.2)
    rng = np.random.default_rng(3)
    th, td, pd = rng.uniform(0, 1.2, 50), rng.uniform(0, 1.2, 50), rng.uniform(0, np.pi, 50)
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    keep = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    a = result.evaluate(th, td, pd)[keep]
    b = result.evaluate_dirs(wi, wo)[keep]
    c = result.evaluate_dirs(wo, wi)[keep]
    assert np.allclose(a, b) and np.allclose(b, c)
    below = result.evaluate_dirs([0.0, 0.6, -0.8], [0.0, 0.0, 1.0])
    assert np.all(below == 0.0)


def test_fit_recovers_ggx_parameters_of_the_reference_table(cache: Path) -> None:
    alpha, f0, diffuse = 0.12, 0.25, (0.15, 0.35, 0.6)
    table = merl.MerlBRDF.from_rgb(ggx_table(alpha, (f0, f0, f0), diffuse))
    result = fit.fit(table, "ggx", n_entries=SMALL)
    assert result.roughness == pytest.approx(alpha, rel=1e-4)
    assert result.f0 == pytest.approx(f0, abs=1e-4)
    assert np.allclose(result.diffuse, diffuse, atol=1e-4)
    assert np.allclose(result.specular, 1.0, rtol=1e-3)
    assert result.relative_error < 1e-4


def test_fit_recovers_beckmann_parameters(cache: Path) -> None:
    truth = fit.FitResult("beckmann", (0.05, 0.1, 0.02), (0.6, 0.5, 0.4), 0.04, 0.7)
    result = fit.fit(truth.table(), "beckmann", n_entries=SMALL)
    assert result.roughness == pytest.approx(truth.roughness, rel=1e-3)
    assert result.f0 == pytest.approx(truth.f0, abs=2e-3)
    assert np.allclose(result.diffuse, truth.diffuse, atol=1e-3)
    assert np.allclose(result.specular, truth.specular, rtol=5e-3)


def test_reported_loss_equals_a_direct_computation(cache: Path) -> None:
    # A table the model cannot represent exactly: GGX data fitted with Beckmann.
    table = merl.MerlBRDF.from_rgb(ggx_table(0.3, (0.05, 0.05, 0.05), (0.3, 0.2, 0.1)))
    result = fit.fit(table, "beckmann", n_entries=SMALL)
    assert result.relative_error > 1e-3
    # Direct: the same subsample, directions from the angles, the docstring's formula.
    index = fit.sample_entries(SMALL)
    th, td, pd = (g.reshape(-1)[index] for g in merl.reference_grid())
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    w = wi[:, 2] * wo[:, 2]
    rho = table.rgb.reshape(3, -1)[:, index].T  # (n, 3)
    model = result.evaluate_dirs(wi, wo)
    total = sum(
        w[e] * (math.pow(model[e, c], 1 / 3) - math.pow(rho[e, c], 1 / 3)) ** 2
        for e in range(len(w))
        for c in range(3)
    )
    loss = total / (3 * w.sum())
    assert result.error == pytest.approx(loss, rel=1e-9)
    scale = np.sum(w[:, None] * np.cbrt(rho) ** 2) / (3 * w.sum())
    assert result.relative_error == pytest.approx(math.sqrt(loss / scale), rel=1e-9)


def test_unmeasured_entries_are_left_out(cache: Path) -> None:
    alpha, f0, diffuse = 0.2, 0.5, (0.3, 0.3, 0.3)
    rgb = ggx_table(alpha, (f0, f0, f0), diffuse)
    valid = np.ones(merl.SHAPE, dtype=bool)
    valid[:, 40:, :] = False  # half the θd range unmeasured ...
    rgb[:, :, 40:, :] = 50.0  # ... and garbage there, which must not matter
    result = fit.fit(merl.MerlBRDF.from_rgb(rgb, valid), "ggx", n_entries=SMALL)
    assert result.roughness == pytest.approx(alpha, rel=1e-3)
    assert result.n_entries < SMALL


def test_fits_are_cached_by_content_and_model(cache: Path) -> None:
    table = merl.MerlBRDF.from_rgb(ggx_table(0.2, (0.1, 0.1, 0.1), (0.2, 0.2, 0.2)))
    first = fit.fit(table, "ggx", n_entries=SMALL)
    files = list((cache / "fits").glob("fit-*.json"))
    assert len(files) == 1
    again = fit.fit(table, "ggx", n_entries=SMALL)
    assert again.to_dict() == first.to_dict()  # read back, timing included
    # Another model or another table is another entry.
    fit.fit(table, "beckmann", n_entries=SMALL)
    other = merl.MerlBRDF.from_rgb(table.rgb * 1.01)
    assert fit.fit_key(other, "ggx", SMALL) != fit.fit_key(table, "ggx", SMALL)
    assert len(list((cache / "fits").glob("fit-*.json"))) == 2
    # A damaged entry is recomputed, not trusted.
    files[0].write_text("{not json")
    assert fit.fit(table, "ggx", n_entries=SMALL).roughness == pytest.approx(first.roughness)


def test_fit_result_round_trips_and_validates() -> None:
    result = fit.FitResult("ggx", (0.1, 0.2, 0.3), (1, 1, 1), 0.1, 0.04, 1e-3, 0.05)
    assert fit.FitResult.from_dict(json.loads(json.dumps(result.to_dict()))).to_dict() == (
        result.to_dict()
    )
    d, s = result.lobe_weights()
    assert d + s == pytest.approx(1.0) and 0 < s < 1
    with pytest.raises(fit.InputError):
        fit.FitResult("phong", (0, 0, 0), (0, 0, 0), 0.1, 0.1)
    with pytest.raises(fit.InputError):
        fit.FitResult("ggx", (0, 0, 0), (0, 0, 0), 0.1, 1.5)


# ---------------------------------------------------------------------------- CLI


def test_cli_fit_json_on_a_file(tmp_path: Path) -> None:
    path = tmp_path / "ggx.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(ggx_table(0.1, (0.2, 0.2, 0.2), (0.3, 0.1, 0.1))))
    proc = run_cli("--cache", str(tmp_path / "c"), "fit", str(path), "--model", "ggx", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["roughness"] == pytest.approx(0.1, rel=1e-3)
    assert data["f0"] == pytest.approx(0.2, abs=1e-3)
    assert data["relative_error"] < 1e-4 and data["seconds"] > 0
    text = run_cli("--cache", str(tmp_path / "c"), "fit", str(path))
    assert text.returncode == 0 and "roughness alpha 0.1000" in text.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("missing.binary",), "missing.binary: bad file"),
        (("{truncated}",), "bad.binary: bad header dimensions"),
        (("{truncated}", "--model", "phong"), "invalid choice"),
        ((), "give IN"),
        (("{truncated}", "--all"), "takes no IN"),
        (("{good}", "--set", "shiny=0.5"), "unknown attribute 'shiny'"),
        (("{good}", "--set", "glossy"), "expected ATTR=VALUE"),
        (("{good}", "--hold", "glossy"), "--hold needs --set"),
    ],
)
def test_cli_fit_bad_input(tmp_path: Path, args: tuple[str, ...], needle: str) -> None:
    bad = tmp_path / "bad.binary"
    bad.write_bytes(b"\x5a\x00\x00\x00" * 3 + b"\x00" * 16)
    good = tmp_path / "good.binary"
    merl.write(good, merl.MerlBRDF.from_rgb(ggx_table(0.2, (0.1, 0.1, 0.1), (0.2, 0.2, 0.2))))
    argv = [a.replace("{truncated}", str(bad)).replace("{good}", str(good)) for a in args]
    proc = run_cli("--cache", str(tmp_path / "c"), "fit", *argv)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1
