"""Tests of brdfedit.functionals: released networks, evaluation, gradients, training."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from brdfedit import config, functionals
from brdfedit.errors import DatasetError, InputError
from brdfedit.functionals import ATTRIBUTES, RBFNetworks, RbfRecipe


@pytest.fixture(scope="module")
def released() -> RBFNetworks:
    return functionals.load_released()


@pytest.fixture(scope="module")
def final_mtx() -> np.ndarray:
    return np.asarray(scipy.io.loadmat(config.serrano_dir() / "_final_mtx.mat")["MTX"])


def reference_evaluate(net: RBFNetworks, x: np.ndarray) -> np.ndarray:
    """Straightforward loops over points, networks and centres (no stabilisation)."""
    x = np.atleast_2d(x)
    out = np.zeros((len(x), net.n_networks))
    for p in range(len(x)):
        for m in range(net.n_networks):
            g = [
                math.exp(
                    -net.betas[m, i] * sum((x[p, d] - net.centers[m, i, d]) ** 2 for d in range(5))
                )
                for i in range(net.n_centers)
            ]
            total = sum(g)
            out[p, m] = net.theta[m, 0] + sum(
                net.theta[m, i + 1] * g[i] / total for i in range(net.n_centers)
            )
    return out


def random_network(rng: np.random.Generator, m: int = 3, k: int = 6) -> RBFNetworks:
    return RBFNetworks(
        centers=rng.normal(scale=0.5, size=(m, k, 5)),
        betas=rng.uniform(0.5, 4.0, size=(m, k)),
        theta=rng.normal(size=(m, k + 1)),
    )


def test_attribute_tables_match_file() -> None:
    keys = (config.serrano_dir() / "attributes.txt").read_text().split()
    assert tuple(keys) == ATTRIBUTES
    assert set(functionals.DISPLAY_NAMES) == set(ATTRIBUTES)
    assert set(functionals.TOOLTIPS) == set(ATTRIBUTES)
    assert functionals.DISPLAY_NAMES["refsharp"] == "Sharpness of reflections"
    assert all(t and "\n" not in t for t in functionals.TOOLTIPS.values())


def test_attribute_index() -> None:
    assert functionals.attribute_index("metallic") == 2
    assert functionals.attribute_index(13) == 13
    with pytest.raises(InputError):
        functionals.attribute_index("shiny")
    with pytest.raises(InputError):
        functionals.attribute_index(14)


def test_released_shapes_and_betas(released: RBFNetworks) -> None:
    assert released.centers.shape == (14, 10, 5)
    assert released.betas.shape == (14, 10)
    assert released.theta.shape == (14, 11)
    # Each file's betas equal 1/(2 sigma^2) for the sigma it stores.
    for path in sorted((config.serrano_dir() / "trained_RBF").glob("RBFN_att_*.mat")):
        data = scipy.io.loadmat(path)
        sigma = float(data["sigma"].item())
        np.testing.assert_allclose(data["betas"].ravel(), 1.0 / (2.0 * sigma**2), rtol=1e-12)
    assert not released.theta.flags.writeable


def test_evaluate_matches_loop_reference(released: RBFNetworks) -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(-1.2, 0.5, size=(7, 5))
    np.testing.assert_allclose(
        released.evaluate(x), reference_evaluate(released, x), rtol=1e-9, atol=1e-9
    )
    net = random_network(rng)
    np.testing.assert_allclose(net.evaluate(x), reference_evaluate(net, x), rtol=1e-12, atol=1e-12)


def test_released_training_mse(released: RBFNetworks, final_mtx: np.ndarray) -> None:
    assert final_mtx.shape == (346, 19)
    scores, x = final_mtx[:, :14], final_mtx[:, 14:]
    mse = np.mean((released.evaluate(x) - scores) ** 2, axis=0)
    # Published: "training MSE 0.010-0.027, mean 0.017"; DESIGN: mean 0.0172 at 4 decimals.
    assert round(float(mse.mean()), 4) == 0.0172
    # The published range has three decimals.
    assert np.all((np.round(mse, 3) >= 0.010) & (np.round(mse, 3) <= 0.027)), mse


def test_nd_shapes_and_single_point(released: RBFNetworks) -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(-1.0, 0.4, size=(2, 3, 5))
    values = released.evaluate(x)
    grads = released.gradient(x)
    assert values.shape == (2, 3, 14)
    assert grads.shape == (2, 3, 14, 5)
    flat = released.evaluate(x.reshape(6, 5)).reshape(2, 3, 14)
    np.testing.assert_array_equal(values, flat)
    assert released.evaluate(x[0, 0]).shape == (14,)
    for j in (0, 5, 13):
        # thetas ~1e4 cancel to values ~1: summation order changes the last ~4 digits.
        assert released.evaluate_one(x[1, 2], j) == pytest.approx(values[1, 2, j], abs=1e-10)
        value, grad = released.value_and_gradient_one(x[1, 2], j)
        assert value == pytest.approx(values[1, 2, j], abs=1e-10)
        np.testing.assert_allclose(grad, grads[1, 2, j], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(released.gradient_one(x, j), grads[..., j, :], rtol=1e-12)
        np.testing.assert_allclose(released.evaluate_one(x, j), values[..., j], rtol=1e-12)
    with pytest.raises(InputError):
        released.evaluate(np.zeros((3, 4)))


def central_differences(net: RBFNetworks, x: np.ndarray, h: float) -> np.ndarray:
    cols = []
    for d in range(5):
        step = np.zeros(5)
        step[d] = h
        cols.append((net.evaluate(x + step) - net.evaluate(x - step)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_gradient_matches_finite_differences(released: RBFNetworks) -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(-1.2, 0.5, size=(20, 5))
    # The released thetas are ~1e4 and cancel to ~1; h = 1e-3 balances rounding against
    # truncation (the third derivative is tiny because beta = 0.005).
    fd = central_differences(released, x, 1e-3)
    grad = released.gradient(x)
    scale = np.abs(grad).max(axis=-1, keepdims=True)
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-6 * scale.max())
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-9)
    # A well-conditioned random network with narrow kernels: a harder curvature test.
    net = random_network(rng)
    fd = central_differences(net, x * 0.3, 1e-5)
    np.testing.assert_allclose(net.gradient(x * 0.3), fd, rtol=1e-6, atol=1e-9)


def test_nan_and_far_points(released: RBFNetworks) -> None:
    x = np.zeros((3, 5))
    x[1, 2] = np.nan
    values, grads = released.value_and_gradient(x)
    assert np.all(np.isnan(values[1])) and np.all(np.isnan(grads[1]))
    assert np.all(np.isfinite(values[[0, 2]]))
    assert math.isnan(released.evaluate_one(x[1], 4))
    # Far from every centre the exponents underflow; stabilised, the network tends to
    # the theta of the (beta-weighted) nearest centre instead of 0/0.
    net = random_network(np.random.default_rng(4), m=1, k=4)
    net = RBFNetworks(net.centers, np.full((1, 4), 2.0), net.theta)
    far = net.centers[0, 1] + 1e3 * (net.centers[0, 1] - net.centers[0].mean(axis=0))
    nearest = int(np.argmin(((net.centers[0] - far) ** 2).sum(axis=1)))
    value = net.evaluate(far)[0]
    assert np.isfinite(value)
    assert value == pytest.approx(net.theta[0, 0] + net.theta[0, 1 + nearest], rel=1e-9)


def test_fit_rbf_recovers_network_and_is_deterministic() -> None:
    rng = np.random.default_rng(5)
    x = rng.uniform(-1.0, 0.5, size=(200, 5))
    y0 = np.sin(2 * x[:, 0]) + x[:, 1] * x[:, 2]
    first = functionals.fit_rbf(x, y0, RbfRecipe(n_centers=10, sigma=0.5, seed=0))
    again = functionals.fit_rbf(x, y0, RbfRecipe(n_centers=10, sigma=0.5, seed=0))
    np.testing.assert_array_equal(first.theta, again.theta)
    assert first.centers.shape == (1, 10, 5)
    np.testing.assert_allclose(first.betas, 1.0 / (2 * 0.5**2))
    # Least squares: the residual is orthogonal to the bias and every activation column.
    w = first._weights(x)
    design = np.hstack([np.ones((len(x), 1)), w[:, 0]])
    residual = y0 - first.evaluate(x)[:, 0]
    np.testing.assert_allclose(design.T @ residual, 0.0, atol=1e-8)
    # The centres depend on x and the seed only, so a target made by a network on those
    # centres is reproduced exactly.
    truth = RBFNetworks(first.centers, first.betas, rng.normal(size=(1, 11)))
    y = truth.evaluate(x)[:, 0]
    fitted = functionals.fit_rbf(x, y, RbfRecipe(n_centers=10, sigma=0.5, seed=0))
    np.testing.assert_allclose(fitted.centers, truth.centers)
    probe = rng.uniform(-1.0, 0.5, size=(50, 5))
    np.testing.assert_allclose(fitted.evaluate(probe), truth.evaluate(probe), atol=1e-8)
    # fit_all equals per-column fit_rbf.
    both = functionals.fit_all(x, np.stack([y, 2 * y + 1], axis=1), RbfRecipe(sigma=0.5))
    np.testing.assert_allclose(both.theta[:1], fitted.theta, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(
        both.evaluate(x)[:, 1], 2 * fitted.evaluate(x)[:, 0] + 1, rtol=1e-8, atol=1e-8
    )
    with pytest.raises(InputError):
        functionals.fit_rbf(x, y[:-1])


def test_fit_paper_recipe_on_final_mtx(final_mtx: np.ndarray) -> None:
    scores, x = final_mtx[:, :14], final_mtx[:, 14:]
    net = functionals.fit_all(x, scores)
    mse = np.mean((net.evaluate(x) - scores) ** 2, axis=0)
    released_mse = np.mean((functionals.load_released().evaluate(x) - scores) ** 2, axis=0)
    # Same recipe, other k-means start: the training error is close to the released one.
    np.testing.assert_allclose(mse, released_mse, atol=0.003)


def test_quadratic_ridge_gradient_and_fit() -> None:
    rng = np.random.default_rng(6)
    x = rng.uniform(-1.0, 0.5, size=(150, 5))
    y = np.stack([1 + x[:, 0] - 2 * x[:, 1] * x[:, 2], x[:, 3] ** 2], axis=1)
    model = functionals.fit_quadratic_ridge(x, y)
    np.testing.assert_allclose(model.evaluate(x), y, atol=1e-3)
    probe = rng.uniform(-1.0, 0.5, size=(4, 5))
    fd = np.stack(
        [(model.evaluate(probe + h) - model.evaluate(probe - h)) / 2e-6 for h in 1e-6 * np.eye(5)],
        axis=-1,
    )
    np.testing.assert_allclose(model.gradient(probe), fd, rtol=1e-6, atol=1e-7)
    assert model.gradient(probe.reshape(2, 2, 5)).shape == (2, 2, 2, 5)


def _copy_serrano(tmp_path: Path) -> Path:
    src = config.serrano_dir()
    dst = tmp_path / "serrano2016"
    dst.mkdir()
    shutil.copy(src / "attributes.txt", dst / "attributes.txt")
    shutil.copytree(src / "trained_RBF", dst / "trained_RBF")
    return dst


def test_bad_released_files(tmp_path: Path) -> None:
    dst = _copy_serrano(tmp_path)
    net = functionals.load_released(tmp_path)
    np.testing.assert_array_equal(net.theta, functionals.load_released().theta)
    bad = tmp_path / "bad"
    shutil.copytree(dst, bad / "serrano2016")
    victim = next((bad / "serrano2016" / "trained_RBF").glob("RBFN_att_05_*.mat"))
    data = scipy.io.loadmat(victim)
    scipy.io.savemat(
        victim, {"Centers": data["Centers"][:9], "betas": data["betas"], "Theta": data["Theta"]}
    )
    with pytest.raises(DatasetError, match="RBFN_att_05"):
        functionals.load_released(bad)
    victim.unlink()
    with pytest.raises(DatasetError, match="RBFN_att_05"):
        functionals.load_released(bad)
    (bad / "serrano2016" / "attributes.txt").write_text("plastic\nrubber\n")
    with pytest.raises(DatasetError, match=r"attributes\.txt"):
        functionals.load_released(bad)
    with pytest.raises(DatasetError):
        functionals.load_released(tmp_path / "missing")


def test_one_component_count_matches_the_released_networks() -> None:
    from brdfedit import constants, space

    # One name for the count: the space's and the functionals' are the same number,
    # and it is the input width the authors' released networks were trained with.
    assert space.N_COMPONENTS == constants.N_COMPONENTS
    assert functionals.load_released().centers.shape[-1] == constants.N_COMPONENTS
