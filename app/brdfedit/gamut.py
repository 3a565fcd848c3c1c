"""Where a material stands against the MERL gamut, its own edit hull, gamut mapping.

DESIGN §5.1. A measured material is plausible because it was measured, so the set an
edit of it may move in is its *edit hull*, ``conv(MERL points ∪ {x_source})``
(:func:`edit_hull_for`): the MERL hull itself for a material inside it, one more
vertex otherwise; the points of the user's collection (:mod:`brdfedit.collection`)
that lie outside the MERL hull join it too. Such a material can stay where it is, and
its edits move locally (towards or along the MERL set) instead of first jumping to the
MERL boundary.

Attribute values stay normalised on the MERL scale (min/max over the MERL hull), so
values outside [0, 1] are real and reported as such; :func:`reachable_ranges` gives
each attribute's range over an edit hull.

:func:`map_into_gamut` maps a material into the MERL hull keeping chosen attributes
(paper §7, Fig. 15): ``min Σ_{k∈keep} (ŷ_k(x) − ŷ_k(x₀))² + λ‖x − x₀‖²`` over the MERL
hull, λ = :data:`GAMUT_LAMBDA`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import QhullError

from .constants import HULL_TOL, LOCAL_NUDGE, N_COMPONENTS
from .errors import InputError
from .hull import Hull, local_extreme
from .solver import Solver

__all__ = [
    "COLLECTION_PREFIX",
    "DEFAULT_GAMUT",
    "GAMUTS",
    "GAMUT_LAMBDA",
    "INSIDE_TOL",
    "KEEP_TOL",
    "OUTSIDE_TOL",
    "GamutResult",
    "collection_points",
    "distance_to_hull",
    "edit_hull_for",
    "feasible_set_report",
    "map_into_gamut",
    "parse_keep",
    "reachable_ranges",
    "result_at",
]

_log = logging.getLogger(__name__)

#: The feasible sets an edit can use: ``"own"`` = the material's edit hull
#: (MERL hull plus its source point), ``"merl"`` = the MERL hull alone (the start is
#: first moved to its nearest point, the behaviour before issue 8).
GAMUTS = ("own", "merl")
DEFAULT_GAMUT = "own"
#: A source this far outside the MERL hull (largest facet violation, units of x) or
#: less counts as inside: the solver's own tolerance on hull membership.
INSIDE_TOL = HULL_TOL
#: A material whose source lies at most this far from the MERL hull (Euclidean, units
#: of x) is reported inside the MERL gamut. A saved table reads back a little away
#: from its coordinates (up to ~3e-3 outwards was seen for a point on the boundary), so
#: :meth:`brdfedit.material.Material.bring_into_gamut` moves a mapped state inwards
#: until its table reads back within half this distance.
OUTSIDE_TOL = 1e-4
#: Weight of the proximity term of the gamut mapping: small, it only breaks ties
#: towards the nearest point (a miss of 0.01 costs 1e-4, a move of 0.5 costs 2.5e-5).
GAMUT_LAMBDA = 1e-4
#: A kept attribute is "held" when within this distance of its value before (normalised).
KEEP_TOL = 0.01
#: Name of the extra vertex of an edit hull.
SOURCE_NAME = "source"
#: Prefix of the names of the collection's points in an edit hull (then the path).
COLLECTION_PREFIX = "collection:"
#: Fractions along the segments source → MERL vertex sampled to seed the range search.
_SEGMENT_FRACTIONS = (0.05, 0.2, 0.5)
#: Up to this many kept attributes, the gamut mapping also starts near their extremes.
_EXTREME_STARTS_UP_TO = 3


@dataclass(frozen=True)
class GamutResult:
    """Outcome of :func:`map_into_gamut` / :meth:`Material.bring_into_gamut`.

    Attributes
    ----------
    before, after
        All 14 normalised attributes before and after (MERL scale; may leave [0, 1]).
    distance
        Distance moved, ``‖x_after − x_before‖`` in x = L/100.
    kept
        For each attribute asked to be kept, whether it is within :data:`KEEP_TOL`.
    message
        One line for a user; says which kept attributes could not be held and why.
    x
        The new point ``(5,)``, inside the MERL hull.
    moved
        Whether the material moved (it was outside the MERL hull).
    readback_distance
        Distance from the MERL hull of the point the saved table reads back as (what
        ``brdfedit info`` reports for the file); None where not computed.
    """

    before: dict[str, float]
    after: dict[str, float]
    distance: float
    kept: dict[str, bool]
    message: str
    x: NDArray[np.float64] = field(default_factory=lambda: np.zeros(N_COMPONENTS))
    moved: bool = False
    readback_distance: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for ``brdfedit gamut --json``)."""
        return {
            "before": dict(self.before),
            "after": dict(self.after),
            "distance": float(self.distance),
            "kept": dict(self.kept),
            "message": self.message,
            "moved": self.moved,
            "L_after": [float(100.0 * v) for v in self.x],
            "gamut_distance_after": self.readback_distance,
        }


