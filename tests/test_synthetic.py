"""Synthetic test materials from outside the MERL gamut (brdfedit.synthetic)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from brdfedit import merl, nbrdf, synthetic
from brdfedit.errors import InputError
from brdfedit.hull import load_hull
from brdfedit.space import load_space
from brdfedit.synthetic import Microfacet


@pytest.mark.parametrize("alpha", [0.03, 0.2, 0.6, 1.0])
@pytest.mark.parametrize("ndf", [synthetic.ggx_ndf, synthetic.beckmann_ndf])
def test_ndf_is_normalised(ndf: object, alpha: float) -> None:
    # ∫ D(h) cosθh dωh = 2π ∫_0^1 D(μ) μ dμ over μ = cosθh must be 1.
    def integrand(mu: float) -> float:
        return float(ndf(np.array(mu), alpha)) * mu  # type: ignore[operator]

    value, _ = quad(integrand, 0.0, 1.0, points=[1.0 - alpha**2], limit=400, epsabs=1e-10)
    assert 2 * np.pi * value == pytest.approx(1.0, abs=1e-6)


def _hemisphere(n_theta: int = 200, n_phi: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint quadrature of the hemisphere: directions (N, 3) and solid angles (N,)."""
    dt, dp = (np.pi / 2) / n_theta, 2 * np.pi / n_phi
    t = (np.arange(n_theta) + 0.5) * dt
    p = (np.arange(n_phi) + 0.5) * dp
    tt, pp = np.meshgrid(t, p, indexing="ij")
    dirs = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], axis=-1)
    return dirs.reshape(-1, 3), (np.sin(tt) * dt * dp).reshape(-1)


def test_lambert_table_albedo_equals_parameter() -> None:
    albedo = (0.8, 0.5, 0.2)
    table = synthetic.microfacet_table(Microfacet(diffuse=albedo, lobe_weight=0.0))
    rgb = table.rgb
    above = merl.geometric_mask()
    for c in range(3):
        assert np.allclose(rgb[c][above], albedo[c] / np.pi, rtol=1e-12)
    # Directional albedo ∫ ρ cosθo dωo from the table's own lookup, at two incidences.
    dirs, dw = _hemisphere()
    for theta_i in (0.2, 1.0):
        wi = np.array([np.sin(theta_i), 0.0, np.cos(theta_i)])
        values = merl.lookup(rgb, np.broadcast_to(wi, dirs.shape), dirs)
        estimate = (values * (dirs[:, 2] * dw)[:, None]).sum(axis=0)
        assert np.allclose(estimate, albedo, rtol=2e-3)


def test_table_matches_vector_evaluation_at_reference_angles() -> None:
    params = Microfacet(diffuse=(0.1, 0.2, 0.3), specular=(0.9, 0.6, 0.3), roughness=0.25)
    table = synthetic.microfacet_table(params).rgb
    rng = np.random.default_rng(3)
    idx = rng.integers(0, merl.N_ENTRIES, size=5000)
    th, td, pd = (g.reshape(-1)[idx] for g in merl.reference_grid())
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    expected = synthetic.microfacet_brdf(params, wi, wo)
    got = table.reshape(3, -1)[:, idx].T
    assert np.allclose(got, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("distribution", ["ggx", "beckmann"])
def test_reciprocity_and_mirror_symmetry(distribution: str) -> None:
    params = Microfacet(
        diffuse=(0.2, 0.2, 0.2),
        roughness=0.3,
        distribution=distribution,  # type: ignore[arg-type]
    )
    rng = np.random.default_rng(1)
    wi = rng.normal(size=(2000, 3))
    wo = rng.normal(size=(2000, 3))
    wi[:, 2], wo[:, 2] = np.abs(wi[:, 2]), np.abs(wo[:, 2])
    assert np.allclose(
        synthetic.microfacet_brdf(params, wi, wo), synthetic.microfacet_brdf(params, wo, wi)
    )
    # Bilateral symmetry of the table: φd and π − φd (bins i and 180 − i) agree.
    table = synthetic.microfacet_table(params).stored
    assert np.allclose(table[..., 1:], table[..., :0:-1], rtol=1e-9)


def _visible_share(distribution: str, roughness: float) -> float:
    """Share of ∫ D cosθh dω with θh < 45°: at normal incidence the other half vectors
    reflect below the horizon (closed-form CDFs of tan²θh at 1)."""
    if distribution == "ggx":
        return 1.0 / (1.0 + roughness**2)
    return 1.0 - float(np.exp(-1.0 / roughness**2))


@pytest.mark.parametrize("distribution", ["ggx", "beckmann"])
def test_white_furnace_energy_bounded(distribution: str) -> None:
    # A lobe with F0 = 1 reflects at most all of the light; at normal incidence at most
    # the share of half vectors that reflect above the horizon, and (Smith's G ≥ 0.8
    # there for these roughnesses) not much less.
    n_t, n_p = 400, 90
    u = (np.arange(n_t) + 0.5) / n_t
    th = u**2 * (np.pi / 2)  # dense near the peak
    dth = 2 * u * (np.pi / 2) / n_t
    ph = (np.arange(n_p) + 0.5) * (2 * np.pi / n_p)
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    h = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1)
    dwh = (np.sin(tt) * dth[:, None] * (2 * np.pi / n_p))[..., None]
    for roughness, theta_i in ((0.1, 0.0), (0.5, 0.0), (0.5, 1.2)):
        params = Microfacet(
            specular=(1.0, 1.0, 1.0),
            roughness=roughness,
            distribution=distribution,  # type: ignore[arg-type]
        )
        wi = np.array([np.sin(theta_i), 0.0, np.cos(theta_i)])
        cos_ih = h @ wi
        wo = 2 * cos_ih[..., None] * h - wi
        rho = synthetic.microfacet_brdf(params, np.broadcast_to(wi, wo.shape), wo)
        # dωo = 4 |wo·h| dωh (reflection about h).
        cos_o = np.where(wo[..., 2] > 0, wo[..., 2], 0.0)
        weight = (cos_o * 4 * np.abs(cos_ih))[..., None]
        albedo = float((rho * weight * dwh).sum(axis=(0, 1))[0])
        assert 0.0 < albedo <= 1.0 + 1e-3
        if theta_i == 0.0:
            share = _visible_share(distribution, roughness)
            assert 0.8 * share <= albedo <= share + 1e-3


