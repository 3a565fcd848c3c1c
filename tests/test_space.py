"""The PCA control space: Lab transform, build, alignment, projection, reconstruction."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

from brdfedit import config, merl, nbrdf, space
from brdfedit.space import Space

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import colour


@pytest.fixture(scope="module")
def built() -> Space:
    return space.load_space()


# --------------------------------------------------------------------- Lab


def test_lab_matches_colour_science_above_the_knee() -> None:
    # The authors' matrix is sRGB's; with t above 0.008856 both use the cube root.
    rng = np.random.default_rng(1)
    rgb = rng.uniform(0.05, 1.0, size=(200, 3))
    white_xy = colour.XYZ_to_xy(space.WHITE_XYZ)
    xyz = rgb @ space.RGB_TO_XYZ.T
    expected = colour.XYZ_to_Lab(xyz, white_xy)
    assert np.allclose(space.rgb_to_lab(rgb), expected, atol=1e-6)


def test_lab_linear_branch_and_negative_values() -> None:
    rgb = np.array([[-0.3, -0.2, -0.1], [0.001, 0.002, 0.0005]])
    xyz = rgb @ space.RGB_TO_XYZ.T / space.WHITE_XYZ
    f = 7.787 * xyz + 16 / 116  # all below the knee
    expected = np.stack(
        [116 * f[:, 1] - 16, 500 * (f[:, 0] - f[:, 1]), 200 * (f[:, 1] - f[:, 2])], axis=-1
    )
    assert np.allclose(space.rgb_to_lab(rgb), expected, atol=1e-9)


def test_lab_inverse_round_trip_nd() -> None:
    rng = np.random.default_rng(2)
    rgb = rng.normal(0, 0.5, size=(4, 5, 3))
    assert np.allclose(space.lab_to_rgb(space.rgb_to_lab(rgb)), rgb, atol=1e-12)


def test_lab_nan_propagates() -> None:
    out = space.rgb_to_lab(np.array([np.nan, 0.2, 0.3]))
    assert np.isnan(out).any()


# -------------------------------------------------------------------- build


def test_space_shape_and_pca_properties(built: Space) -> None:
    assert built.n_entries == 1_111_432  # DESIGN §3
    assert built.basis.shape == (1_111_432, 5)
    ev = built.explained_variance
    assert np.all(np.diff(ev) < 0) and 0.95 < ev.sum() < 1.0
    # Training coefficients have unit norm per component over the 300 observations.
    alpha = built.training_alpha.reshape(300, 5)
    assert np.allclose(np.linalg.norm(alpha, axis=0), 1.0, atol=1e-9)
    # Columns of Q are orthogonal with squared norms = squared singular values.
    gram = built.basis.T @ built.basis
    sv = built.singular_values[:5]
    assert np.allclose(gram / np.outer(sv, sv), np.eye(5), atol=1e-6)


def test_median_reference_recomputed_at_sample_entries(built: Space) -> None:
    rng = np.random.default_rng(3)
    pick = np.sort(rng.choice(built.n_entries, size=50, replace=False))
    entries = np.zeros(merl.N_ENTRIES, dtype=bool)
    entries[np.flatnonzero(built.mask.reshape(-1))[pick]] = True
    w = merl.cosine_weights().reshape(-1)[entries]
    obs = []
    for name in nbrdf.list_materials():
        rho = np.maximum(nbrdf.tabulate(name, entries.reshape(merl.SHAPE)), 0.0)
        obs.append(rho * w)
    expected = np.median(np.concatenate(obs, axis=0), axis=0)
    assert np.allclose(built.median[pick], expected, rtol=1e-5)


def test_alignment_meets_the_issue_bars(built: Space) -> None:
    # R² recomputed here from the published coordinates, not the build's own figure.
    names, published = space.published_merl_coordinates()
    index = {n: i for i, n in enumerate(built.training_names)}
    ours = built.alpha_to_lab(built.training_alpha[[index[n] for n in names]])[:, :, 0]
    ss_res = ((ours - published) ** 2).sum(axis=0)
    ss_tot = ((published - published.mean(axis=0)) ** 2).sum(axis=0)
    r2 = 1.0 - ss_res / ss_tot
    for value, bar in zip(r2, (0.998, 0.999, 0.995, 0.99, 0.96), strict=True):
        assert value >= bar


def test_published_coordinates_recovered(built: Space) -> None:
    names, published = space.published_merl_coordinates()
    assert len(names) == 94
    index = {n: i for i, n in enumerate(built.training_names)}
    lab = built.alpha_to_lab(built.training_alpha[[index[n] for n in names]])
    rmse = np.sqrt(((lab[:, :, 0] - published) ** 2).mean(axis=0))
    # In-sample fit; the published L spread is about 40 per component.
    assert np.all(rmse < np.array([2.5, 1.5, 3.0, 4.0, 10.0]))


def test_projection_of_a_training_material_matches_its_coefficients(built: Space) -> None:
    name = "gray-plastic"
    table = nbrdf.preset(name)
    proj = built.project(table)
    i = built.training_names.index(name)
    expected = built.alpha_to_lab(built.training_alpha[i])
    # The Tikhonov damping (η = 40) is tiny next to the singular values.
    assert np.allclose(proj.lab, expected, atol=0.05)


# ------------------------------------------------------------ round trips


@pytest.fixture(scope="module")
def holey_table() -> merl.MerlBRDF:
    table = nbrdf.preset("blue-metallic-paint2")
    stored = table.stored.copy()
    rng = np.random.default_rng(4)
    holes = rng.random(merl.SHAPE) < 0.05
    stored[:, holes] = -1.0
    return merl.MerlBRDF(stored=stored)


def test_unedited_round_trip_is_lossless(built: Space, holey_table: merl.MerlBRDF) -> None:
    proj = built.project(holey_table)
    back = built.reconstruct(proj.lab, proj, carry=holey_table)
    valid = holey_table.valid
    a, b = holey_table.rgb[:, valid], back.rgb[:, valid]
    assert np.max(np.abs(b - a) / np.abs(a)) <= 1e-6
    assert np.all(back.stored[:, ~valid] < 0)  # unmeasured stays unmeasured


def test_reconstruction_without_residual_is_the_plain_formula(
    built: Space, holey_table: merl.MerlBRDF
) -> None:
    proj = built.project(holey_table)
    alpha = built.lab_to_alpha(proj.lab)
    z = alpha @ built.basis.T + built.mean
    expected = np.maximum(
        (np.exp(z) * (built.median + space.EPSILON) - space.EPSILON) / built.weights, 0
    )
    got = built.reconstruct_entries(proj.lab, proj, residual_weight=0.0)
    # Both forms carry the rounding of ε/w (large where w is tiny) in absolute terms.
    bound = 1e-9 * (expected + space.EPSILON / built.weights)
    assert np.all(np.abs(got - expected) <= bound)
    assert np.all(np.abs(built.reconstruct_entries(proj.lab) - expected) <= bound)


def test_residual_is_what_five_components_miss(built: Space, holey_table: merl.MerlBRDF) -> None:
    proj = built.project(holey_table)
    rho = holey_table.rgb.reshape(3, -1)[:, built.mask.reshape(-1)]
    z = np.log((np.maximum(rho, 0) * built.weights + space.EPSILON) / (built.median + 1e-3))
    z_hat = built.lab_to_alpha(proj.lab) @ built.basis.T + built.mean
    valid = proj.valid
    assert np.allclose(proj.residual[:, valid], (z - z_hat)[:, valid], atol=1e-8)
    assert np.all(proj.residual[:, ~valid] == 0)


def test_fast_reconstructor_agrees_with_float64(built: Space) -> None:
    table = nbrdf.preset("red-fabric")
    proj = built.project(table)
    lab = proj.lab.copy()
    lab[:, 0] += np.array([4.0, -3.0, 2.0, 1.0, -1.0])
    fast = built.fast_reconstructor(proj).table(lab, residual_weight=0.5)
    exact = built.reconstruct(lab, proj, residual_weight=0.5).rgb
    m = built.mask
    # float32 precision on the log-domain scale (ρ + ε/w), as for display.
    bound = 4e-6 * (exact[:, m] + space.EPSILON / built.weights)
    assert np.all(np.abs(fast[:, m] - exact[:, m]) <= bound)
    pos = exact[:, m] > 0
    assert np.median(np.abs(fast[:, m] - exact[:, m])[pos] / exact[:, m][pos]) < 1e-6
    plain = built.fast_reconstructor().table(lab)
    exact_plain = built.reconstruct(lab).rgb[:, m]
    bound = 4e-6 * (exact_plain + space.EPSILON / built.weights)
    assert np.all(np.abs(plain[:, m] - exact_plain) <= bound)


def test_albedo_of_a_lambertian_table(built: Space) -> None:
    albedo = np.array([0.2, 0.5, 0.8])
    rgb = np.broadcast_to((albedo / np.pi)[:, None, None, None], (3, *merl.SHAPE))
    table = merl.MerlBRDF.from_rgb(rgb)
    proj = built.project(table)
    # With the full residual the table is rebuilt exactly, so this is the quadrature.
    got = built.albedo(proj.lab, proj)
    assert np.allclose(got, albedo, rtol=0.02)


def test_project_rejects_a_table_with_no_measurements(built: Space) -> None:
    from brdfedit.errors import InputError

    table = merl.MerlBRDF(stored=-np.ones((3, *merl.SHAPE)))
    with pytest.raises(InputError, match="too few measured entries"):
        built.project(table)


# ------------------------------------------------------------------- cache


def test_cache_key_follows_the_inputs(tmp_path: os.PathLike[str]) -> None:
    src = config.datasets_dir()
    dst = os.path.join(tmp_path, "datasets")
    os.makedirs(os.path.join(dst, "serrano2016"))
    os.symlink(src / "merl_nbrdf", os.path.join(dst, "merl_nbrdf"))
    proj_dst = os.path.join(dst, "serrano2016", "projections_Lab")
    os.makedirs(proj_dst)
    for p in (src / "serrano2016" / "projections_Lab").glob("* _5PCs.mat"):
        os.symlink(p, os.path.join(proj_dst, p.name))
    key = space.space_cache_key()
    config.set_datasets_dir(dst)
    try:
        assert space.space_cache_key() == key
        victim = os.path.join(proj_dst, "gray-plastic _5PCs.mat")
        data = open(victim, "rb").read()
        os.unlink(victim)
        with open(victim, "wb") as fh:
            fh.write(data + b"\0")
        assert space.space_cache_key() != key
    finally:
        config.set_datasets_dir(None)


def test_cached_space_is_loaded_not_rebuilt(built: Space, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(space, "_LOADED", {})
    key = space.space_cache_key()
    # The key hashes build_space's source, so pin it before replacing the function.
    monkeypatch.setattr(space, "space_cache_key", lambda: key)

    def fail(*args: object, **kwargs: object) -> Space:
        raise AssertionError("rebuilt although cached")

    monkeypatch.setattr(space, "build_space", fail)
    again = space.load_space()
    assert np.array_equal(again.basis, built.basis)
    assert again.report["alignment_r2"] == built.report["alignment_r2"]


def test_space_report_command(built: Space, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from brdfedit.cli import main

    assert main(["space", "report", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["valid_entries"] == 1_111_432
    assert len(report["explained_variance"]) == 5 and len(report["loo_L_rmse"]) == 5
    for value, bar in zip(report["alignment_r2"], (0.998, 0.999, 0.995, 0.99, 0.96), strict=True):
        assert value >= bar
    agreement = report["attribute_agreement"]
    assert agreement["pairs"] == 94 * 14 and agreement["p95"] <= 0.02
    assert agreement["mean"] <= agreement["p95"] <= agreement["max"]
    err = report["five_component_error"]
    # Recomputed here with the plain formula ρ = (e^z·(m + ε) − ε)/w, z = Q·α + mean, on
    # a coarser subsample of entries of all 100 materials.
    built = space.load_space()
    pick = np.arange(0, built.n_entries, 997)
    entries = np.zeros(merl.N_ENTRIES, dtype=bool)
    entries[np.flatnonzero(built.mask.reshape(-1))[pick]] = True
    alpha = built.training_alpha.reshape(len(built.training_names), 3, -1)
    q, mean = built.basis[pick], built.mean[pick]
    m, w = built.median[pick], built.weights[pick]
    rel = []
    for i, name in enumerate(built.training_names):
        rho = np.maximum(nbrdf.tabulate(name, entries.reshape(merl.SHAPE)), 0.0)
        z = alpha[i] @ q.T + mean
        rho_hat = np.maximum((np.exp(z) * (m + space.EPSILON) - space.EPSILON) / w, 0.0)
        ok = rho > 0
        rel.append(np.abs(rho_hat - rho)[ok] / rho[ok])
    ours = float(np.median(np.concatenate(rel)))
    assert abs(err["median_relative"] - ours) <= 0.02, (err, ours)
    assert 0.02 <= ours <= 0.25  # five components miss detail (about 10 %), not all of it
    assert err["median_relative"] < err["p95_relative"]
    assert report["build_seconds"] > 0