def distance_to_hull(hull: Hull, x: ArrayLike) -> float:
    """Euclidean distance (units of x) from ``x`` ``(5,)`` to ``hull``; 0 inside."""
    point = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
    if float(hull.violation(point)) <= INSIDE_TOL:
        return 0.0
    return float(np.linalg.norm(hull.project(point) - point))


def collection_points() -> tuple[tuple[str, ...], NDArray[np.float64]]:
    """The user's collection's usable points (paths, ``(n, 5)``), none if it cannot be
    read (logged): :func:`brdfedit.collection.feasible_points`."""
    from .collection import feasible_points
    from .errors import BrdfEditError

    try:
        return feasible_points()
    except (BrdfEditError, OSError) as exc:
        _log.warning("the collection's points are not used: %s", exc)
        return (), np.zeros((0, N_COMPONENTS))


def edit_hull_for(
    x_source: ArrayLike,
    merl_hull: Hull,
    extra: tuple[Sequence[str], ArrayLike] | None = None,
) -> Hull:
    """The hull a material's edits move in: ``conv(MERL ∪ collection ∪ {x_source})``.

    DESIGN §5.1: the MERL points, the user's own collection (``extra``: names and
    ``(n, 5)`` points; default :func:`collection_points`) and the source. Points of
    the collection inside the MERL hull add nothing and are left out; a collection
    point is named :data:`COLLECTION_PREFIX` + its path. With no point outside the MERL
    hull (within :data:`INSIDE_TOL`) the result is ``merl_hull`` itself (same object).
    Otherwise Qhull runs on the MERL points, the collection's outside points and the
    source (always last); if Qhull fails (degenerate input) the MERL hull is returned
    and the failure logged, so edits fall back to clamping.
    """
    point = np.asarray(x_source, dtype=np.float64).reshape(N_COMPONENTS)
    if not np.all(np.isfinite(point)):
        raise InputError(f"source point must be finite, found {point}")
    names, raw = collection_points() if extra is None else extra
    points = np.asarray(raw, dtype=np.float64).reshape(-1, N_COMPONENTS)
    keep = [
        i
        for i in range(points.shape[0])
        if np.all(np.isfinite(points[i])) and float(merl_hull.violation(points[i])) > INSIDE_TOL
    ]
    if float(merl_hull.violation(point)) <= INSIDE_TOL and not keep:
        return merl_hull
    try:
        return Hull(
            np.vstack([merl_hull.points, points[keep], point[None, :]]),
            (
                *merl_hull.names,
                *(f"{COLLECTION_PREFIX}{names[i]}" for i in keep),
                SOURCE_NAME,
            ),
        )
    except (QhullError, InputError) as exc:
        _log.warning("edit hull with the source point failed (%s); using the MERL hull", exc)
        return merl_hull


def feasible_set_report(edit_hull: Hull, merl_hull: Hull) -> dict[str, Any]:
    """Which points span an edit hull, for ``info --json``.

    Returns
    -------
    dict
        ``merl``: number of MERL points; ``collection``: paths of the collection's
        points in it (those outside the MERL hull); ``source``: whether the source is
        one of its points (it lies outside the MERL hull, or collection points are in
        use); ``vertices``: how many points of each kind are vertices of it.
    """
    n_merl = merl_hull.points.shape[0]
    names = edit_hull.names
    extra = list(names[n_merl:]) if edit_hull is not merl_hull else []
    collection = [n.removeprefix(COLLECTION_PREFIX) for n in extra if n != SOURCE_NAME]
    vertex_names = [names[i] for i in edit_hull.vertex_indices] if names else []
    return {
        "merl": int(n_merl),
        "collection": collection,
        "source": SOURCE_NAME in extra,
        "vertices": {
            "merl": sum(1 for i in edit_hull.vertex_indices if i < n_merl),
            "collection": [
                n.removeprefix(COLLECTION_PREFIX)
                for n in vertex_names
                if n.startswith(COLLECTION_PREFIX)
            ],
            "source": SOURCE_NAME in vertex_names,
        },
    }


