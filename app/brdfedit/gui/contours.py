"""Iso-contours of an attribute in a 2-D slice, and steps along them (paper Fig. 15).

The space view shows an attribute ``ŷ_k`` over a pair of components ``(i, j)``. The
iso-contour ``ŷ_k = c`` through the current material is extracted from the view's grid
by marching squares (linear interpolation on the cell edges, saddles decided by the
mean of the four corners). Moving along it is a predictor-corrector walk: a step
along the tangent (perpendicular to the gradient in the plane), then Newton steps
along the gradient back onto the level. Every point of the walk has the same value of
the attribute and, in general, a different look: the paper's two spheres of equal
glossiness.

Everything here is plain numpy so it is tested without a window.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .slicing import Evaluate

log = logging.getLogger(__name__)

__all__ = [
    "CONTOUR_TOLERANCE",
    "ContourStep",
    "iso_segments",
    "segments_inside",
    "step_along_contour",
]

#: Largest |ŷ − c| a contour step may leave (normalised attribute units).
CONTOUR_TOLERANCE = 1e-4
#: Longest predictor step of the walk, in x = L/100 units (curvature is followed).
_SUB_STEP = 0.01
#: Finite-difference step for the gradient, in x units.
_GRAD_H = 1e-4
_NEWTON_ITERATIONS = 12

# Marching squares: corner bits BL=1, BR=2, TR=4, TL=8 (set = above the level);
# edges 0 bottom, 1 right, 2 top, 3 left. The two saddles (5, 10) are decided apart.
_EDGE_PAIRS: dict[int, tuple[tuple[int, int], ...]] = {
    1: ((0, 3),),
    2: ((0, 1),),
    3: ((3, 1),),
    4: ((1, 2),),
    6: ((0, 2),),
    7: ((3, 2),),
    8: ((3, 2),),
    9: ((0, 2),),
    11: ((1, 2),),
    12: ((3, 1),),
    13: ((0, 1),),
    14: ((0, 3),),
}
#: Saddles: (pairs when the centre is above the level, pairs when it is below).
_SADDLES: dict[int, tuple[tuple[tuple[int, int], ...], tuple[tuple[int, int], ...]]] = {
    5: (((0, 1), (3, 2)), ((0, 3), (1, 2))),
    10: (((0, 3), (1, 2)), ((0, 1), (3, 2))),
}


def iso_segments(grid: ArrayLike, level: float, box: ArrayLike) -> NDArray[np.float64]:
    """The iso-line ``grid = level`` as line segments (marching squares).

    Parameters
    ----------
    grid
        ``(n, m)`` values at cell centres in image order, as
        :func:`brdfedit.gui.slicing.heat_grid` returns them: row 0 is the highest ``v``,
        column 0 the lowest ``u``. Non-finite cells yield no segments.
    level
        The value of the iso-line.
    box
        ``(2, 2)`` bounds ``[[u_low, u_high], [v_low, v_high]]`` of the grid.

    Returns
    -------
    ndarray
        ``(s, 2, 2)``: segment, end point, ``(u, v)``; ``s = 0`` when the level is not
        crossed.
    """
    g = np.asarray(grid, dtype=np.float64)[::-1]  # row 0 = lowest v
    bounds = np.asarray(box, dtype=np.float64)
    n_rows, n_cols = g.shape
    if n_rows < 2 or n_cols < 2:
        return np.zeros((0, 2, 2))
    u = bounds[0, 0] + (np.arange(n_cols) + 0.5) / n_cols * (bounds[0, 1] - bounds[0, 0])
    v = bounds[1, 0] + (np.arange(n_rows) + 0.5) / n_rows * (bounds[1, 1] - bounds[1, 0])
    bl, br = g[:-1, :-1], g[:-1, 1:]
    tl, tr = g[1:, :-1], g[1:, 1:]
    above = [c > level for c in (bl, br, tr, tl)]
    case = above[0] * 1 + above[1] * 2 + above[2] * 4 + above[3] * 8
    finite = np.isfinite(bl) & np.isfinite(br) & np.isfinite(tl) & np.isfinite(tr)
    centre_above = (bl + br + tl + tr) * 0.25 > level
    rows, cols = np.meshgrid(np.arange(n_rows - 1), np.arange(n_cols - 1), indexing="ij")

    def crossing(f0: NDArray[np.float64], f1: NDArray[np.float64]) -> NDArray[np.float64]:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (level - f0) / (f1 - f0)
        return np.clip(np.nan_to_num(t, nan=0.5), 0.0, 1.0)

    def edge_points(edge: int, sel: NDArray[np.bool_]) -> NDArray[np.float64]:
        r, c = rows[sel], cols[sel]
        if edge == 0:  # bottom: BL → BR
            t = crossing(bl[sel], br[sel])
            return np.stack([u[c] + t * (u[c + 1] - u[c]), v[r]], axis=-1)
        if edge == 1:  # right: BR → TR
            t = crossing(br[sel], tr[sel])
            return np.stack([u[c + 1], v[r] + t * (v[r + 1] - v[r])], axis=-1)
        if edge == 2:  # top: TL → TR
            t = crossing(tl[sel], tr[sel])
            return np.stack([u[c] + t * (u[c + 1] - u[c]), v[r + 1]], axis=-1)
        t = crossing(bl[sel], tl[sel])  # left: BL → TL
        return np.stack([u[c], v[r] + t * (v[r + 1] - v[r])], axis=-1)

    pieces: list[NDArray[np.float64]] = []

    def add(sel: NDArray[np.bool_], pairs: tuple[tuple[int, int], ...]) -> None:
        if not np.any(sel):
            return
        for e0, e1 in pairs:
            pieces.append(np.stack([edge_points(e0, sel), edge_points(e1, sel)], axis=1))

    for code, pairs in _EDGE_PAIRS.items():
        add(finite & (case == code), pairs)
    for code, (if_above, if_below) in _SADDLES.items():
        add(finite & (case == code) & centre_above, if_above)
        add(finite & (case == code) & ~centre_above, if_below)
    if not pieces:
        return np.zeros((0, 2, 2))
    return np.concatenate(pieces, axis=0)


def segments_inside(
    segments: NDArray[np.float64], inside: Callable[[tuple[float, float]], bool]
) -> NDArray[np.bool_]:
    """Which segments have their midpoint inside a region (e.g. the hull's slice)."""
    mids = segments.mean(axis=1)
    return np.array([inside((float(m[0]), float(m[1]))) for m in mids], dtype=bool)


@dataclass(frozen=True)
class ContourStep:
    """The end of a walk along an iso-contour.

    Attributes
    ----------
    x
        The point reached, ``(d,)`` (only components ``i`` and ``j`` differ from the start).
    value
        The function's value there.
    level
        The level that was held.
    walked
        Arc length actually walked in the ``(i, j)`` plane (x units); shorter than asked
        when the walk was stopped.
    stopped
        Why the walk ended early: ``""`` (it did not), ``"outside"`` (the next point
        left the allowed region), ``"flat"`` (no gradient to follow) or ``"diverged"``
        (the corrector could not get back onto the level).
    """

    x: NDArray[np.float64]
    value: float
    level: float
    walked: float
    stopped: str = ""


def _gradient(evaluate: Evaluate, x: NDArray[np.float64], i: int, j: int) -> NDArray[np.float64]:
    probes = np.repeat(x[None, :], 4, axis=0)
    probes[0, i] += _GRAD_H
    probes[1, i] -= _GRAD_H
    probes[2, j] += _GRAD_H
    probes[3, j] -= _GRAD_H
    f = np.asarray(evaluate(probes), dtype=np.float64)
    return np.array([f[0] - f[1], f[2] - f[3]]) / (2.0 * _GRAD_H)


def _value(evaluate: Evaluate, x: NDArray[np.float64]) -> float:
    return float(np.asarray(evaluate(x[None, :]), dtype=np.float64)[0])


def _correct(
    evaluate: Evaluate, x: NDArray[np.float64], i: int, j: int, level: float
) -> tuple[NDArray[np.float64], float]:
    """Newton steps along the in-plane gradient back to the level."""
    point = x.copy()
    value = _value(evaluate, point)
    for _ in range(_NEWTON_ITERATIONS):
        if abs(value - level) <= CONTOUR_TOLERANCE * 0.1:
            break
        grad = _gradient(evaluate, point, i, j)
        norm2 = float(grad @ grad)
        if norm2 < 1e-18:
            break
        delta = (level - value) / norm2 * grad
        point[i] += delta[0]
        point[j] += delta[1]
        value = _value(evaluate, point)
    return point, value


def step_along_contour(
    evaluate: Evaluate,
    x: ArrayLike,
    i: int,
    j: int,
    distance: float,
    *,
    level: float | None = None,
    inside: Callable[[NDArray[np.float64]], bool] | None = None,
) -> ContourStep:
    """Walk ``distance`` along the iso-contour of ``evaluate`` through ``x`` in the (i, j) plane.

    Parameters
    ----------
    evaluate
        Maps points ``(k, d)`` to values ``(k,)``.
    x
        Start ``(d,)``; the components other than ``i`` and ``j`` stay fixed.
    i, j
        The plane's components.
    distance
        Arc length in x units; its sign picks the direction (positive: the tangent
        ``(−∂_j f, ∂_i f)``, counter-clockwise around a maximum).
    level
        The value to hold (default: the value at ``x``).
    inside
        Allowed region of full points ``(d,)``; the walk stops at its last point inside.

    Returns
    -------
    ContourStep
        Where the walk ended, with ``|value − level| ≤`` :data:`CONTOUR_TOLERANCE`
        unless ``stopped == "diverged"`` (then ``x`` is the last good point).
    """
    point = np.asarray(x, dtype=np.float64).copy()
    target = _value(evaluate, point) if level is None else float(level)
    value = _value(evaluate, point)
    if abs(value - target) > CONTOUR_TOLERANCE:
        point, value = _correct(evaluate, point, i, j, target)
    total = abs(float(distance))
    sign = 1.0 if distance >= 0 else -1.0
    walked = 0.0
    previous_tangent: NDArray[np.float64] | None = None
    budget = int(4 * total / _SUB_STEP) + 8  # corrections may shorten a step; never loop on
    while walked < total - 1e-12 and budget > 0:
        budget -= 1
        grad = _gradient(evaluate, point, i, j)
        norm = float(np.hypot(*grad))
        if norm < 1e-9:
            log.info("contour walk stopped: no gradient at %s", point)
            return ContourStep(point, value, target, walked, "flat")
        tangent = sign * np.array([-grad[1], grad[0]]) / norm
        if previous_tangent is not None and float(tangent @ previous_tangent) < 0.0:
            tangent = -tangent  # keep going the same way through a sharp bend
        h = min(_SUB_STEP, total - walked)
        trial = point.copy()
        trial[i] += h * tangent[0]
        trial[j] += h * tangent[1]
        trial, trial_value = _correct(evaluate, trial, i, j, target)
        if abs(trial_value - target) > CONTOUR_TOLERANCE or not np.all(np.isfinite(trial)):
            log.info("contour walk stopped: the corrector did not converge (%g)", trial_value)
            return ContourStep(point, value, target, walked, "diverged")
        if inside is not None and not inside(trial):
            return ContourStep(point, value, target, walked, "outside")
        walked += float(np.hypot(trial[i] - point[i], trial[j] - point[j]))
        previous_tangent = tangent
        point, value = trial, trial_value
    return ContourStep(point, value, target, walked, "")
