"""Set perceptual attributes to targets by moving inside the hull.

An edit starts from a material's ``x`` (``L / 100`` of its 5 components), sets some
normalised attributes ŷ_k to targets y_k, optionally holds others at their current
values, and returns a new ``x`` inside a hull — the convex hull of the MERL materials
(:mod:`brdfedit.hull`), or a material's own edit hull, that hull plus the material's
source point (:mod:`brdfedit.gamut`) — preferring the solution nearest the start
(DESIGN §5, §5.1).

Method (:meth:`Solver.solve`):

1. A start outside the hull (a material from elsewhere edited in the MERL hull) is
   first moved to the nearest hull point; the message says so. Held values are those at this start.
2. *Nearest point attaining the targets*: minimise ``‖x − x_s‖²`` subject to
   ``ŷ_k(x) = y_k`` for the targets, ``ŷ_h(x) = ŷ_h(x_s)`` for the held attributes
   and ``A·x ≤ b`` — SLSQP with analytic Jacobians, given only the facets near the
   path (:meth:`brdfedit.hull.Hull.minimize`). This alone settles most edits.
3. If that fails (targets out of reach, or SLSQP stalls), *best attainable*: minimise
   ``Σ_k (ŷ_k(x) − y_k)² + μ‖x − x_s‖²`` (μ = 1e-6) subject to the holds and the
   hull, from the start, from (near) where each target's extreme is attained and
   from the two of a fixed set of ~7,500 hull points (MERL points,
   facet centroids, random points on the facets and inside) that best fit the targets
   and holds; for a single target without holds, the segment from the start to that
   extreme (inside the hull, which is convex) holds a point attaining the target,
   found by root finding. If the best residual attains the targets, step 2 is rerun
   from that point to get back near the start.
4. *Trust region* (only for a solver given ``trust_per_unit``: the edit hull of a
   material from outside the MERL gamut, DESIGN §5.1): when the point found lies
   further from the start than ``r = max(TRUST_RADIUS_MIN, trust_per_unit · Δ)``
   (Δ the largest requested change), the best attainable point within the ball
   ``‖x − x_s‖ ≤ r`` is taken instead (stage 3's objective with that constraint), the
   target is reported not reached and the message says how far it would have moved.
   So such a material never jumps: an edit moves it no further than the same edit
   moves the in-hull MERL presets (see :data:`TRUST_PER_UNIT`).
5. The result is checked against every facet (``A·x ≤ b``; pulled radially inside
   otherwise) and each target is reported reached when within ``tol`` (0.01).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from numbers import Real
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from .constants import HULL_TOL, N_COMPONENTS
from .errors import InputError
from .hull import Functionals, Hull, Normalisation, load_hull, load_normalisation
from .hull import normalisation_ranges as _normalisation_ranges

__all__ = [
    "LARGE_MOVE",
    "LOCK_TOL",
    "OTHERS_MODES",
    "TRUST_PER_UNIT",
    "TRUST_RADIUS_MIN",
    "HeldMove",
    "SolveResult",
    "Solver",
    "TargetBounds",
    "default_solver",
    "solve",
]

#: Internal accuracy the optimiser aims for (well inside the reported ``tol``).
_ACCURACY = 1e-4
#: Weight of the proximity term in the best-attainable stage.
_MU = 1e-6
#: A move longer than this (units of x = L/100; the MERL points span about 1.5 per
#: component) is reported in the message: a different material, not a nudge.
LARGE_MOVE = 0.4
#: Fraction of the trust radius at which the in-ball search starts along the
#: segment towards the far solution, and how far towards that point it starts from
#: the start itself.
_INSIDE_BALL = 0.999
_INSIDE_BALL_NUDGE = 0.05
#: Trust radius per unit of requested attribute change (units of x per normalised
#: unit) for edits of a material from outside the MERL gamut: r = 5·|Δy|, so 0.25 for
#: a ±0.05 edit and 0.5 for ±0.1. Measured (benchmarks/bench_gamut.py): the same
#: single-attribute edits on the 100 in-hull presets move ‖Δx‖/|Δy| = median 1.66,
#: p90 5.3 (±0.05) and 4.9 (±0.1), p99 18 and 12, so 90 % of in-hull edits of that size
#: move no further. With it, no edit of the 11 out-of-gamut test materials changes
#: another attribute more than the same edit does on an in-hull preset (10 of 548 did
#: without it, by moves of 0.46-1.9).
TRUST_PER_UNIT = 5.0
#: Smallest trust radius (units of x), so that a tiny request may still move a little.
TRUST_RADIUS_MIN = 0.01
#: Largest change of a locked attribute any move may make (normalised units): the lock
#: rule (:meth:`Solver.hold_near`) aims at the solver's internal accuracy (1e-4).
LOCK_TOL = 0.005
#: How the attributes neither set nor held may move in an edit: ``"free"`` (the nearest
#: point in x attaining the targets: the others follow the correlations of the space)
#: or ``"still"`` (the point attaining them that changes the others least, DESIGN §10).
OTHERS_MODES = ("free", "still")
#: Weight of ``‖x − x_s‖²`` against the others' squared change in the ``still``
#: objective: breaks ties (directions that move no attribute) towards the start.
_STILL_MU = 1e-4

#: ``(lo, hi)`` bounds of the targets, each ``(n_attributes,)`` or a scalar.
TargetBounds = tuple[ArrayLike, ArrayLike]


@dataclass(frozen=True)
class SolveResult:
    """Outcome of an edit.

    Attributes
    ----------
    x : ndarray, shape (5,)
        The new point (``L / 100``), inside the hull (``A·x ≤ b + 1e-9``).
    reached : dict of str to bool
        For each target, whether it is met within ``tol``.
    achieved : dict of str to float
        For each target, the normalised value at ``x`` (the nearest reachable one when
        not reached).
    inside_hull : bool
        Whether ``x`` satisfies ``A·x ≤ b + 1e-9`` (always true unless a bug).
    iterations : int
        SLSQP iterations, all stages together.
    solve_ms : float
        Wall-clock time of the solve, milliseconds.
    message : str
        One line for a user, e.g. ``"metallic: target 0.95 unreachable inside the
        hull; nearest reachable 0.81"``.
    held : dict of str to float
        For each held attribute, its normalised value at ``x``.
    held_drift : dict of str to float
        For each held attribute, ``|ŷ(x) − ŷ(start)|`` (≤ ``tol`` when respected).
    start : ndarray, shape (5,)
        The start actually used (``x0`` or its nearest hull point).
    start_clamped : bool
        Whether ``x0`` was outside the hull and moved.
    values : ndarray, shape (n_attributes,)
        All normalised attributes at ``x``.
    trust_radius : float or None
        The largest move allowed for this edit (units of x), or ``None`` when the
        solver has no trust region (materials inside the MERL gamut).
    stopped_local : bool
        Whether the point attaining the targets lay beyond ``trust_radius`` and the
        edit stopped at the best point within it.
    others : str
        The mode the attributes neither set nor held moved in (:data:`OTHERS_MODES`).
    others_moved : dict of str to float
        For each attribute neither set nor held, its change ``ŷ(x) − ŷ(start)``
        (normalised): what the edit cost the others.
    """

    x: NDArray[np.float64]
    reached: dict[str, bool]
    achieved: dict[str, float]
    inside_hull: bool
    iterations: int
    solve_ms: float
    message: str
    held: dict[str, float] = field(default_factory=dict)
    held_drift: dict[str, float] = field(default_factory=dict)
    start: NDArray[np.float64] = field(default_factory=lambda: np.zeros(N_COMPONENTS))
    start_clamped: bool = False
    values: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    trust_radius: float | None = None
    stopped_local: bool = False
    others: str = "free"
    others_moved: dict[str, float] = field(default_factory=dict)

    @property
    def others_max(self) -> float:
        """Largest ``|Δŷ|`` of the attributes neither set nor held (0.0 when none)."""
        return max((abs(v) for v in self.others_moved.values()), default=0.0)


@dataclass(frozen=True)
class HeldMove:
    """Outcome of the lock rule (:meth:`Solver.hold_near`).

    Attributes
    ----------
    x : ndarray, shape (5,)
        The point to move to: the proposal itself when it keeps the held attributes,
        else the nearest point to it that does (or the reference when none does).
    held : bool
        Whether every held attribute stays within :data:`LOCK_TOL` of its value at the
        reference.
    drift : dict of str to float
        For each held attribute, ``|ŷ(x) − ŷ(reference)|`` (normalised).
    adjusted : bool
        Whether ``x`` differs from the proposal (the rule moved it).
    blocked : bool
        Whether no point keeping them was found near the proposal, so ``x`` is the
        reference (the move cannot be made with these locks).
    """

    x: NDArray[np.float64]
    held: bool
    drift: dict[str, float]
    adjusted: bool
    blocked: bool = False


class _Model:
    """Normalised values and Jacobian of a few attributes, memoised on the last x.

    Uses the functionals' single-network fast path (``value_and_gradient_one``) or a
    sub-stack (``functionals[indices]``) when they offer them (the released
    :class:`brdfedit.functionals.RBFNetworks` do), else full ``evaluate``/``gradient``.
    """

    def __init__(
        self,
        functionals: Functionals,
        indices: Sequence[int],
        lo: NDArray[np.float64],
        scale: NDArray[np.float64],
        substack: Callable[[tuple[int, ...]], Any] | None,
    ) -> None:
        self.indices = tuple(indices)
        self._lo = lo[list(self.indices)]
        self._scale = scale[list(self.indices)]
        self._key: bytes | None = None
        self._values = np.zeros(len(self.indices))
        self._jac = np.zeros((len(self.indices), N_COMPONENTS))
        one = getattr(functionals, "value_and_gradient_one", None)
        if len(self.indices) == 1 and one is not None:
            index = self.indices[0]

            def compute(x: NDArray[np.float64]) -> tuple[Any, Any]:
                value, grad = one(x, index)
                return np.array([value]), np.asarray(grad)[None, :]

        elif substack is not None:
            sub = substack(self.indices)

            def compute(x: NDArray[np.float64]) -> tuple[Any, Any]:
                values, grads = sub.value_and_gradient(x)
                return values, grads

        else:
            columns = list(self.indices)

            def compute(x: NDArray[np.float64]) -> tuple[Any, Any]:
                return functionals.evaluate(x)[columns], functionals.gradient(x)[columns]

        self._compute = compute

    def _update(self, x: NDArray[np.float64]) -> None:
        key = x.tobytes()
        if key != self._key:
            values, grads = self._compute(x)
            self._values = (np.asarray(values, dtype=np.float64) - self._lo) * self._scale
            self._jac = np.asarray(grads, dtype=np.float64) * self._scale[:, None]
            self._key = key

    def values(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self._update(x)
        return self._values

    def jac(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self._update(x)
        return self._jac


@dataclass(frozen=True, eq=False)
class _Request:
    """One solve: targets ``y`` of attributes ``t_idx`` and holds ``h_idx`` at
    ``held_target``, from ``start``; ``model`` evaluates the targets then the holds."""

    start: NDArray[np.float64]
    t_idx: list[int]
    y: NDArray[np.float64]
    h_idx: list[int]
    held_target: NDArray[np.float64]
    model: _Model

    def residual(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """Stage 3's objective ``‖ŷ_t(x) − y‖² + μ‖x − start‖²`` and its gradient."""
        nt = len(self.t_idx)
        r = self.model.values(x)[:nt] - self.y
        d = x - self.start
        grad = 2.0 * (r @ self.model.jac(x)[:nt]) + 2.0 * _MU * d
        return float(r @ r + _MU * (d @ d)), grad

    def hold_constraints(self) -> list[dict[str, Any]]:
        """SLSQP equality constraints keeping the held attributes (none without holds)."""
        if not self.h_idx:
            return []
        nt = len(self.t_idx)
        return [
            {
                "type": "eq",
                "fun": lambda x: self.model.values(x)[nt:] - self.held_target,
                "jac": lambda x: self.model.jac(x)[nt:],
            }
        ]

    def rank(self, x: NDArray[np.float64]) -> tuple[float, float]:
        """Sort key of a candidate: the target residual (to 1e-4), then closeness to the start."""
        r = self.model.values(x)[: len(self.t_idx)] - self.y
        return round(math.sqrt(float(r @ r)), 4), float(np.sum((x - self.start) ** 2))