def reachable_ranges(
    edit_hull: Hull, merl_hull: Hull, solver: Solver
) -> dict[str, tuple[float, float]]:
    """Normalised (MERL-scale) minimum and maximum of each attribute over ``edit_hull``.

    Over the MERL hull they are (0, 1) by the normalisation's definition, so an edit
    hull equal to it returns that. Otherwise the edit hull is the MERL hull plus the
    cone of segments from the source to it, and its extremes are those of the MERL
    hull or lie in that extra part. The extra part is searched: each attribute is
    evaluated at the source and along the segments from it to every MERL vertex
    (fractions :data:`_SEGMENT_FRACTIONS`), and a local SLSQP over the edit hull
    (:func:`brdfedit.hull.local_extreme`) runs from the best two of those and from the source
    (moved :data:`~brdfedit.constants.LOCAL_NUDGE` towards the centre). The result is
    the MERL range widened by the best value found.

    Parameters
    ----------
    edit_hull, merl_hull
        The material's edit hull and the MERL hull.
    solver
        Gives the functionals and the MERL normalisation.
    """
    names = solver.attributes
    if edit_hull is merl_hull:
        return {k: (0.0, 1.0) for k in names}
    source = edit_hull.points[-1]
    # The collection's points (between the MERL points and the source) span the rest.
    extra = edit_hull.points[merl_hull.points.shape[0] : -1]
    vertices = np.vstack([merl_hull.vertices, extra])
    along = [source + t * (vertices - source) for t in _SEGMENT_FRACTIONS]
    candidates = np.concatenate([source[None, :], extra, *along])
    values = solver.values(candidates)
    norm = solver.normalisation
    out: dict[str, tuple[float, float]] = {}
    for j, key in enumerate(names):
        scale = float(norm.scale[j])
        low, high = 0.0, 1.0
        for sign in (1.0, -1.0):
            score = sign * values[:, j]
            best = float(np.min(score))
            order = np.argsort(score)[:2]
            starts = [edit_hull.nudge(source, LOCAL_NUDGE), *candidates[order]]
            for start in starts:
                # On the normalised scale (scale), so that ftol means the same for
                # every attribute.
                _, x = local_extreme(
                    edit_hull, solver.functionals, j, sign, start, scale=scale, maxiter=150
                )
                value = float(solver.values(x)[j])
                best = min(best, sign * value)
            if sign > 0:
                low = min(low, best)
            else:
                high = max(high, -best)
        out[key] = (float(low), float(high))
    return out


def parse_keep(keep: Sequence[str] | str | None, attributes: Sequence[str]) -> tuple[str, ...]:
    """The attributes to keep: ``None``/``"none"``/empty → none (geometric nearest),
    ``"all"`` → all, ``"a,b"`` or a sequence of names → those.

    Raises
    ------
    InputError
        For an unknown attribute name.
    """
    if keep is None:
        return ()
    if isinstance(keep, str):
        text = keep.strip()
        if text in ("", "none"):
            return ()
        if text == "all":
            return tuple(attributes)
        items = [p.strip() for p in text.split(",") if p.strip()]
    else:
        items = [str(k) for k in keep]
        if items == ["all"]:
            return tuple(attributes)
        if items == ["none"]:
            return ()
    out: list[str] = []
    for name in items:
        if name not in attributes:
            raise InputError(f"unknown attribute {name!r} to keep (known: {', '.join(attributes)})")
        if name not in out:
            out.append(name)
    return tuple(out)


