"""The perceptual functionals: 14 radial-basis-function networks on the control space.

Each attribute (``plastic`` … ``reftint``, the keys of ``attributes.txt``) is predicted
from the five lightness coordinates of a material, ``x = L / 100`` (one L per principal
component of the control space), by the released form of Serrano et al. (2016)::

    phi(x) = theta_0 + sum_i theta_i * g_i(x) / sum_j g_j(x),
    g_i(x) = exp(-beta_i * ||x - c_i||^2),   beta_i = 1 / (2 sigma^2),  sigma = 10

with ten centres ``c_i`` found by k-means on the training inputs and ``theta`` fitted by
least squares. The output is a mean opinion score on the study's scale mapped to
``[0, 1]`` (``(rating - 1) / 4``); the networks may extrapolate slightly outside it.

:func:`load_released` reads the authors' trained networks; :func:`fit_rbf` and
:func:`fit_all` retrain them with the paper's recipe (see :mod:`brdfedit.survey` for the
training data and the cross-validation).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import config, fileio
from .constants import N_COMPONENTS
from .errors import DatasetError, InputError

_log = logging.getLogger(__name__)

__all__ = [
    "ATTRIBUTES",
    "DISPLAY_NAMES",
    "INTERVAL_FOLDS",
    "INTERVAL_LEVEL",
    "PAPER_RECIPE",
    "RIDGE_ALPHAS",
    "TOOLTIPS",
    "PredictionIntervals",
    "QuadraticRidge",
    "RBFNetworks",
    "RbfRecipe",
    "attribute_index",
    "check_attributes_file",
    "conformal_half_widths",
    "fit_all",
    "fit_quadratic_ridge",
    "fit_rbf",
    "load_intervals",
    "load_released",
    "prediction_intervals",
]


#: The 14 attribute keys, in the order of ``serrano2016/attributes.txt`` (and of the
#: released networks ``RBFN_att_01`` … ``RBFN_att_14``).
ATTRIBUTES: tuple[str, ...] = (
    "plastic",
    "rubber",
    "metallic",
    "fabric",
    "ceramic",
    "soft",
    "hard",
    "matte",
    "glossy",
    "bright",
    "rough",
    "refstrng",
    "refsharp",
    "reftint",
)

#: The names the paper uses for the attributes (for labels in a user interface).
DISPLAY_NAMES: dict[str, str] = {
    "plastic": "Plastic-like",
    "rubber": "Rubber-like",
    "metallic": "Metallic-like",
    "fabric": "Fabric-like",
    "ceramic": "Ceramic-like",
    "soft": "Soft",
    "hard": "Hard",
    "matte": "Matte",
    "glossy": "Glossy",
    "bright": "Bright",
    "rough": "Rough",
    "refstrng": "Strength of reflections",
    "refsharp": "Sharpness of reflections",
    "reftint": "Tint of reflections",
}

#: One short line per attribute, explaining it to a user.
TOOLTIPS: dict[str, str] = {
    "plastic": "How much the material looks like plastic.",
    "rubber": "How much the material looks like rubber.",
    "metallic": "How much the material looks like metal.",
    "fabric": "How much the material looks like cloth or textile.",
    "ceramic": "How much the material looks like glazed ceramic or porcelain.",
    "soft": "How soft the material would feel to the touch.",
    "hard": "How hard the material would feel to the touch.",
    "matte": "How flat and non-shiny the surface looks.",
    "glossy": "How shiny and polished the surface looks.",
    "bright": "How light the material looks overall.",
    "rough": "How rough (not smooth) the surface looks.",
    "refstrng": "How strong the mirror-like reflections of the surroundings are.",
    "refsharp": "How crisp (not blurred) the reflections of the surroundings are.",
    "reftint": "How much the reflections take on the material's own colour.",
}


def attribute_index(attribute: int | str) -> int:
    """The position of an attribute in :data:`ATTRIBUTES`.

    Parameters
    ----------
    attribute
        A key of :data:`ATTRIBUTES` or an index 0–13.

    Raises
    ------
    InputError
        If the key is unknown or the index is out of range.
    """
    if isinstance(attribute, str):
        try:
            return ATTRIBUTES.index(attribute)
        except ValueError:
            raise InputError(
                f"unknown attribute {attribute!r} (known: {', '.join(ATTRIBUTES)})"
            ) from None
    index = int(attribute)
    if not 0 <= index < len(ATTRIBUTES):
        raise InputError(f"attribute index {attribute} out of range 0..{len(ATTRIBUTES) - 1}")
    return index


# Points processed at once by the vectorised evaluation (bounds the temporary of shape
# (chunk, networks, centres, 5)).
_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class RBFNetworks:
    """A stack of ``m`` normalised RBF networks sharing the input space (``m`` = 14 normally).

    Parameters
    ----------
    centers
        ``(m, k, 5)`` centres ``c_i`` in input units (``L / 100``).
    betas
        ``(m, k)`` widths ``beta_i`` (``1 / (2 sigma^2)``), > 0.
    theta
        ``(m, k + 1)`` weights; ``theta[:, 0]`` is the bias ``theta_0``.

    Notes
    -----
    Arrays are stored as read-only float64 copies, so an instance can be shared (and is
    cached by :func:`load_released`).
    """

    centers: NDArray[np.float64]
    betas: NDArray[np.float64]
    theta: NDArray[np.float64]

    def __post_init__(self) -> None:
        centers = np.array(self.centers, dtype=np.float64)
        betas = np.array(self.betas, dtype=np.float64)
        theta = np.array(self.theta, dtype=np.float64)
        if centers.ndim != 3 or centers.shape[2] != N_COMPONENTS:
            raise InputError(f"centers must have shape (m, k, {N_COMPONENTS}), got {centers.shape}")
        m, k, _ = centers.shape
        if betas.shape != (m, k):
            raise InputError(f"betas must have shape {(m, k)}, got {betas.shape}")
        if theta.shape != (m, k + 1):
            raise InputError(f"theta must have shape {(m, k + 1)}, got {theta.shape}")
        if not (np.all(np.isfinite(centers)) and np.all(np.isfinite(theta))):
            raise InputError("centers and theta must be finite")
        if not np.all(np.isfinite(betas) & (betas > 0)):
            raise InputError("betas must be finite and > 0")
        for name, array in (("centers", centers), ("betas", betas), ("theta", theta)):
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def n_networks(self) -> int:
        """Number of networks ``m``."""
        return int(self.centers.shape[0])

    @property
    def n_centers(self) -> int:
        """Number of centres ``k`` per network."""
        return int(self.centers.shape[1])

    def __getitem__(self, index: int | slice | Sequence[int]) -> RBFNetworks:
        """The sub-stack of the networks at ``index`` (an int keeps one network)."""
        sel = [index] if isinstance(index, int | np.integer) else index
        return RBFNetworks(self.centers[sel], self.betas[sel], self.theta[sel])

    # -- vectorised evaluation ------------------------------------------------------------

    def _weights(self, x2: NDArray[np.float64]) -> NDArray[np.float64]:
        """Normalised activations ``w`` (n, m, k) for flat inputs ``x2`` (n, 5)."""
        # ||x - c||^2 = ||x||^2 - 2 x.c + ||c||^2 by one matrix product: no (n, m, k, 5)
        # temporary. Rounding is ~eps * (||x||^2 + ||c||^2), negligible next to 1 / beta.
        m, k = self.betas.shape
        cross = (x2 @ self.centers.reshape(m * k, N_COMPONENTS).T).reshape(-1, m, k)
        sq = np.einsum("nd,nd->n", x2, x2)[:, None, None] - 2.0 * cross
        exponent = -self.betas[None] * (sq + np.einsum("mkd,mkd->mk", self.centers, self.centers))
        # Subtracting the largest exponent keeps sum_j g_j >= 1: no 0/0 far from the centres.
        with np.errstate(invalid="ignore"):
            exponent -= exponent.max(axis=2, keepdims=True)
            g = np.exp(exponent)
            w: NDArray[np.float64] = g / g.sum(axis=2, keepdims=True)
        return w

    @staticmethod
    def _flatten(x: ArrayLike) -> tuple[NDArray[np.float64], tuple[int, ...]]:
        arr = np.asarray(x, dtype=np.float64)
        if arr.ndim == 0 or arr.shape[-1] != N_COMPONENTS:
            raise InputError(f"x must have shape (..., {N_COMPONENTS}), got {arr.shape}")
        return arr.reshape(-1, N_COMPONENTS), arr.shape[:-1]

    def evaluate(self, x: ArrayLike) -> NDArray[np.float64]:
        """Values of all networks.

        Parameters
        ----------
        x
            ``(..., 5)`` inputs ``L / 100``.

        Returns
        -------
        ndarray
            ``(..., m)`` attribute values (MOS units, about ``[0, 1]``). A point with a
            NaN (or infinite) coordinate gives NaN for every network.
        """
        x2, lead = self._flatten(x)
        out = np.empty((x2.shape[0], self.n_networks))
        for start in range(0, x2.shape[0], _CHUNK):
            w = self._weights(x2[start : start + _CHUNK])
            out[start : start + _CHUNK] = self.theta[:, 0] + np.einsum(
                "nmk,mk->nm", w, self.theta[:, 1:]
            )
        return out.reshape(*lead, self.n_networks)

    def value_and_gradient(self, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Values ``(..., m)`` and analytic gradients ``(..., m, 5)`` with respect to ``x``.

        With ``w_i = g_i / sum_j g_j`` and ``u_i = 2 beta_i (c_i - x)`` (the gradient of
        ``log g_i``), ``d phi / dx = sum_i w_i (theta_i - tbar) u_i`` where
        ``tbar = sum_i w_i theta_i``.
        """
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape == (N_COMPONENTS,):
            return self._value_and_gradient_point(arr)
        x2, lead = self._flatten(arr)
        n, m = x2.shape[0], self.n_networks
        values = np.empty((n, m))
        grads = np.empty((n, m, N_COMPONENTS))
        th = self.theta[:, 1:]
        for start in range(0, n, _CHUNK):
            sl = slice(start, start + _CHUNK)
            w = self._weights(x2[sl])
            tbar = np.einsum("nmk,mk->nm", w, th)
            values[sl] = self.theta[:, 0] + tbar
            coeff = w * (th[None] - tbar[:, :, None]) * (2.0 * self.betas)[None]
            # sum_i coeff_i (c_i - x), without forming c_i - x for every point.
            grads[sl] = (
                np.einsum("nmk,mkd->nmd", coeff, self.centers)
                - coeff.sum(axis=2)[:, :, None] * x2[sl][:, None, :]
            )
        return values.reshape(*lead, m), grads.reshape(*lead, m, N_COMPONENTS)

    def _value_and_gradient_point(
        self, x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`value_and_gradient` at one point ``(5,)``: the same formula with
        ``c_i − x`` formed directly (an optimiser's inner loop: a few times faster than
        the batched path's reshapes and einsums at n = 1)."""
        diff = self.centers - x  # (m, k, 5)
        exponent = -self.betas * np.sum(diff * diff, axis=2)
        with np.errstate(invalid="ignore"):
            g = np.exp(exponent - exponent.max(axis=1, keepdims=True))
            w = g / g.sum(axis=1, keepdims=True)
        th = self.theta[:, 1:]
        tbar = np.sum(w * th, axis=1)
        coeff = w * (th - tbar[:, None]) * (2.0 * self.betas)
        grads = np.sum(coeff[:, :, None] * diff, axis=1)
        return self.theta[:, 0] + tbar, grads

    def gradient(self, x: ArrayLike) -> NDArray[np.float64]:
        """Analytic gradients ``(..., m, 5)`` of all networks at ``x`` ``(..., 5)``."""
        return self.value_and_gradient(x)[1]

    # -- single network, low overhead (for the solver's inner loop) ------------------------

    def evaluate_one(self, x: ArrayLike, index: int) -> float | NDArray[np.float64]:
        """Value of network ``index`` at ``x``.

        ``x`` of shape ``(5,)`` takes a fast path and returns a float; ``(..., 5)`` returns
        an array of shape ``(...)``.
        """
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape != (N_COMPONENTS,):
            return self.evaluate(arr)[..., index]
        _, w = self._activations_one(arr, index)
        theta = self.theta[index]
        return float(theta[0] + w @ theta[1:])

    def _activations_one(
        self, arr: NDArray[np.float64], index: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``c_i − x`` (k, 5) and the normalised activations ``w`` (k,) of one network."""
        diff = self.centers[index] - arr
        exponent = -self.betas[index] * np.einsum("kd,kd->k", diff, diff)
        with np.errstate(invalid="ignore"):
            g = np.exp(exponent - exponent.max())
            w = g / g.sum()
        return diff, w

    def value_and_gradient_one(self, x: ArrayLike, index: int) -> tuple[float, NDArray[np.float64]]:
        """Value (float) and gradient ``(5,)`` of network ``index`` at one point ``x`` ``(5,)``."""
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape != (N_COMPONENTS,):
            raise InputError(f"x must have shape ({N_COMPONENTS},), got {arr.shape}")
        diff, w = self._activations_one(arr, index)
        theta = self.theta[index]
        tbar = float(w @ theta[1:])
        coeff = w * (theta[1:] - tbar) * (2.0 * self.betas[index])
        return float(theta[0] + tbar), coeff @ diff

    def gradient_one(self, x: ArrayLike, index: int) -> NDArray[np.float64]:
        """Gradient of network ``index``: ``(5,)`` for ``x`` ``(5,)``, else ``(..., 5)``."""
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape == (N_COMPONENTS,):
            return self.value_and_gradient_one(arr, index)[1]
        return self[index].gradient(arr)[..., 0, :]


# -- the released networks ------------------------------------------------------------------


def _serrano(datasets: str | os.PathLike[str] | None) -> Path:
    return config.serrano_dir(datasets)


def check_attributes_file(serrano: Path) -> None:
    """Check that ``serrano/attributes.txt`` lists :data:`ATTRIBUTES` in order.

    Raises
    ------
    DatasetError
        If the file is missing or lists other keys.
    """
    path = serrano / "attributes.txt"
    try:
        keys = tuple(line.strip() for line in path.read_text().splitlines() if line.strip())
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror})") from None
    if keys != ATTRIBUTES:
        raise DatasetError(f"{path}: expected attributes {list(ATTRIBUTES)}, found {list(keys)}")


def _load_mat(path: Path) -> dict[str, NDArray[np.float64]]:
    return fileio.read_mat(path)


def _read_network(path: Path) -> tuple[NDArray[np.float64], ...]:
    data = _load_mat(path)
    expected = {"Centers": (10, N_COMPONENTS), "betas": (10, 1), "Theta": (11, 1)}
    out = []
    for name, shape in expected.items():
        if name not in data:
            raise DatasetError(f"{path}: variable {name!r} missing")
        value = np.asarray(data[name], dtype=np.float64)
        if value.shape != shape:
            raise DatasetError(f"{path}: {name} has shape {value.shape}, expected {shape}")
        if not np.all(np.isfinite(value)):
            raise DatasetError(f"{path}: {name} has non-finite entries")
        out.append(value)
    centers, betas, theta = out
    if not np.all(betas > 0):
        raise DatasetError(f"{path}: betas must be > 0")
    return centers, betas[:, 0], theta[:, 0]


@lru_cache(maxsize=4)
def _load_released_cached(serrano: Path) -> RBFNetworks:
    check_attributes_file(serrano)
    folder = serrano / "trained_RBF"
    if not folder.is_dir():
        raise DatasetError(f"{folder}: folder of the trained networks not found")
    parts = []
    for number in range(1, len(ATTRIBUTES) + 1):
        matches = sorted(folder.glob(f"RBFN_att_{number:02d}_*.mat"))
        if len(matches) != 1:
            raise DatasetError(
                f"{folder}: expected one file RBFN_att_{number:02d}_*.mat, found {len(matches)}"
            )
        parts.append(_read_network(matches[0]))
    return RBFNetworks(
        centers=np.stack([p[0] for p in parts]),
        betas=np.stack([p[1] for p in parts]),
        theta=np.stack([p[2] for p in parts]),
    )


def load_released(datasets: str | os.PathLike[str] | None = None) -> RBFNetworks:
    """The 14 networks the authors trained (``serrano2016/trained_RBF``).

    Parameters
    ----------
    datasets
        The datasets folder (the one holding ``serrano2016``); default
        :func:`brdfedit.config.datasets_dir`.

    Returns
    -------
    RBFNetworks
        Network ``i`` predicts ``ATTRIBUTES[i]``. The ``betas`` are used as stored (in the
        released files they equal ``1 / (2 sigma^2) = 0.005`` for the stored
        ``sigma = 10``); the result is cached per folder and read-only.

    Raises
    ------
    DatasetError
        If a file is missing, unreadable or has the wrong shapes (the message names it),
        or ``attributes.txt`` disagrees with :data:`ATTRIBUTES`.
    """
    return _load_released_cached(_serrano(datasets).resolve())


# -- training with the paper's recipe ------------------------------------------------------


def _design_matrix(
    x: NDArray[np.float64], centers: NDArray[np.float64], beta: float
) -> NDArray[np.float64]:
    """``[1, w_1(x), ..., w_k(x)]`` rows for inputs ``x`` (n, 5)."""
    net = RBFNetworks(
        centers[None], np.full((1, centers.shape[0]), beta), np.zeros((1, 1 + len(centers)))
    )
    w = net._weights(x)
    return np.hstack([np.ones((x.shape[0], 1)), w[:, 0, :]])


def _check_training(
    x: ArrayLike, y: ArrayLike, recipe: RbfRecipe
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n_centers, sigma = recipe.n_centers, recipe.sigma
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[1] != N_COMPONENTS:
        raise InputError(f"x must have shape (n, {N_COMPONENTS}), got {xa.shape}")
    if ya.ndim not in (1, 2) or ya.shape[0] != xa.shape[0]:
        raise InputError(f"targets must have {xa.shape[0]} rows, got shape {ya.shape}")
    if not 1 <= n_centers <= xa.shape[0]:
        raise InputError(f"n_centers must be in 1..{xa.shape[0]}, got {n_centers}")
    if not sigma > 0:
        raise InputError(f"sigma must be > 0, got {sigma}")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise InputError("training data must be finite")
    return xa, ya


@dataclass(frozen=True)
class RbfRecipe:
    """How to train networks (:func:`fit_rbf`, :func:`fit_all`); the defaults are the paper's.

    Attributes
    ----------
    n_centers
        Number of k-means centres (1 to the number of training points).
    sigma
        Width ``sigma`` of the Gaussians (input units, ``L / 100``), > 0.
    seed, n_init
        k-means seed and number of restarts.
    ridge
        Optional Tikhonov term ``ridge * I`` added to ``A^T A`` (0 = the paper's recipe).
    """

    n_centers: int = 10
    sigma: float = 10.0
    seed: int = 0
    n_init: int = 10
    ridge: float = 0.0


#: The paper's recipe: 10 k-means centres, sigma = 10, seed 0, no ridge.
PAPER_RECIPE = RbfRecipe()


def _fit(xa: NDArray[np.float64], ya: NDArray[np.float64], recipe: RbfRecipe) -> RBFNetworks:
    """Fit the columns of ``ya`` (n, m), sharing the k-means centres (same inputs, same seed)."""
    n_centers, sigma, ridge = recipe.n_centers, recipe.sigma, recipe.ridge
    from sklearn.cluster import KMeans  # only training needs scikit-learn
    from threadpoolctl import threadpool_limits

    # One thread: on a few hundred points OpenMP start-up costs ~100x the work when the
    # cores are busy, and the result does not depend on the machine's core count.
    with threadpool_limits(limits=1):
        kmeans = KMeans(n_clusters=n_centers, n_init=recipe.n_init, random_state=recipe.seed).fit(
            xa
        )
    centers = np.asarray(kmeans.cluster_centers_, dtype=np.float64)
    beta = 1.0 / (2.0 * sigma**2)
    a = _design_matrix(xa, centers, beta)
    normal = a.T @ a
    if ridge > 0:
        normal = normal + ridge * np.eye(normal.shape[0])
    # MATLAB's pinv tolerance, max(size) * eps(norm), as in the authors' code.
    rcond = max(normal.shape) * np.finfo(np.float64).eps
    theta = (np.linalg.pinv(normal, rcond=rcond) @ (a.T @ ya)).T  # (m, k + 1)
    m = ya.shape[1]
    return RBFNetworks(
        np.broadcast_to(centers, (m, *centers.shape)), np.full((m, n_centers), beta), theta
    )


def fit_rbf(x: ArrayLike, y: ArrayLike, recipe: RbfRecipe = PAPER_RECIPE) -> RBFNetworks:
    """Train one network with the paper's recipe.

    1. ``n_centers`` centres by k-means on the inputs (:class:`sklearn.cluster.KMeans`,
       k-means++ start, ``n_init`` restarts, ``random_state=seed``: deterministic);
    2. normalised activations ``w_i(x)`` with ``beta = 1 / (2 sigma^2)``, plus a bias column;
    3. ``theta = pinv(A^T A) A^T y`` as in the authors' code (normal equations solved with
       a pseudo-inverse whose cut-off is MATLAB's, ``max(size) * eps * ||A^T A||``).
       The bias column is the sum of the activation columns, so ``A`` is rank deficient
       by construction; the pseudo-inverse picks the minimum-norm solution.

    Parameters
    ----------
    x
        ``(n, 5)`` training inputs ``L / 100``.
    y
        ``(n,)`` targets (MOS in ``[0, 1]``).
    recipe
        Centres, width, k-means seed and restarts, ridge (default the paper's).

    Returns
    -------
    RBFNetworks
        A stack of one network.
    """
    xa, ya = _check_training(x, y, recipe)
    if ya.ndim != 1:
        raise InputError(f"y must have shape ({xa.shape[0]},), got {ya.shape}")
    return _fit(xa, ya[:, None], recipe)


def fit_all(x: ArrayLike, scores: ArrayLike, recipe: RbfRecipe = PAPER_RECIPE) -> RBFNetworks:
    """Train one network per column of ``scores`` ``(n, m)``, as :func:`fit_rbf` would.

    The k-means step depends on the inputs and the seed only, so it runs once and the
    ``m`` networks share their centres (identical to ``m`` calls of :func:`fit_rbf`).
    """
    xa, ya = _check_training(x, scores, recipe)
    if ya.ndim != 2:
        raise InputError(f"scores must have shape (n, m), got {ya.shape}")
    return _fit(xa, ya, recipe)


# -- an alternative model: quadratic ridge regression ---------------------------------------

_PAIRS = np.array([(i, j) for i in range(N_COMPONENTS) for j in range(i, N_COMPONENTS)])


def _quadratic_features(x2: NDArray[np.float64]) -> NDArray[np.float64]:
    """``[x_1..x_5, x_i x_j (i <= j)]`` (n, 20) for flat inputs (n, 5)."""
    return np.hstack([x2, x2[:, _PAIRS[:, 0]] * x2[:, _PAIRS[:, 1]]])


@dataclass(frozen=True, eq=False)
class QuadraticRidge:
    """``phi(x) = intercept + coef . f(x)`` with the 20 linear and quadratic monomials ``f``.

    Parameters
    ----------
    intercept
        ``(m,)``.
    coef
        ``(m, 20)`` weights of ``f(x) = [x_1..x_5, x_i x_j for i <= j]``.
    alphas
        ``(m,)`` ridge penalty chosen per attribute (for information).
    """

    intercept: NDArray[np.float64]
    coef: NDArray[np.float64]
    alphas: NDArray[np.float64]

    def evaluate(self, x: ArrayLike) -> NDArray[np.float64]:
        """Values ``(..., m)`` at ``x`` ``(..., 5)`` (NaN in, NaN out)."""
        x2, lead = RBFNetworks._flatten(x)
        out = self.intercept + _quadratic_features(x2) @ self.coef.T
        return out.reshape(*lead, len(self.intercept))

    def gradient(self, x: ArrayLike) -> NDArray[np.float64]:
        """Analytic gradients ``(..., m, 5)``."""
        x2, lead = RBFNetworks._flatten(x)
        n, m = x2.shape[0], len(self.intercept)
        grad = np.broadcast_to(self.coef[None, :, :N_COMPONENTS], (n, m, N_COMPONENTS)).copy()
        quad = self.coef[:, N_COMPONENTS:]  # (m, 15)
        # d(x_i x_j)/dx_i = x_j and d/dx_j = x_i (2 x_i when i == j, which this sums to).
        for col, (i, j) in enumerate(_PAIRS):
            grad[:, :, i] += quad[None, :, col] * x2[:, j, None]
            grad[:, :, j] += quad[None, :, col] * x2[:, i, None]
        return grad.reshape(*lead, m, N_COMPONENTS)


#: Ridge penalties tried by :func:`fit_quadratic_ridge` (on standardised features).
RIDGE_ALPHAS: NDArray[np.float64] = np.logspace(-6, 3, 37)


def fit_quadratic_ridge(
    x: ArrayLike, scores: ArrayLike, alphas: ArrayLike = RIDGE_ALPHAS
) -> QuadraticRidge:
    """Ridge regression on linear + quadratic monomials, penalty chosen per attribute.

    The features are standardised on the training data; the penalty (one per column of
    ``scores``) minimises the exact leave-one-out error of the ridge fit, computed in
    closed form from an SVD (so model choice needs no further data split). The
    intercept is not penalised.

    Parameters
    ----------
    x
        ``(n, 5)`` inputs.
    scores
        ``(n, m)`` targets.
    alphas
        Candidate penalties (> 0).
    """
    xa, ya = _check_training(x, scores, RbfRecipe(n_centers=1, sigma=1.0))
    if ya.ndim != 2:
        raise InputError(f"scores must have shape (n, m), got {ya.shape}")
    alpha_grid = np.asarray(alphas, dtype=np.float64).ravel()
    if alpha_grid.size == 0 or not np.all(alpha_grid > 0):
        raise InputError("alphas must be a non-empty list of positive numbers")
    feats = _quadratic_features(xa)
    mean, std = feats.mean(axis=0), feats.std(axis=0)
    std = np.where(std > 0, std, 1.0)
    z = (feats - mean) / std
    yc = ya - ya.mean(axis=0)
    u, s, vt = np.linalg.svd(z, full_matrices=False)
    uty = u.T @ yc  # (p, m)
    n = len(xa)
    best_err = np.full(ya.shape[1], np.inf)
    best_alpha = np.zeros(ya.shape[1])
    for alpha in alpha_grid:
        shrink = s**2 / (s**2 + alpha)
        fitted = u @ (shrink[:, None] * uty)
        # Leverage of each point, including the 1/n of the unpenalised intercept.
        hat = np.einsum("ij,j,ij->i", u, shrink, u) + 1.0 / n
        loo = np.mean(((yc - fitted) / (1.0 - hat)[:, None]) ** 2, axis=0)
        better = loo < best_err
        best_err[better], best_alpha[better] = loo[better], alpha
    coef_z = np.stack(
        [vt.T @ ((s / (s**2 + a)) * uty[:, j]) for j, a in enumerate(best_alpha)]
    )  # (m, p) on standardised features
    coef = coef_z / std
    intercept = ya.mean(axis=0) - coef @ mean
    return QuadraticRidge(intercept=intercept, coef=coef, alphas=best_alpha)


# -- how sure a value is: calibrated prediction intervals ----------------------------------

#: Nominal level of the prediction intervals (:func:`load_intervals`).
INTERVAL_LEVEL = 0.9
#: Folds of the cross-validation the intervals are calibrated on (the report's folds).
INTERVAL_FOLDS = 10


@dataclass(frozen=True)
class PredictionIntervals:
    """A prediction interval per attribute for the MOS a new rating study would give.

    Split-conformal on the cross-validation folds of the paper's recipe: the
    out-of-fold absolute errors ``|MOS − φ_oof(x)|`` of the 346 stimuli give, per
    attribute, the half-width ``q`` (their ⌈(n + 1)·level⌉-th smallest), so the
    interval of a material is ``φ(x) ± q`` (MOS units; the released networks are the
    recipe trained on all stimuli). ``coverage`` is measured out of fold: the share
    of each fold's stimuli inside the interval calibrated on the other folds.

    Attributes
    ----------
    attributes
        Keys, in :data:`ATTRIBUTES` order.
    level
        Nominal coverage (0.9).
    half_width
        ``(14,)`` half-widths ``q`` in MOS units (the 0..1 study scale).
    coverage
        ``(14,)`` out-of-fold coverage on the study data.
    folds, seed
        The cross-validation they come from (:func:`brdfedit.survey.kfold_splits`).
    """

    attributes: tuple[str, ...]
    level: float
    half_width: NDArray[np.float64]
    coverage: NDArray[np.float64]
    folds: int
    seed: int

    def to_dict(self) -> dict[str, object]:
        """Plain data (for JSON reports)."""
        return {
            "level": self.level,
            "folds": self.folds,
            "seed": self.seed,
            "half_width": {
                a: float(v) for a, v in zip(self.attributes, self.half_width, strict=True)
            },
            "coverage": {a: float(v) for a, v in zip(self.attributes, self.coverage, strict=True)},
        }


def conformal_half_widths(
    errors: ArrayLike, folds: ArrayLike, level: float = INTERVAL_LEVEL
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Split-conformal half-widths and their out-of-fold coverage.

    Parameters
    ----------
    errors
        ``(n, m)`` out-of-fold absolute errors ``|y − ŷ_oof|``.
    folds
        ``(n,)`` fold index of each row.
    level
        Nominal coverage in (0, 1).

    Returns
    -------
    (ndarray, ndarray)
        ``(m,)`` half-widths from all rows (the ⌈(n + 1)·level⌉-th smallest error,
        the largest when that exceeds n), and ``(m,)`` coverage: the share of rows
        whose error is within the half-width computed from the other folds' rows.
    """
    err = np.asarray(errors, dtype=np.float64)
    fold = np.asarray(folds)
    if err.ndim != 2 or fold.shape != (err.shape[0],):
        raise InputError(f"errors (n, m) and folds (n,) expected, got {err.shape}, {fold.shape}")
    if not 0.0 < level < 1.0:
        raise InputError(f"level must be in (0, 1), got {level}")

    def quantile(rows: NDArray[np.float64]) -> NDArray[np.float64]:
        rank = min(math.ceil((len(rows) + 1) * level), len(rows))
        return np.asarray(np.sort(rows, axis=0)[rank - 1])

    inside = np.zeros(err.shape[1])
    for f in np.unique(fold):
        q = quantile(err[fold != f])
        inside += np.sum(err[fold == f] <= q, axis=0)
    return quantile(err), inside / err.shape[0]


def _compute_intervals(level: float, folds: int, seed: int) -> PredictionIntervals:
    from . import survey

    x, y = survey.load_final_mtx()
    predictions = np.full(y.shape, np.nan)
    fold_of = np.zeros(len(x), dtype=np.int64)
    for f, (train, test) in enumerate(survey.kfold_splits(len(x), folds, seed)):
        predictions[test] = fit_all(x[train], y[train], PAPER_RECIPE).evaluate(x[test])
        fold_of[test] = f
    q, coverage = conformal_half_widths(np.abs(y - predictions), fold_of, level)
    return PredictionIntervals(ATTRIBUTES, level, q, coverage, folds, seed)


def prediction_intervals(
    level: float = INTERVAL_LEVEL,
    folds: int = INTERVAL_FOLDS,
    seed: int = 0,
    use_cache: bool = True,
) -> PredictionIntervals:
    """The calibrated intervals of the released functionals (see :class:`PredictionIntervals`).

    Cross-validates the paper's recipe on ``_final_mtx.mat`` (the study's training
    set, equal to the one rebuilt from the raw questionnaires): about 10 s on 2 cores,
    so the result is cached in :func:`brdfedit.config.cache_dir` under a key hashing
    that file, the settings and this module's source.

    Raises
    ------
    DatasetError
        If the study data is missing or malformed.
    """
    import hashlib
    import inspect
    import json

    from . import survey

    x, y = survey.load_final_mtx()
    digest = hashlib.sha256()
    for part in (x.tobytes(), y.tobytes(), repr((level, folds, seed, PAPER_RECIPE)).encode()):
        digest.update(part)
    digest.update(inspect.getsource(_compute_intervals).encode())
    digest.update(inspect.getsource(conformal_half_widths).encode())
    path = config.cache_dir() / f"intervals-{digest.hexdigest()[:16]}.json"
    if use_cache and path.is_file():
        try:
            data = json.loads(path.read_text())
            return PredictionIntervals(
                ATTRIBUTES,
                float(data["level"]),
                np.asarray([data["half_width"][a] for a in ATTRIBUTES], dtype=np.float64),
                np.asarray([data["coverage"][a] for a in ATTRIBUTES], dtype=np.float64),
                int(data["folds"]),
                int(data["seed"]),
            )
        except (OSError, ValueError, KeyError, TypeError) as exc:
            _log.info("damaged intervals cache %s is recomputed (%s)", path, exc)
    result = _compute_intervals(level, folds, seed)
    if use_cache:
        fileio.write_text(path, json.dumps(result.to_dict(), indent=1))
    return result


@lru_cache(maxsize=1)
def load_intervals() -> PredictionIntervals:
    """:func:`prediction_intervals` with the defaults (memoised)."""
    return prediction_intervals()