def test_analytic_tables_finite_and_non_negative() -> None:
    for name in ("ggx-rough-silver", "beckmann-dark-glossy", "ggx-saturated-red-plastic"):
        table = synthetic.outside_material(name)
        assert np.all(np.isfinite(table.stored))
        assert np.all(table.stored >= 0.0)


def test_bad_parameters_and_names_are_refused() -> None:
    with pytest.raises(InputError, match="roughness"):
        Microfacet(roughness=0.0)
    with pytest.raises(InputError, match="diffuse"):
        Microfacet(diffuse=(1.5, 0.0, 0.0))
    with pytest.raises(InputError, match="unknown outside material"):
        synthetic.outside_material("no-such")


@pytest.mark.parametrize(
    "name",
    [
        "ggx-rough-gold",
        "beckmann-saturated-green-plastic",
        "lambert-white",
        "pushed-blue-fabric",
        "blend-pink-fabric-past-black-phenolic",
    ],
)
def test_named_materials_lie_outside_both_hulls(name: str) -> None:
    space = load_space()
    x = space.project(synthetic.outside_material(name)).x
    assert float(synthetic.reference_hull().violation(x)) >= 0.01
    assert float(load_hull().violation(x)) >= 0.01


def test_push_outside_moves_along_a_facet_normal_and_keeps_colour() -> None:
    space = load_space()
    source = nbrdf.preset("gray-plastic")
    before = space.project(source)
    after = space.project(synthetic.push_outside(source, 0.05))
    assert float(synthetic.reference_hull().violation(after.x)) >= 0.05
    move = after.x - before.x
    normals = synthetic.reference_hull().A
    # The move is (nearly) along one outward facet normal.
    assert float(np.max(normals @ move) / np.linalg.norm(move)) > 0.98
    # Detail kept: the source's residual survives (correlation of the residuals).
    r0, r1 = before.residual.reshape(-1), after.residual.reshape(-1)
    assert float(np.corrcoef(r0, r1)[0, 1]) > 0.9


def test_extrapolated_blend_goes_past_b() -> None:
    space = load_space()
    a, b = nbrdf.preset("gray-plastic"), nbrdf.preset("chrome")
    table, t = synthetic.extrapolated_blend(a, b, 0.03)
    assert t > 1.0
    x = space.project(table).x
    assert float(synthetic.reference_hull().violation(x)) >= 0.03
    # Coefficients are linear in z: the blend's L lies on the line A → B (up to the
    # clamp at 0 and the Lab mapping), past B.
    xa, xb = space.project(a).x, space.project(b).x
    along = float((x - xa) @ (xb - xa) / ((xb - xa) @ (xb - xa)))
    assert along > 1.0
