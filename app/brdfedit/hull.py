"""The convex hull of the MERL materials and the normalised attribute values.

The MERL hull (:func:`load_hull`) is the convex hull in R⁵ of ``x = L / 100`` of all
100 MERL materials *as this project's space projects them*: the coordinates a preset
opens with (:func:`merl_coordinates`, cached per space). So every preset starts inside
it. The published coordinates of 94 of them (Serrano et al. 2016,
``projections_Lab/"<name> _5PCs.mat"``, variable ``L``, shape ``(1, 5)``) stay
available (:func:`published_merl_coordinates`, :func:`load_published_hull`) as a
cross-check. A hull is stored as half-spaces ``A·x ≤ b`` (unit outward normals, one
row per facet) and as its vertices.

A perceptual functional φ is shown to a user normalised by its minimum and maximum
inside the hull, ``ŷ = (φ − min) / (max − min)``, so a slider's 0..1 spans what is
reachable (DESIGN §5). :func:`normalisation_ranges` computes those extremes; its
docstring says how.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from . import config, fileio
from ._blas import N_THREADS
from .constants import HULL_TOL, N_COMPONENTS, RANGE_SEARCH_FTOL, RANGE_SEARCH_NEAR, VERTEX_NUDGE
from .errors import DatasetError, InputError

_log = logging.getLogger(__name__)

__all__ = [
    "MERL_POINTS_VERSION",
    "RANGES_VERSION",
    "Functionals",
    "Hull",
    "HullOptimum",
    "Normalisation",
    "denormalise",
    "load_hull",
    "load_normalisation",
    "load_published_hull",
    "local_extreme",
    "merl_coordinates",
    "merl_lab_coordinates",
    "normalisation_ranges",
    "normalise",
    "published_merl_coordinates",
]

#: Bump when the way the ranges are computed changes (part of the cache key).
#: "2": the ranges are over the hull of our own projections of the 100 presets.
RANGES_VERSION = "2"
#: Bump when the way the MERL points are computed changes (part of their cache name).
MERL_POINTS_VERSION = "2"

_SUFFIX = " _5PCs.mat"  # the released file names have a space before "_5PCs"


class Functionals(Protocol):
    """What the hull needs from a set of perceptual functionals (``x = L/100``)."""

    def evaluate(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Values ``(..., n_attributes)`` at ``x`` ``(..., 5)``."""
        ...

    def gradient(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gradients ``(..., n_attributes, 5)`` with respect to ``x``."""
        ...


def _projection_files(directory: Path | None = None) -> list[Path]:
    folder = (config.serrano_dir() if directory is None else Path(directory)) / "projections_Lab"
    if not folder.is_dir():
        raise DatasetError(f"{folder}: folder not found in the datasets folder")
    files = sorted(p for p in folder.iterdir() if p.name.endswith(_SUFFIX))
    if not files:
        raise DatasetError(f"{folder}: no '<name>{_SUFFIX}' files found")
    return files


def published_merl_coordinates(
    directory: str | os.PathLike[str] | None = None,
) -> tuple[list[str], NDArray[np.float64]]:
    """The published 5-component lightness coordinates of the MERL materials.

    Parameters
    ----------
    directory
        The ``serrano2016`` folder; default :func:`brdfedit.config.serrano_dir`.

    Returns
    -------
    names
        The material names (file name without ``" _5PCs.mat"``), sorted.
    L
        ``(n, 5)`` float64, the CIELab L of each of the 5 components as published
        (roughly −150..50); the editing coordinates are ``x = L / 100``.

    Raises
    ------
    DatasetError
        If the folder or the files are missing or a file has no ``(1, 5)`` ``L``.
    """
    files = _projection_files(None if directory is None else Path(directory))
    names: list[str] = []
    rows: list[NDArray[np.float64]] = []
    for path in files:
        content = fileio.read_mat(path)
        value = np.asarray(content.get("L"), dtype=np.float64)
        if value.shape != (1, N_COMPONENTS):
            raise DatasetError(
                f"{path}: expected variable L of shape (1, {N_COMPONENTS}), found {value.shape}"
            )
        names.append(path.name[: -len(_SUFFIX)])
        rows.append(value[0])
    return names, np.stack(rows)


@dataclass(frozen=True, eq=False)
class Hull:
    """A convex polytope in R⁵ given as the convex hull of points.

    Parameters
    ----------
    points
        ``(n, 5)`` points (``x = L/100``) whose convex hull is the polytope.
    names
        Optional names of the points.

    Attributes
    ----------
    A : ndarray, shape (m, 5)
        Unit outward facet normals.
    b : ndarray, shape (m,)
        Offsets: the hull is ``{x : A·x ≤ b}``.
    vertices : ndarray, shape (k, 5)
        The hull's vertices (a subset of ``points``).
    vertex_indices : ndarray, shape (k,)
        Their rows in ``points``.
    simplices : ndarray, shape (m, 5)
        For each facet the indices (into ``points``) of its 5 corner points.
    centre : ndarray, shape (5,)
        The mean of the vertices, a strictly interior point.
    outer : ndarray of int
        A few facets (the most extreme in 32 fixed directions) whose half-spaces
        already bound a polytope around the hull; :meth:`minimize` always includes
        them so that no working set lets an objective run off to infinity.
    """

    points: NDArray[np.float64]
    names: tuple[str, ...] = ()
    A: NDArray[np.float64] = field(init=False)
    b: NDArray[np.float64] = field(init=False)
    vertices: NDArray[np.float64] = field(init=False)
    vertex_indices: NDArray[np.intp] = field(init=False)
    simplices: NDArray[np.intp] = field(init=False)
    centre: NDArray[np.float64] = field(init=False)
    outer: NDArray[np.intp] = field(init=False)

    def __post_init__(self) -> None:
        points = np.ascontiguousarray(self.points, dtype=np.float64)
        if (
            points.ndim != 2
            or points.shape[1] != N_COMPONENTS
            or points.shape[0] < N_COMPONENTS + 1
        ):
            raise InputError(
                f"hull points must have shape (n >= {N_COMPONENTS + 1}, {N_COMPONENTS}), "
                f"got {points.shape}"
            )
        qhull = ConvexHull(points)
        # Qhull's equations are n·x + d ≤ 0 with unit normals n.
        A = np.ascontiguousarray(qhull.equations[:, :N_COMPONENTS])
        b = np.ascontiguousarray(-qhull.equations[:, N_COMPONENTS])
        vertex_indices = np.sort(qhull.vertices)
        for name, value in (
            ("points", points),
            ("A", A),
            ("b", b),
            ("vertex_indices", vertex_indices),
            ("vertices", points[vertex_indices]),
            ("simplices", np.asarray(qhull.simplices, dtype=np.intp)),
            ("centre", points[vertex_indices].mean(axis=0)),
        ):
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "names", tuple(self.names))
        directions = np.concatenate(
            [
                np.eye(N_COMPONENTS),
                -np.eye(N_COMPONENTS),
                np.random.default_rng(5).normal(size=(22, N_COMPONENTS)),
            ]
        )
        outer = np.unique(np.argmax(directions @ A.T, axis=1))
        outer.setflags(write=False)
        object.__setattr__(self, "outer", outer)

    @property
    def n_facets(self) -> int:
        """Number of facets (rows of ``A``)."""
        return int(self.A.shape[0])

    def nudge(self, x: ArrayLike, fraction: float = VERTEX_NUDGE) -> NDArray[np.float64]:
        """Points ``x`` ``(..., 5)`` moved ``fraction`` of the way towards :attr:`centre`.

        A local search starts there rather than at a vertex: SLSQP is slow where many
        facets meet. Points of the hull stay inside (it is convex).
        """
        x = _as_points(x)
        return x + fraction * (self.centre - x)

    def violation(self, x: ArrayLike) -> NDArray[np.float64]:
        """Largest ``A·x − b`` over the facets, ``(...)`` for ``x`` ``(..., 5)``.

        Negative inside (minus the distance to the nearest facet plane), positive outside.
        """
        x = _as_points(x)
        return np.max(x @ self.A.T - self.b, axis=-1)

    def contains(self, x: ArrayLike, tol: float = HULL_TOL) -> NDArray[np.bool_]:
        """Whether ``A·x ≤ b + tol`` for ``x`` ``(..., 5)``; returns ``(...)`` bool."""
        return self.violation(x) <= tol

    def pull_inside(self, x: ArrayLike, margin: float = 1e-12) -> NDArray[np.float64]:
        """Move points outside the hull radially towards :attr:`centre` onto it.

        Points with ``A·x ≤ b − margin`` are returned unchanged; others go to the
        point ``c + t·(x − c)`` with the largest ``t`` that keeps ``A·x ≤ b − margin``.
        This is cheap and exact; it is the nearest point only for tiny violations (use
        :meth:`project` for the nearest point).

        Parameters
        ----------
        x
            ``(..., 5)`` points.
        margin
            Slack, in units of x, kept from every facet plane.
        """
        x = _as_points(x)
        d = x - self.centre
        room = (self.b - margin) - self.A @ self.centre  # (m,), > 0
        # Facet i allows t ≤ room_i / (A_i·d) where A_i·d > 0, so the largest
        # admissible t is 1 / max(1, max_i A_i·d / room_i).
        reach = np.max(d @ (self.A / room[:, None]).T, axis=-1)
        t = 1.0 / np.maximum(reach, 1.0)
        return np.where((reach > 1.0)[..., None], self.centre + t[..., None] * d, x)

    def project(self, x: ArrayLike) -> NDArray[np.float64]:
        """The nearest point of the hull (Euclidean in x) to each of ``x`` ``(..., 5)``.

        Points inside are returned unchanged. Points outside solve the quadratic
        programme ``min ‖y − x‖²`` s.t. ``A·y ≤ b`` (:meth:`minimize`) from the radial
        projection; the result is guaranteed inside (``A·y ≤ b``).
        """
        x = _as_points(x)
        flat = x.reshape(-1, N_COMPONENTS)
        out = flat.copy()
        outside = self.violation(flat) > 0.0
        for i in np.flatnonzero(outside):
            target = flat[i].copy()
            start = self.pull_inside(target)

            def distance(
                y: NDArray[np.float64], t: NDArray[np.float64] = target
            ) -> tuple[float, NDArray[np.float64]]:
                d = y - t
                return float(d @ d), 2.0 * d

            candidate = self.minimize(distance, start, ftol=1e-14, maxiter=200, warm_restart=True).x
            # Never return something worse than the feasible start.
            if np.sum((candidate - target) ** 2) > np.sum((start - target) ** 2):
                candidate = start
            out[i] = candidate
        return out.reshape(x.shape)

    def minimize(
        self,
        fun: Callable[[NDArray[np.float64]], tuple[float, NDArray[np.float64]]],
        x_start: ArrayLike,
        constraints: Sequence[dict[str, Any]] = (),
        *,
        ftol: float = 1e-10,
        maxiter: int = 100,
        near: float = 0.0,
        add: int = 32,
        max_rounds: int = 8,
        exhaustive: bool = True,
        warm_restart: bool = False,
    ) -> HullOptimum:
        """Minimise a smooth function over the hull (SLSQP with a working set of facets).

        SLSQP's cost per iteration jumps (about 20-fold here) once a few hundred
        inequality constraints are passed, and only facets near the path can become
        active. So SLSQP first gets only a few facets that bound a polytope around the
        hull (:attr:`outer`) and those within ``near`` of the start. If its optimum
        violates other facets, the ``add`` most violated ones and those within
        ``near`` of the optimum pulled radially into the hull join the working set,
        and SLSQP restarts from ``x_start`` (or, with ``warm_restart`` and no further
        ``constraints``, from that pulled point: quicker, fine for a convex objective).
        After ``max_rounds`` rounds all facets are used. The returned point always
        satisfies ``A·x ≤ b``.

        Parameters
        ----------
        fun
            ``x (5,) -> (value, gradient (5,))``.
        x_start
            ``(5,)`` starting point (inside the hull for best results).
        constraints
            Further SLSQP constraints (dicts with ``type``, ``fun``, ``jac``).
        ftol, maxiter
            SLSQP's tolerance and iteration limit per round.
        near
            Distance (units of x) from a facet plane that puts the facet in the working
            set. The default 0 starts with the violated facets only (at a vertex where
            ~200 facets meet, including them all makes SLSQP slow).
        add
            Most violated facets added per round.
        max_rounds
            Rounds before falling back to all facets.
        exhaustive
            With ``False``, stop after ``max_rounds`` rounds instead (a quick attempt;
            the point is still pulled inside).
        warm_restart
            Restart rounds from the pulled optimum instead of ``x_start``.
        """
        x0 = np.asarray(x_start, dtype=np.float64).reshape(N_COMPONENTS).copy()
        working = (self.b - self.A @ x0) < near
        working[self.outer] = True
        start = x0
        nit = 0
        nfev = 0
        rounds = 0
        result: Any = None
        settled = False
        max_rounds = max(1, max_rounds)
        while True:
            rounds += 1
            if rounds > max_rounds:
                if not exhaustive:
                    rounds -= 1
                    break
                working[:] = True
            A = self.A[working]
            b = self.b[working]
            cons = list(constraints)
            if len(b):
                minus_a = -A
                cons.append(
                    {
                        "type": "ineq",
                        "fun": lambda y, A=A, b=b: b - A @ y,
                        "jac": lambda y, m=minus_a: m,
                    }
                )
            result = minimize(
                fun,
                start,
                jac=True,
                method="SLSQP",
                constraints=cons,
                options={"ftol": ftol, "maxiter": maxiter},
            )
            nit += int(result.nit)
            nfev += int(result.nfev)
            if not np.all(np.isfinite(result.x)):  # diverged: use every facet
                if working.all():
                    result.x = start.copy()
                    break
                working[:] = True
                continue
            gap = self.A @ result.x - self.b
            settled = bool(np.all(gap <= HULL_TOL))
            if settled or working.all():
                break
            outside = ~working & (gap > HULL_TOL)
            if not outside.any():  # only working facets violated: SLSQP's own tolerance
                settled = True
                break
            # Add the most violated facets and those near where the optimum was pulled
            # back to; a long path (e.g. to an extreme) would otherwise add hundreds.
            pulled = self.pull_inside(result.x)
            order = np.argsort(gap[outside])[::-1][:add]
            working[np.flatnonzero(outside)[order]] = True
            working |= (self.b - self.A @ pulled) < near
            # Restarting from the pulled optimum is faster but makes every start that
            # overshoots to the same place end alike (and breaks further constraints):
            # by default restart from the start, with the larger working set.
            start = pulled if warm_restart and not constraints else x0
        x = self.pull_inside(result.x)
        value, _ = fun(x)
        return HullOptimum(
            x=x,
            fun=float(value),
            success=bool(result.success) and settled,
            message=str(result.message) if settled else "stopped with facets still violated",
            nit=nit,
            nfev=nfev,
            rounds=rounds,
            n_facets_used=int(working.sum()),
        )

    def clamp(self, x: ArrayLike, tol: float = 0.0) -> tuple[NDArray[np.float64], bool]:
        """Return the nearest hull point to one point ``x`` ``(5,)`` and whether it moved.

        ``x`` is returned unchanged when ``A·x ≤ b + tol``.
        """
        point = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
        if bool(self.contains(point, tol)):
            return point.copy(), False
        return self.project(point), True

    def random_points(
        self, n: int, rng: np.random.Generator | int | None = None
    ) -> NDArray[np.float64]:
        """``n`` random convex combinations of the vertices (flat Dirichlet weights)."""
        generator = np.random.default_rng(rng)
        weights = generator.dirichlet(np.ones(len(self.vertices)), size=n)
        return weights @ self.vertices

    def facet_centroids(self) -> NDArray[np.float64]:
        """The centroid of each facet's 5 corner points, ``(m, 5)`` (on the boundary)."""
        return self.points[self.simplices].mean(axis=1)


@dataclass(frozen=True)
class HullOptimum:
    """Outcome of :meth:`Hull.minimize`.

    Attributes
    ----------
    x : ndarray, shape (5,)
        The optimum, inside the hull (``A·x ≤ b``).
    fun : float
        The objective at ``x``.
    success, message
        SLSQP's verdict on the last round (``False`` also when a quick attempt,
        ``exhaustive=False``, stopped with facets outside its working set violated).
    nit, nfev
        SLSQP iterations and function evaluations over all rounds.
    rounds
        Working-set rounds.
    n_facets_used
        Facets in the final working set.
    """

    x: NDArray[np.float64]
    fun: float
    success: bool
    message: str
    nit: int
    nfev: int
    rounds: int
    n_facets_used: int


def _as_points(x: ArrayLike) -> NDArray[np.float64]:
    array = np.asarray(x, dtype=np.float64)
    if array.shape[-1:] != (N_COMPONENTS,):
        raise InputError(
            f"points must have a last axis of length {N_COMPONENTS}, got shape {array.shape}"
        )
    return array


def _data_key() -> tuple[str, str]:
    """The data folders the MERL points come from (cheap to get; they can change in a
    session, the cache folder only says where the points are kept)."""
    return (str(config.serrano_dir()), str(config.merl_nbrdf_dir()))


def _compute_merl_coordinates(space: Any) -> tuple[list[str], NDArray[np.float64]]:
    """Names and ``(100, 5, 3)`` (L, a, b) coordinates of the presets as they open."""
    from concurrent.futures import ThreadPoolExecutor

    from . import nbrdf

    names = nbrdf.list_materials()

    def project(name: str) -> NDArray[np.float64]:
        # Exactly what Material.open(name) does: tabulate the preset, project it.
        return np.asarray(space.project(nbrdf.preset(name)).lab, dtype=np.float64)

    # Threads pay: numpy releases the GIL.
    with ThreadPoolExecutor(max_workers=N_THREADS) as pool:
        rows = list(pool.map(project, names))
    return names, np.stack(rows)


def _merl_points_path(space: Any, space_key: str) -> Path:
    # The space's key covers its inputs and build code; the projection and the preset
    # tabulation are hashed too, so a change to either recomputes the points.
    import inspect

    from . import nbrdf

    digest = hashlib.sha256(f"{MERL_POINTS_VERSION}\n{space_key}".encode())
    for obj in (type(space).project, nbrdf.preset, nbrdf._table_of):
        digest.update(inspect.getsource(obj).encode())
    return config.cache_dir() / f"merl-points-{space_key}-{digest.hexdigest()[:12]}.json"


@lru_cache(maxsize=4)
def _merl_coordinates_cached(key: tuple[str, str]) -> tuple[tuple[str, ...], bytes]:
    from .space import load_space, space_cache_key  # lazy: space imports this module

    space = load_space()
    space_key = space.key or space_cache_key()
    path = _merl_points_path(space, space_key)
    if path.is_file():
        try:
            data = json.loads(path.read_text())
            names = [str(n) for n in data["names"]]
            lab = np.asarray(data["lab"], dtype=np.float64)
            if lab.shape == (len(names), N_COMPONENTS, 3) and np.all(np.isfinite(lab)):
                return tuple(names), lab.tobytes()
            _log.warning("%s: malformed MERL points (shape %s); recomputing", path, lab.shape)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            _log.warning("%s: unreadable MERL points (%s); recomputing", path, exc)
    _log.info("projecting the MERL presets once for space %s", space_key)
    names, lab = _compute_merl_coordinates(space)
    # JSON floats round-trip float64 exactly (shortest repr), so the cached points
    # are bit-identical to what a preset opens with.
    payload = {"space": space_key, "names": names, "lab": lab.tolist()}
    _atomic_write_text(path, json.dumps(payload, indent=1))
    for old in path.parent.glob("merl-points-*.json"):
        if old != path:
            _log.info("removing stale MERL points %s", old)
            old.unlink(missing_ok=True)
    return tuple(names), lab.tobytes()


def merl_lab_coordinates() -> tuple[list[str], NDArray[np.float64]]:
    """(L, a, b) coordinates of every MERL preset as the project's space projects it.

    The same cached projections as :func:`merl_coordinates` (which is ``L / 100`` of
    these), for applications that need the colour components too (e.g.
    :func:`brdfedit.compare.similar`).

    Returns
    -------
    names
        The 100 preset names, sorted.
    lab
        ``(100, 5, 3)`` float64: per component, L (about −150..50), a and b.
    """
    names, raw = _merl_coordinates_cached(_data_key())
    return list(names), np.frombuffer(raw, dtype=np.float64).reshape(
        len(names), N_COMPONENTS, 3
    ).copy()


def merl_coordinates() -> tuple[list[str], NDArray[np.float64]]:
    """``x = L / 100`` of every MERL preset as the project's space projects it.

    These are the coordinates :meth:`brdfedit.material.Material.open` gives a preset
    (its neural BRDF tabulated on the MERL grid and projected, Tikhonov-damped, onto the
    space), not the published ones. Computed once per space (about a minute) and cached
    in :func:`brdfedit.config.cache_dir` as ``merl-points-<space key>-v<version>.json``.

    Returns
    -------
    names
        The 100 preset names, sorted.
    x
        ``(100, 5)`` float64 (roughly −1.5..0.5 per component).
    """
    names, lab = merl_lab_coordinates()
    return names, lab[:, :, 0] / 100.0


@lru_cache(maxsize=4)
def _load_hull_cached(key: tuple[str, str]) -> Hull:
    names, x = merl_coordinates()
    return Hull(x, tuple(names))


def load_hull() -> Hull:
    """The MERL hull: of our projections of the 100 presets (:func:`merl_coordinates`).

    Memoised per datasets and cache folder.
    """
    return _load_hull_cached(_data_key())


@lru_cache(maxsize=1)
def _load_published_hull_cached(directory: str) -> Hull:
    names, L = published_merl_coordinates(directory)
    return Hull(L / 100.0, tuple(names))


def load_published_hull() -> Hull:
    """The hull of the 94 published MERL coordinates (a cross-check; edits use load_hull)."""
    return _load_published_hull_cached(str(config.serrano_dir()))


# --------------------------------------------------------------------------------------
# Normalisation
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Normalisation:
    """Per-attribute minimum and maximum of the functionals inside the hull.

    Attributes
    ----------
    attributes : tuple of str
        Attribute keys, in the functionals' order.
    lo, hi : ndarray, shape (n,)
        Minimum and maximum of each raw functional over the hull.
    argmin, argmax : ndarray, shape (n, 5)
        Hull points (``x = L/100``) where they are attained.
    """

    attributes: tuple[str, ...]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    argmin: NDArray[np.float64]
    argmax: NDArray[np.float64]

    @property
    def scale(self) -> NDArray[np.float64]:
        """``1 / (hi − lo)``, ``(n,)``: d(normalised)/d(raw)."""
        return 1.0 / (self.hi - self.lo)

    def normalise(self, raw: ArrayLike) -> NDArray[np.float64]:
        """Raw functional values ``(..., n)`` → normalised ``(..., n)`` (0..1 in the hull)."""
        return (np.asarray(raw, dtype=np.float64) - self.lo) * self.scale

    def denormalise(self, value: ArrayLike) -> NDArray[np.float64]:
        """Normalised values ``(..., n)`` → raw functional values ``(..., n)``."""
        return np.asarray(value, dtype=np.float64) * (self.hi - self.lo) + self.lo

    def normalise_gradient(self, raw_gradient: ArrayLike) -> NDArray[np.float64]:
        """Raw gradients ``(..., n, 5)`` → gradients of the normalised values."""
        return np.asarray(raw_gradient, dtype=np.float64) * self.scale[:, None]

    def index(self, attribute: str | int | np.integer[Any]) -> int:
        """Position of an attribute given by key or index.

        Raises
        ------
        InputError
            For an unknown key or an index out of range.
        """
        if isinstance(attribute, (int, np.integer)) and not isinstance(attribute, bool):
            if 0 <= int(attribute) < len(self.attributes):
                return int(attribute)
            raise InputError(
                f"attribute index {attribute} out of range 0..{len(self.attributes) - 1}"
            )
        if isinstance(attribute, str) and attribute in self.attributes:
            return self.attributes.index(attribute)
        raise InputError(
            f"unknown attribute {attribute!r}; choose from {', '.join(self.attributes)}"
        )


def _released_attributes() -> tuple[str, ...]:
    from . import functionals as _functionals

    return tuple(_functionals.ATTRIBUTES)


def _released_functionals() -> Functionals:
    from . import functionals as _functionals

    loaded: Functionals = _functionals.load_released()
    return loaded


def _cache_key(hull: Hull, functionals: Functionals, attributes: Sequence[str]) -> str:
    digest = hashlib.sha256()
    digest.update(RANGES_VERSION.encode())
    # This code (the source beside a compiled module too, as in the standalone app).
    digest.update(Path(__file__).with_suffix(".py").read_bytes())
    # The inputs: the hull's points and the released files they and the networks came from.
    digest.update(np.ascontiguousarray(hull.points).tobytes())
    try:
        folder = config.serrano_dir()
        files = _projection_files(folder)
        rbf = folder / "trained_RBF"
        if rbf.is_dir():
            files += sorted(p for p in rbf.iterdir() if p.suffix == ".mat")
        for path in files:
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    except DatasetError as exc:
        # Without the released files the key rests on the probes below alone.
        _log.info("ranges cache key without the released files: %s", exc)
    # The functionals themselves, whatever their origin: their values at fixed probes.
    probes = np.concatenate([hull.points, hull.random_points(64, 12345)])
    digest.update(np.ascontiguousarray(functionals.evaluate(probes), dtype=np.float64).tobytes())
    digest.update("\n".join(attributes).encode())
    return digest.hexdigest()[:24]


def local_extreme(
    hull: Hull,
    functionals: Functionals,
    attribute: int,
    sign: float,
    start: ArrayLike,
    *,
    scale: float = 1.0,
    maxiter: int = 300,
) -> tuple[float, NDArray[np.float64]]:
    """Minimise ``sign·scale·φ_attribute`` over the hull from ``start`` (local SLSQP).

    The one extreme search of the package: the MERL ranges, the reach of a
    material's edit hull (:func:`brdfedit.gamut.reachable_ranges`) and the analytic
    editor's ranges. ``scale`` (> 0, e.g. a normalisation's) sets the units the
    objective, and so SLSQP's ``ftol`` (:data:`RANGE_SEARCH_FTOL`), is measured in.

    Returns
    -------
    value, x
        The raw functional value ``φ_attribute(x)`` at the optimum ``x`` ``(5,)``
        (inside the hull).
    """
    fast = getattr(functionals, "value_and_gradient_one", None)
    factor = sign * scale

    def objective(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        if fast is not None:  # brdfedit.functionals.RBFNetworks: one network, low overhead
            value, grad = fast(x, attribute)
        else:
            value, grad = functionals.evaluate(x)[attribute], functionals.gradient(x)[attribute]
        return factor * float(value), factor * np.asarray(grad, dtype=np.float64)

    # The optimum is inside the hull (A·x ≤ b): the extreme is attained there.
    x = hull.minimize(
        objective, start, ftol=RANGE_SEARCH_FTOL, maxiter=maxiter, near=RANGE_SEARCH_NEAR
    ).x
    return float(functionals.evaluate(x)[attribute]), x


def _compute_ranges(
    hull: Hull,
    functionals: Functionals,
    attributes: tuple[str, ...],
    n_random: int,
    n_best_starts: int,
    seed: int,
) -> tuple[Normalisation, dict[str, Any]]:
    candidates = np.concatenate(
        [hull.points, hull.facet_centroids(), hull.random_points(n_random, seed)]
    )
    values = functionals.evaluate(candidates)  # (c, n)
    n_attr = len(attributes)
    lo = np.empty(n_attr)
    hi = np.empty(n_attr)
    argmin = np.empty((n_attr, N_COMPONENTS))
    argmax = np.empty((n_attr, N_COMPONENTS))
    stats: dict[str, Any] = {"starts_per_extreme": [], "starts_at_best": []}
    for j in range(n_attr):
        for sign, best_out, arg_out in ((1.0, lo, argmin), (-1.0, hi, argmax)):
            score = sign * values[:, j]
            # All vertices, plus the most promising other candidates (facet centroids,
            # random interior points, the non-vertex MERL points).
            others = np.setdiff1d(np.arange(len(candidates)), hull.vertex_indices)
            others = others[np.argsort(score[others])[:n_best_starts]]
            # A vertex start is nudged 5 % towards the centre: SLSQP is slow at a vertex
            # where up to ~200 facets meet, and the vertex's own value is a candidate.
            starts = np.concatenate(
                [
                    hull.nudge(hull.vertices),
                    candidates[others],
                ]
            )
            # The candidates themselves are hull points: they bound the extreme too, so
            # every MERL material lands in [0, 1] by construction.
            best_i = int(np.argmin(score))
            best = float(score[best_i])
            best_x = candidates[best_i].copy()
            found = []
            for start in starts:
                value, x = local_extreme(hull, functionals, j, sign, start)
                found.append(sign * value)
                if sign * value < best:
                    best, best_x = sign * value, x
            found_arr = np.asarray(found)
            stats["starts_per_extreme"].append(len(starts))
            stats["starts_at_best"].append(int(np.sum(found_arr <= best + 1e-9 * (1 + abs(best)))))
            best_out[j] = sign * best
            arg_out[j] = best_x
    return Normalisation(attributes, lo, hi, argmin, argmax), stats


def normalisation_ranges(
    hull: Hull | None = None,
    functionals: Functionals | None = None,
    attributes: Sequence[str] | None = None,
    *,
    use_cache: bool = True,
    n_random: int = 4096,
    n_best_starts: int = 48,
    seed: int = 0,
) -> Normalisation:
    """Minimum and maximum of each functional inside the hull.

    How they are computed: the extremes of a smooth function over a polytope lie on
    its boundary unless they are interior critical points, and random convex
    combinations of the vertices concentrate in the interior, so sampling alone
    underestimates the range. We therefore

    1. evaluate the functional at a set of hull points: the 100 MERL materials (the 72
       vertices among them), the centroid of each of the 1,156 facets, and
       ``n_random`` random convex combinations of the vertices (flat Dirichlet weights,
       fixed seed);
    2. run a local constrained optimisation — SLSQP with the facet half-spaces
       ``A·x ≤ b`` as linear constraints and the functional's analytic gradient —
       once to minimise and once to maximise, from every vertex (moved 5 % of the way
       towards the mean of the vertices: SLSQP is slow to leave a vertex where up to
       ~200 facets meet) and from the ``n_best_starts`` best other points of step 1
       (lowest values for the minimum, highest for the maximum);
    3. pull each local optimum radially onto the hull if SLSQP left it marginally
       outside, so every extreme is attained at a point with ``A·x ≤ b``
       (:meth:`Hull.minimize` does this and passes SLSQP only the facets near the
       path, a working set, which gives the same optimum faster);
    4. take the minimum (maximum) over all optima and all points of step 1.

    With the defaults that is 72 + 48 = 120 local runs for each of the 28 extremes;
    the cache entry records (``stats``) how many runs reached each extreme, a measure
    of how robust it is.

    Because the MERL materials themselves are among the points of step 4, every MERL
    material normalises into [0, 1]. The result is cached in
    :func:`brdfedit.config.cache_dir` under a key hashing the released ``.mat`` files
    (projections and trained networks), the hull points, the functionals' values at
    fixed probe points, the attribute keys and this module's source.

    Parameters
    ----------
    hull
        Default :func:`load_hull`.
    functionals
        Default the released networks (:func:`brdfedit.functionals.load_released`).
    attributes
        Their keys; default :data:`brdfedit.functionals.ATTRIBUTES` (or ``f0``, ``f1``, …
        for functionals with another number of outputs).
    use_cache
        Read and write the cache.
    n_random, n_best_starts, seed
        Sampling settings of steps 1–2.
    """
    hull = load_hull() if hull is None else hull
    functionals = _released_functionals() if functionals is None else functionals
    n_out = int(np.shape(functionals.evaluate(hull.centre))[-1])
    if attributes is None:
        keys = _released_attributes()
        if len(keys) != n_out:  # other functionals: generic names
            keys = tuple(f"f{i}" for i in range(n_out))
    else:
        keys = tuple(attributes)
    if len(keys) != n_out:
        raise InputError(f"{len(keys)} attribute names for {n_out} functionals")
    settings = f"{n_random}-{n_best_starts}-{seed}"
    key = _cache_key(hull, functionals, keys) + "-" + settings
    path = config.cache_dir() / f"hull-ranges-{key}.json"
    if use_cache and path.is_file():
        cached = _read_ranges(path, keys, int(np.size(hull.centre)))
        if cached is not None:
            return cached
    result, stats = _compute_ranges(hull, functionals, keys, n_random, n_best_starts, seed)
    if use_cache:
        payload = {
            "attributes": list(result.attributes),
            "lo": result.lo.tolist(),
            "hi": result.hi.tolist(),
            "argmin": result.argmin.tolist(),
            "argmax": result.argmax.tolist(),
            "stats": stats,
        }
        _atomic_write_text(path, json.dumps(payload, indent=1))
    return result


def _read_ranges(path: Path, keys: tuple[str, ...], dim: int) -> Normalisation | None:
    """The ranges cached at ``path`` for ``keys`` over a ``dim``-dimensional hull, or
    None (logged) when the file is unreadable or not such ranges: wrong attributes or
    shapes, NaN/Inf, lo > hi (a tampered cache was used as it was)."""
    try:
        data = json.loads(path.read_text())
        arrays = [np.asarray(data[k], dtype=np.float64) for k in ("lo", "hi", "argmin", "argmax")]
        n = len(keys)
        if tuple(data["attributes"]) != keys:
            raise ValueError("other attributes")
        if [a.shape for a in arrays] != [(n,), (n,), (n, dim), (n, dim)]:
            raise ValueError(f"shapes {[a.shape for a in arrays]}")
        if not all(np.all(np.isfinite(a)) for a in arrays) or np.any(arrays[0] > arrays[1]):
            raise ValueError("values not finite, or lo > hi")
        return Normalisation(keys, *arrays)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        _log.info("damaged ranges cache %s is recomputed (%s)", path, exc)
        return None


def _atomic_write_text(path: Path, text: str) -> None:
    """The hull's cache writes, through the one atomic writer (a seam the tests use)."""
    fileio.write_text(path, text)


@lru_cache(maxsize=4)
def _load_normalisation_cached(key: tuple[str, str]) -> Normalisation:
    return normalisation_ranges()


def load_normalisation() -> Normalisation:
    """The ranges of the released functionals over :func:`load_hull` (memoised)."""
    return _load_normalisation_cached(_data_key())


def normalise(raw: ArrayLike) -> NDArray[np.float64]:
    """Raw released-functional values ``(..., 14)`` → normalised ``(..., 14)``."""
    return load_normalisation().normalise(raw)


def denormalise(value: ArrayLike) -> NDArray[np.float64]:
    """Normalised values ``(..., 14)`` → raw released-functional values ``(..., 14)``."""
    return load_normalisation().denormalise(value)