def map_into_gamut(
    x: ArrayLike,
    keep: Sequence[str] | str | None,
    merl_hull: Hull,
    solver: Solver,
    lam: float = GAMUT_LAMBDA,
) -> GamutResult:
    """Map ``x`` into the MERL hull keeping chosen attributes as close as possible.

    Solves ``min Σ_{k∈keep} (ŷ_k(y) − ŷ_k(x))² + λ‖y − x‖²`` s.t. ``y ∈ merl_hull``
    (DESIGN §5.1). With nothing to keep it is the nearest hull point (Euclidean in x);
    with ``keep="all"`` the nearest point in attribute space. The objective has
    several local minima, so SLSQP (:meth:`Hull.minimize`) runs from the nearest
    hull point, from the two MERL-hull sample points (the solver's
    :meth:`~brdfedit.solver.Solver.sample_table`: MERL points, facet centroids, random
    points on the facets and inside) with the lowest objective, and the best optimum
    is kept.

    Parameters
    ----------
    x
        ``(5,)`` the material's point (L/100).
    keep
        See :func:`parse_keep`.
    merl_hull
        The MERL hull.
    solver
        Its functionals and the MERL normalisation.
    lam
        λ (units: normalised² per x²).

    Returns
    -------
    GamutResult
        A point inside the MERL hull; ``x`` itself when it is already inside.
    """
    point = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
    names = solver.attributes
    keys = parse_keep(keep, names)
    idx = [names.index(k) for k in keys]
    before_values = solver.values(point)
    before = {k: float(v) for k, v in zip(names, before_values, strict=True)}
    if float(merl_hull.violation(point)) <= INSIDE_TOL:
        return GamutResult(
            before,
            dict(before),
            0.0,
            {k: True for k in keys},
            "already inside the MERL gamut: nothing to do",
            point.copy(),
            False,
        )
    nearest = merl_hull.project(point)
    best = nearest
    norm = solver.normalisation
    if idx:
        goal = before_values[idx]
        funcs = solver.functionals

        def objective(y: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
            r = norm.normalise(funcs.evaluate(y))[idx] - goal
            jac = norm.normalise_gradient(funcs.gradient(y))[idx]
            d = y - point
            return float(r @ r + lam * (d @ d)), 2.0 * (r @ jac) + 2.0 * lam * d

        # The solver's own sample of its hull, values included (computed once per
        # solver); only those in merl_hull, should the solver's hull be another.
        seeds, seed_values = solver.sample_table()
        if solver.hull is not merl_hull:
            inside = merl_hull.contains(seeds)
            seeds, seed_values = seeds[inside], seed_values[inside]
        seed_values = seed_values[:, idx]
        score = np.sum((seed_values - goal) ** 2, axis=1) + lam * np.sum(
            (seeds - point) ** 2, axis=1
        )
        starts = [nearest, *merl_hull.nudge(seeds[np.argsort(score)[:2]], LOCAL_NUDGE)]
        if len(idx) <= _EXTREME_STARTS_UP_TO:
            # Towards where each kept attribute's MERL extreme on the side of its old
            # value is attained: the kept value is on the segment from there.
            at_nearest = solver.values(nearest)[idx]
            for j, g, c in zip(idx, goal, at_nearest, strict=True):
                extreme = norm.argmax[j] if g > c else norm.argmin[j]
                starts.append(merl_hull.nudge(extreme, LOCAL_NUDGE))
        best_value = objective(nearest)[0]
        for start in starts:
            opt = merl_hull.minimize(objective, start, ftol=1e-12, maxiter=200)
            value = objective(opt.x)[0]
            if value < best_value:
                best, best_value = opt.x, value
    return result_at(best, point, before, keys, solver)


def result_at(
    x: ArrayLike,
    x_before: ArrayLike,
    before: dict[str, float],
    keep: Sequence[str],
    solver: Solver,
) -> GamutResult:
    """The :class:`GamutResult` of a move from ``x_before`` to ``x`` (both ``(5,)``):
    the attributes at ``x``, which of ``keep`` are held within :data:`KEEP_TOL` of
    ``before``, the distance and the message.

    :func:`map_into_gamut` describes its optimum with it, and
    :meth:`brdfedit.material.Material.bring_into_gamut` the point the saved file
    reads back as.
    """
    point = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
    names = solver.attributes
    keys = list(keep)
    after_values = solver.values(point)
    after = {k: float(v) for k, v in zip(names, after_values, strict=True)}
    kept = {k: bool(abs(after[k] - before[k]) <= KEEP_TOL) for k in keys}
    distance = float(np.linalg.norm(point - np.asarray(x_before, dtype=np.float64)))
    notes: list[str] = []
    if not keys:
        notes.append(f"moved to the nearest point of the MERL gamut ({distance:.3g} in x)")
    else:
        held = [k for k in keys if kept[k]]
        missed = [k for k in keys if not kept[k]]
        if held:
            notes.append(f"kept {', '.join(held)} within {KEEP_TOL:g}")
        for k in missed:
            notes.append(
                f"{k}: cannot be kept within {KEEP_TOL:g} inside the MERL gamut"
                f"{' together with the other kept attributes' if len(keys) > 1 else ''} "
                f"(was {before[k]:.3f}, closest {after[k]:.3f})"
            )
        notes.append(f"moved {distance:.3g} in x")
    return GamutResult(before, after, distance, kept, "; ".join(notes), point.copy(), True)