class Solver:
    """Edits inside a hull with a set of functionals and their normalisation.

    Parameters
    ----------
    hull
        Default :func:`brdfedit.hull.load_hull`.
    functionals
        Default the released networks.
    normalisation
        Default the ranges of ``functionals`` over ``hull``
        (:func:`brdfedit.hull.normalisation_ranges`).
    tol
        A target is reached, and a hold respected, within this distance (normalised).
    target_bounds
        ``(lo, hi)``, each ``(n_attributes,)``: the targets accepted per attribute
        (normalised). Default [0, 1], the range over the MERL hull; a hull that
        reaches further (a material's own edit hull) may accept more. Or a function
        giving them, asked only when a target falls outside [0, 1] (and then kept),
        for a reach that is costly to find; its bounds must include [0, 1].
    target_note
        Says in a refusal what the bounds are, e.g. ``"what the MERL hull spans"``.
    trust_per_unit
        ``None`` (default): no trust region. Otherwise an edit moves at most
        ``max(TRUST_RADIUS_MIN, trust_per_unit · Δ)`` in x, Δ the largest requested
        change of a target (normalised); see the module docstring, step 4.
    """

    def __init__(
        self,
        hull: Hull | None = None,
        functionals: Functionals | None = None,
        normalisation: Normalisation | None = None,
        tol: float = 0.01,
        target_bounds: TargetBounds | Callable[[], TargetBounds] | None = None,
        trust_per_unit: float | None = None,
        target_note: str = "",
    ) -> None:
        if functionals is None:
            from . import functionals as _functionals

            functionals = _functionals.load_released()
        self.hull = load_hull() if hull is None else hull
        self.functionals: Functionals = functionals
        if normalisation is None:
            normalisation = _normalisation_ranges(self.hull, self.functionals)
        self.normalisation = normalisation
        self.attributes = normalisation.attributes
        self.tol = float(tol)
        self.trust_per_unit = None if trust_per_unit is None else float(trust_per_unit)
        self.target_note = str(target_note)
        self._bounds: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._bounds_source: Callable[[], TargetBounds] | None = None
        if callable(target_bounds):
            self._bounds_source = target_bounds
        else:
            self._set_bounds(target_bounds)
        self._lo = np.asarray(normalisation.lo, dtype=np.float64)
        self._scale = np.asarray(normalisation.scale, dtype=np.float64)
        self._models: dict[tuple[int, ...], _Model] = {}
        getitem = getattr(functionals, "__getitem__", None)
        has_stack = getitem is not None and hasattr(functionals, "value_and_gradient")
        self._substack: Callable[[tuple[int, ...]], Any] | None = None
        if has_stack and getitem is not None:
            self._substack = lambda idx: getitem(list(idx))
        self._samples: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def _set_bounds(self, bounds: TargetBounds | None) -> None:
        n_attr = len(self.attributes)
        if bounds is None:
            self._bounds = (np.zeros(n_attr), np.ones(n_attr))
        else:
            lo = np.broadcast_to(np.asarray(bounds[0], float), n_attr).copy()
            hi = np.broadcast_to(np.asarray(bounds[1], float), n_attr).copy()
            self._bounds = (lo, hi)

    def _resolved_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if self._bounds is None and self._bounds_source is not None:
            self._set_bounds(self._bounds_source())
        assert self._bounds is not None  # set in __init__ or just now
        return self._bounds

    @property
    def target_lo(self) -> NDArray[np.float64]:
        """Smallest target accepted per attribute, ``(n_attributes,)`` (normalised)."""
        return self._resolved_bounds()[0]

    @property
    def target_hi(self) -> NDArray[np.float64]:
        """Largest target accepted per attribute, ``(n_attributes,)`` (normalised)."""
        return self._resolved_bounds()[1]

    def target_range(self, key: str | int) -> tuple[float, float]:
        """``(lo, hi)``: the targets accepted for attribute ``key`` (name or index)."""
        index = self._index(key)
        return float(self.target_lo[index]), float(self.target_hi[index])

    def check_target(self, key: str | int, value: object) -> float:
        """``value`` as a target of attribute ``key``, if accepted (the one rule).

        Raises
        ------
        InputError
            For a value that is not a number, or outside :meth:`target_range` (a lazy
            ``target_bounds`` is asked only for a value outside [0, 1]).
        """
        name = self.attributes[self._index(key)]
        if isinstance(value, bool) or not isinstance(value, Real):
            raise InputError(f"target for {name!r} must be a number, got {value!r}")
        number = float(value)
        if self._bounds is None and 0.0 <= number <= 1.0:
            return number  # inside every range: no need to find the reach
        lo, hi = self.target_range(key)
        if not (math.isfinite(number) and lo <= number <= hi):
            note = f" ({self.target_note})" if self.target_note else ""
            raise InputError(
                f"target for {name!r} must be in [{lo:.4g}, {hi:.4g}]{note}, got {value!r}"
            )
        return number

    def sample_table(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Hull points ``(s, 5)`` and their normalised values ``(s, n_attributes)``, to
        seed searches over the hull (the best-attainable stage, the gamut mapping).

        The MERL points, the facet centroids, four random points on each facet (the
        extremes lie on the boundary) and 2,000 random interior points; fixed seed.
        Computed once per solver; the arrays are shared, so read-only.
        """
        if self._samples is None:
            hull = self.hull
            rng = np.random.default_rng(20160701)
            weights = rng.dirichlet(np.ones(N_COMPONENTS), size=(4, hull.n_facets))
            on_facets = np.einsum("rfk,fkd->rfd", weights, hull.points[hull.simplices])
            points = np.concatenate(
                [
                    hull.points,
                    hull.facet_centroids(),
                    on_facets.reshape(-1, N_COMPONENTS),
                    hull.random_points(2000, rng),
                ]
            )
            points = hull.pull_inside(points)
            values = self.values(points)
            points.setflags(write=False)
            values.setflags(write=False)
            self._samples = (points, values)
        return self._samples

    # -- helpers -----------------------------------------------------------------------------

    def _model(self, indices: tuple[int, ...]) -> _Model:
        model = self._models.get(indices)
        if model is None:
            model = _Model(self.functionals, indices, self._lo, self._scale, self._substack)
            if len(self._models) > 64:
                self._models.clear()
            self._models[indices] = model
        return model

    def values(self, x: ArrayLike) -> NDArray[np.float64]:
        """All normalised attributes at ``x`` ``(..., 5)`` → ``(..., n_attributes)``."""
        raw = self.functionals.evaluate(np.asarray(x, dtype=np.float64))
        return self.normalisation.normalise(raw)

    def _parse(
        self, targets: Mapping[str | int, float], hold: Sequence[str | int]
    ) -> tuple[list[int], NDArray[np.float64], list[int]]:
        if not isinstance(targets, Mapping):
            raise InputError("targets must be a mapping of attribute to value")
        target_idx: list[int] = []
        target_val: list[float] = []
        for key, value in targets.items():
            index = self._index(key)
            name = self.attributes[index]
            if index in target_idx:
                raise InputError(f"attribute {name!r} is set twice")
            number = self.check_target(index, value)
            target_idx.append(index)
            target_val.append(number)
        if isinstance(hold, (str, int)):
            hold = (hold,)
        hold_idx: list[int] = []
        for key in hold:
            index = self._index(key)
            if index in target_idx:
                raise InputError(
                    f"attribute {self.attributes[index]!r} cannot be both set and held"
                )
            if index not in hold_idx:
                hold_idx.append(index)
        return target_idx, np.asarray(target_val, dtype=np.float64), hold_idx

    def _index(self, key: object) -> int:
        if isinstance(key, bool) or not isinstance(key, (str, int, np.integer)):
            raise InputError(f"attribute must be a name or an index, got {key!r}")
        return self.normalisation.index(key)

    # -- the solve ---------------------------------------------------------------------------

    def solve(
        self,
        x0: ArrayLike,
        targets: Mapping[str | int, float],
        hold: Sequence[str | int] = (),
        others: str = "free",
    ) -> SolveResult:
        """Move from ``x0`` so that the targeted attributes reach their targets.

        Parameters
        ----------
        x0
            ``(5,)`` start (``L / 100``); moved to the nearest hull point if outside.
        targets
            Attribute (key or index) → normalised target in [0, 1] (or in
            ``target_bounds``).
        hold
            Attributes (keys or indices) to keep at their value at the start
            (within ``tol``; in practice within 1e-4): hard constraints.
        others
            ``"free"`` (default): the nearest point in x attaining the targets, the
            other attributes moving as the space's correlations make them.
            ``"still"``: among the points attaining the targets (or, for a target out
            of reach, the nearest reachable value the free edit found), the one that
            minimises ``Σ_j (ŷ_j(x) − ŷ_j(start))²`` over the attributes neither set
            nor held (DESIGN §10), inside the hull and the trust radius.

        Returns
        -------
        SolveResult

        Raises
        ------
        InputError
            For a target outside [0, 1] or not a number, an unknown attribute, an
            attribute both set and held, an unknown ``others`` mode, or an ``x0``
            that is not 5 finite numbers.
        """
        t_begin = time.perf_counter()
        if others not in OTHERS_MODES:
            raise InputError(f"others must be one of {', '.join(OTHERS_MODES)}, got {others!r}")
        start = np.array(x0, dtype=np.float64)
        if start.shape != (N_COMPONENTS,) or not np.all(np.isfinite(start)):
            raise InputError(f"x0 must be {N_COMPONENTS} finite numbers, got shape {start.shape}")
        t_idx, y, h_idx = self._parse(targets, hold)
        hull = self.hull
        notes: list[str] = []
        clamped = False
        excess = float(hull.violation(start))
        if excess > HULL_TOL:
            start = hull.project(start)
            clamped = True
            notes.append(
                f"start was outside the hull (by {excess:.3g}); moved to the nearest hull point"
            )
        held_target = self._model(tuple(h_idx)).values(start).copy() if h_idx else np.zeros(0)
        x = start
        iterations = 0
        radius = self.trust_radius(start, t_idx, y)
        far: NDArray[np.float64] | None = None
        if t_idx:
            # One model for targets and holds: one network evaluation per SLSQP point.
            request = _Request(
                start, t_idx, y, h_idx, held_target, self._model(tuple(t_idx + h_idx))
            )
            x, iterations = self._solve(request)
            if radius is not None and float(np.linalg.norm(x - start)) > radius:
                far = x
                x, more = self._within(request, radius, far)
                iterations += more
            if others == "still":
                x, more = self._still(request, x, radius)
                iterations += more
        if not bool(hull.contains(x, 0.0)):
            x = hull.pull_inside(x)
        values = self.values(x)
        names = self.attributes
        reached = {
            names[i]: bool(abs(values[i] - yi) <= self.tol) for i, yi in zip(t_idx, y, strict=True)
        }
        achieved = {names[i]: float(values[i]) for i in t_idx}
        held = {names[i]: float(values[i]) for i in h_idx}
        drift = {
            names[i]: float(abs(values[i] - v)) for i, v in zip(h_idx, held_target, strict=True)
        }
        held_phrase = f" while holding {', '.join(names[i] for i in h_idx)}" if h_idx else ""
        far_values = self.values(far) if far is not None else None
        stopped = False
        for i, yi in zip(t_idx, y, strict=True):
            name = names[i]
            if reached[name]:
                notes.append(f"{name}: {values[i]:.2f} (target {yi:.2f})")
            elif far is not None and far_values is not None and radius is not None:
                stopped = True
                need = float(np.linalg.norm(far - start))
                what = (
                    f"reaching {yi:.2f}"
                    if abs(far_values[i] - yi) <= self.tol
                    else f"getting nearest to {yi:.2f} ({far_values[i]:.2f})"
                )
                # Edits stay within the radius; the best point there need not lie on
                # its edge (a local extreme of the attribute can come first).
                step = float(np.linalg.norm(x - start))
                notes.append(
                    f"{name}: {what} needs a move of {need:.2f} in x from this material"
                    f"{held_phrase}; to stay local an edit moves at most {radius:.2f}: the "
                    f"nearest there is {values[i]:.2f} (moved {step:.2f})"
                )
            else:
                notes.append(
                    f"{name}: target {yi:.2f} unreachable inside the hull{held_phrase}; "
                    f"nearest reachable {values[i]:.2f}"
                )
        moved = float(np.linalg.norm(x - start))
        if t_idx and moved > LARGE_MOVE and not stopped:
            # The target is only attained far away (the attribute is at a local
            # extreme of the hull near the start): say so rather than jump silently.
            notes.append(f"a large move ({moved:.2f} in x): no point nearer the start attains this")
        for name, d in drift.items():
            if d > self.tol:
                notes.append(f"{name}: could not be held (moved by {d:.3f})")
        if not t_idx:
            notes.append("no targets: nothing to change")
        start_values = self.values(start)
        others_moved = {
            names[i]: float(values[i] - start_values[i])
            for i in range(len(names))
            if i not in t_idx and i not in h_idx
        }
        if t_idx and others_moved:
            worst = max(others_moved, key=lambda k: abs(others_moved[k]))
            notes.append(f"others ({others}): largest change {worst} {others_moved[worst]:+.3f}")
        return SolveResult(
            x=x,
            reached=reached,
            achieved=achieved,
            inside_hull=bool(hull.contains(x, HULL_TOL)),
            iterations=iterations,
            solve_ms=(time.perf_counter() - t_begin) * 1000.0,
            message="; ".join(notes),
            held=held,
            held_drift=drift,
            start=start,
            start_clamped=clamped,
            values=values,
            trust_radius=radius,
            stopped_local=stopped,
            others=others,
            others_moved=others_moved,
        )

    def _still(
        self, request: _Request, x_free: NDArray[np.float64], radius: float | None
    ) -> tuple[NDArray[np.float64], int]:
        """The ``still`` mode: from the free solution ``x_free``, the point attaining
        the same target values (the targets, or the nearest reachable values where
        the free edit stopped short) and the holds that changes the other attributes
        least (``Σ_j (ŷ_j(x) − ŷ_j(start))² + μ‖x − start‖²``), inside the hull and the
        trust ball. SLSQP from the free solution, from the linearised least-change
        step and from the start; the free solution is kept when none does better."""
        n_attr = len(self.attributes)
        start, t_idx, h_idx = request.start, request.t_idx, request.h_idx
        o_idx = [i for i in range(n_attr) if i not in t_idx and i not in h_idx]
        if not o_idx:
            return x_free, 0
        nc = len(t_idx) + len(h_idx)
        full = self._model(tuple(t_idx + h_idx + o_idx))
        v_start = full.values(start).copy()
        base = v_start[nc:]
        free_values = full.values(x_free)
        goal_t = np.where(
            np.abs(free_values[: len(t_idx)] - request.y) <= _ACCURACY,
            request.y,
            free_values[: len(t_idx)],
        )
        goal = np.concatenate([goal_t, request.held_target])

        def objective(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
            r = full.values(x)[nc:] - base
            d = x - start
            grad = 2.0 * (r @ full.jac(x)[nc:]) + 2.0 * _STILL_MU * d
            return float(r @ r + _STILL_MU * (d @ d)), grad

        cons: list[dict[str, Any]] = [
            {
                "type": "eq",
                "fun": lambda x: full.values(x)[:nc] - goal,
                "jac": lambda x: full.jac(x)[:nc],
            }
        ]
        if radius is not None:
            r2 = radius * radius
            cons.append(
                {
                    "type": "ineq",
                    "fun": lambda x: np.array([r2 - float((x - start) @ (x - start))]),
                    "jac": lambda x: (-2.0 * (x - start))[None, :],
                }
            )

        def feasible(x: NDArray[np.float64]) -> bool:
            if float(np.max(np.abs(full.values(x)[:nc] - goal))) > _ACCURACY:
                return False
            if radius is not None and float(np.linalg.norm(x - start)) > radius * (1 + 1e-9):
                return False
            return bool(self.hull.contains(x, 0.0))

        iterations = 0
        best, best_value = x_free, objective(x_free)[0]
        # Fast path: Gauss-Newton on the equality-constrained least squares (a KKT
        # solve per step, ~0.1 ms) from the start and from the free solution. Its first
        # step from the start is the linearised least-change step. Most small edits
        # end inside the hull and the ball: no SLSQP needed.
        for x_init in (start, x_free):
            cand, steps = self._still_newton(full, nc, goal, base, start, x_init)
            iterations += steps
            if cand is None or not feasible(cand):
                continue
            value = objective(cand)[0]
            # The first feasible answer settles it (the second start rarely differs).
            return (cand, iterations) if value < best_value else (best, iterations)
        # The least-change point touches the hull or the ball: SLSQP with both.
        for x_init in (x_free,):
            opt = self.hull.minimize(objective, x_init, cons, ftol=1e-12, maxiter=100)
            iterations += opt.nit
            cand = np.asarray(opt.x, dtype=np.float64)
            if not feasible(cand):
                continue
            value = objective(cand)[0]
            if value < best_value:
                best, best_value = cand, value
        return best, iterations

    @staticmethod
    def _still_newton(
        full: _Model,
        nc: int,
        goal: NDArray[np.float64],
        base: NDArray[np.float64],
        start: NDArray[np.float64],
        x_init: NDArray[np.float64],
        max_steps: int = 12,
    ) -> tuple[NDArray[np.float64] | None, int]:
        """Gauss-Newton for ``min ‖ŷ_o(x) − base‖² + μ‖x − start‖²`` subject to
        ``ŷ_c(x) = goal``, ignoring the hull: each step solves the KKT system of the
        linearised problem. ``None`` when it does not converge."""
        x = np.array(x_init, dtype=np.float64)
        eye = _STILL_MU * np.eye(N_COMPONENTS)
        zeros = np.zeros((nc, nc))
        for step in range(1, max_steps + 1):
            values, jac = full.values(x), full.jac(x)
            c = values[:nc] - goal
            r = values[nc:] - base
            j_c, j_o = jac[:nc], jac[nc:]
            kkt = np.block([[j_o.T @ j_o + eye, j_c.T], [j_c, zeros]])
            rhs = np.concatenate([-(j_o.T @ r + _STILL_MU * (x - start)), -c])
            try:
                d = np.linalg.solve(kkt, rhs)[:N_COMPONENTS]
            except np.linalg.LinAlgError:
                return None, step
            if not np.all(np.isfinite(d)):
                return None, step
            x = x + d
            if float(np.max(np.abs(d))) < 1e-8:
                return x, step
        values = full.values(x)
        if float(np.max(np.abs(values[:nc] - goal))) <= _ACCURACY:
            return x, max_steps  # close enough: the objective is flat here
        return None, max_steps

    def hold_near(
        self,
        reference: ArrayLike,
        proposal: ArrayLike,
        hold: Sequence[str | int],
    ) -> HeldMove:
        """The lock rule: the point nearest ``proposal`` that keeps the attributes
        ``hold`` at their values at ``reference``, inside the hull.

        Every move of a material that is not an attribute edit (a pick in the space
        view, a sweep step, a walk along an iso-contour, a jump) goes through this
        rule with the material's locks, so that no action moves a locked attribute by
        more than :data:`LOCK_TOL`. A proposal that keeps them already (within 1e-4)
        is returned as it is.

        Minimises ``‖x − proposal‖²`` subject to ``ŷ_h(x) = ŷ_h(reference)`` and
        ``A·x ≤ b`` (the hull constraint is left out when ``reference`` itself lies
        outside the hull, e.g. a state put there directly), by SLSQP from the
        proposal and from the reference.

        Returns
        -------
        HeldMove
            ``held`` False (and ``x`` the reference, which keeps them trivially)
            when no point keeping them was found.

        Raises
        ------
        InputError
            For an unknown attribute or points that are not 5 finite numbers.
        """
        ref = np.array(reference, dtype=np.float64)
        prop = np.array(proposal, dtype=np.float64)
        for name, point in (("reference", ref), ("proposal", prop)):
            if point.shape != (N_COMPONENTS,) or not np.all(np.isfinite(point)):
                raise InputError(f"{name} must be {N_COMPONENTS} finite numbers")
        h_idx = list(dict.fromkeys(self._index(k) for k in hold))
        if not h_idx:
            return HeldMove(prop, True, {}, False)
        names = [self.attributes[i] for i in h_idx]
        model = self._model(tuple(h_idx))
        goal = model.values(ref).copy()

        def drift(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(np.abs(model.values(x) - goal))

        if float(np.max(drift(prop))) <= _ACCURACY:
            kept = dict(zip(names, drift(prop).tolist(), strict=True))
            return HeldMove(prop, True, kept, False)

        def distance(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
            d = x - prop
            return float(d @ d), 2.0 * d

        cons = [
            {
                "type": "eq",
                "fun": lambda x: model.values(x) - goal,
                "jac": lambda x: model.jac(x),
            }
        ]
        in_hull = float(self.hull.violation(ref)) <= HULL_TOL
        best, best_d = ref, float(np.sum((ref - prop) ** 2))
        inits = [self.hull.pull_inside(prop) if in_hull else prop, ref]
        for x_init in inits:
            if in_hull:
                cand = np.asarray(
                    self.hull.minimize(distance, x_init, cons, ftol=1e-12, maxiter=100).x
                )
            else:
                from scipy.optimize import minimize

                cand = np.asarray(
                    minimize(
                        distance,
                        x_init,
                        jac=True,
                        method="SLSQP",
                        constraints=cons,
                        options={"ftol": 1e-12, "maxiter": 100},
                    ).x
                )
            if float(np.max(drift(cand))) > _ACCURACY:
                continue
            d2 = float(np.sum((cand - prop) ** 2))
            if d2 < best_d:
                best, best_d = cand, d2
        final = drift(best)
        return HeldMove(
            np.asarray(best, dtype=np.float64),
            bool(np.max(final) <= LOCK_TOL),
            dict(zip(names, final.tolist(), strict=True)),
            True,
            blocked=best is ref,
        )

    def trust_radius(
        self, start: NDArray[np.float64], t_idx: Sequence[int], y: NDArray[np.float64]
    ) -> float | None:
        """Largest move (units of x) allowed for targets ``y`` of attributes ``t_idx``
        from ``start``: ``max(TRUST_RADIUS_MIN, trust_per_unit · max_k |y_k − ŷ_k|)``,
        or ``None`` without a trust region (or without targets)."""
        if self.trust_per_unit is None or not t_idx:
            return None
        current = self._model(tuple(t_idx)).values(start)
        change = float(np.max(np.abs(np.asarray(y) - current)))
        return max(TRUST_RADIUS_MIN, self.trust_per_unit * change)

    def _within(
        self, request: _Request, radius: float, far: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], int]:
        """Best attainable point within ``radius`` of ``start`` (stage 3's objective,
        the holds, the hull and ``‖x − start‖ ≤ radius``), from the start and from the
        point at that distance on the segment towards ``far`` (inside: convex hull)."""
        hull = self.hull
        start, both, nt = request.start, request.model, len(request.t_idx)
        r2 = radius * radius
        cons: list[dict[str, Any]] = [
            {
                "type": "ineq",
                "fun": lambda x: np.array([r2 - float((x - start) @ (x - start))]),
                "jac": lambda x: (-2.0 * (x - start))[None, :],
            },
            *request.hold_constraints(),
        ]
        direction = far - start
        toward = start + direction * (_INSIDE_BALL * radius / float(np.linalg.norm(direction)))
        # The start is a vertex of the edit hull: begin a little inside it.
        inits = [start + _INSIDE_BALL_NUDGE * (toward - start), toward]
        iterations = 0
        best, best_key = start.copy(), (math.inf, math.inf)
        for x_init in inits:
            opt = hull.minimize(request.residual, x_init, cons, ftol=1e-10, maxiter=100)
            iterations += opt.nit
            cand = np.asarray(opt.x, dtype=np.float64)
            d = cand - start
            dist = float(np.sqrt(d @ d))
            if dist > radius:  # SLSQP may end just outside the ball: back onto it
                cand = start + d * (radius / dist)
            vals = both.values(cand)
            if float(np.max(np.abs(vals[nt:] - request.held_target), initial=0.0)) > _ACCURACY:
                continue
            key = request.rank(cand)
            if key < best_key:
                best, best_key = cand, key
        return best, iterations

    def _solve(self, request: _Request) -> tuple[NDArray[np.float64], int]:
        hull = self.hull
        start, t_idx, y, h_idx = request.start, request.t_idx, request.y, request.h_idx
        both, held_target, nt = request.model, request.held_target, len(t_idx)
        goal = np.concatenate([y, held_target])
        iterations = 0

        def errors(x: NDArray[np.float64]) -> tuple[float, float]:
            err = np.abs(both.values(x) - goal)
            return float(np.max(err[:nt])), float(np.max(err[nt:], initial=0.0))

        def distance(x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
            d = x - start
            return float(d @ d), 2.0 * d

        hold_cons = request.hold_constraints()
        nearest_cons = [{"type": "eq", "fun": lambda x: both.values(x) - goal, "jac": both.jac}]

        def nearest(
            x_init: NDArray[np.float64], quick: bool = False
        ) -> tuple[NDArray[np.float64], bool]:
            nonlocal iterations
            opt = hull.minimize(
                distance,
                x_init,
                nearest_cons,
                ftol=1e-8,
                maxiter=30 if quick else 100,
                max_rounds=3 if quick else 8,
                exhaustive=not quick,
            )
            iterations += opt.nit
            t_err, h_err = errors(opt.x)
            return opt.x, (t_err <= _ACCURACY and h_err <= _ACCURACY)

        # Stage 2: the nearest point attaining every target. Most edits converge in
        # well under 30 iterations; an unreachable target would use up many more.
        x, ok = nearest(start, quick=True)
        if ok:
            return x, iterations

        # Stage 3: the best attainable point.
        norm = self.normalisation
        current = both.values(start)[:nt]
        extremes = [
            np.asarray(norm.argmax[i] if yi > ci else norm.argmin[i], dtype=np.float64)
            for i, yi, ci in zip(t_idx, y, current, strict=True)
        ]
        # SLSQP is slow at a vertex where many facets meet (extremes often are such
        # vertices): start 5 % of the way towards the centre instead (VERTEX_NUDGE).
        nudged = [hull.nudge(e) for e in extremes]
        candidates: list[NDArray[np.float64]] = []
        if nt == 1 and not h_idx:
            # The hull is convex, so the segment start → extreme is inside it, and the
            # target lies between the values at its ends: a root on it attains it.
            point = self._on_segment(both, start, extremes[0], float(y[0]))
            if point is not None:
                candidates.append(point)
        if not candidates:
            # Seeds: the start, near each target's extreme, and the sample points
            # that best trade the targets against the holds (the residual can have
            # several local minima once attributes are held).
            points, table = self.sample_table()
            score = np.sum((table[:, t_idx] - y) ** 2, axis=1)
            if h_idx:
                score = score + 100.0 * np.sum((table[:, h_idx] - held_target) ** 2, axis=1)
            seeds = points[np.argsort(score)[:2]]
            seeds = hull.nudge(seeds)
            inits = [start, *nudged, *seeds]
            for x_init in inits:
                opt = hull.minimize(request.residual, x_init, hold_cons, ftol=1e-9, maxiter=100)
                iterations += opt.nit
                candidates.append(opt.x)
                t_err, h_err = errors(opt.x)
                if t_err <= _ACCURACY and h_err <= _ACCURACY:
                    break  # attained: no need for the other starts
        best: NDArray[np.float64] | None = None
        best_key = (math.inf, math.inf)
        for cand in candidates:
            if errors(cand)[1] > _ACCURACY:
                continue
            key = request.rank(cand)
            if key < best_key:
                best, best_key = cand, key
        if best is None:
            return start.copy(), iterations  # nothing keeps the holds: do not move
        if errors(best)[0] <= _ACCURACY:
            # Reachable after all: slide back towards the start along the targets.
            again, ok = nearest(best)
            if ok and np.sum((again - start) ** 2) <= np.sum((best - start) ** 2):
                best = again
        return best, iterations

    @staticmethod
    def _on_segment(
        model: _Model, a: NDArray[np.float64], b: NDArray[np.float64], target: float
    ) -> NDArray[np.float64] | None:
        def f(t: float) -> float:
            return float(model.values(a + t * (b - a))[0]) - target

        fa, fb = f(0.0), f(1.0)
        if fa == 0.0:
            return a.copy()
        if fa * fb > 0.0:
            return None
        t = brentq(f, 0.0, 1.0, xtol=1e-12)
        return np.asarray(a + t * (b - a), dtype=np.float64)


@lru_cache(maxsize=1)
def default_solver() -> Solver:
    """The solver with the released functionals, the MERL hull and their ranges."""
    return Solver(load_hull(), None, load_normalisation(), target_note="what the MERL hull spans")


def solve(
    x0: ArrayLike,
    targets: Mapping[str | int, float],
    hold: Sequence[str | int] = (),
    hull: Hull | None = None,
    functionals: Functionals | None = None,
    normalisation: Normalisation | None = None,
    tol: float = 0.01,
) -> SolveResult:
    """Set normalised attributes to targets from ``x0``, staying inside the hull.

    See :meth:`Solver.solve` and the module docstring for the method. With the default
    ``hull``, ``functionals``, ``normalisation`` and ``tol`` a cached :class:`Solver`
    is reused (no per-call set-up).

    Examples
    --------
    >>> result = solve(x, {"metallic": 0.3}, hold=["bright"])  # doctest: +SKIP
    >>> result.reached["metallic"], result.inside_hull  # doctest: +SKIP
    (True, True)
    """
    if hull is None and functionals is None and normalisation is None and tol == 0.01:
        solver = default_solver()
    else:
        solver = Solver(hull, functionals, normalisation, tol)
    return solver.solve(x0, targets, hold)
