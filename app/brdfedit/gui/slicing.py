"""Geometry of the space view: 2-D slices of the hull and of an attribute.

The space view shows one attribute over a pair of the five components ``(i, j)`` with
the other three held at the current material's ``x``. In that plane the hull
``A·x ≤ b`` becomes a convex polygon: each facet gives the half-plane
``A[:, i]·u + A[:, j]·v ≤ b − Σ_{k∉{i,j}} A[:, k]·x_k``. The polygon is found by
clipping a bounding box with every half-plane that can cut it (Sutherland–Hodgman on
a convex polygon), which is exact and needs no interior point.

Everything here is plain numpy so it is tested without a window.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: A vectorised function of points: ``(n, d)`` x → ``(n,)`` values.
Evaluate = Callable[[NDArray[np.float64]], NDArray[np.float64]]

__all__ = [
    "Evaluate",
    "axis_ranges",
    "clip_polygon",
    "heat_grid",
    "line_interval",
    "point_in_polygon",
    "profiles",
    "shadow_polygon",
    "slice_polygon",
]


def axis_ranges(vertices: ArrayLike, pad: float = 0.05) -> NDArray[np.float64]:
    """Bounding interval of each component of the hull's vertices, padded.

    Parameters
    ----------
    vertices
        Hull vertices ``(n, d)`` in x units (L/100).
    pad
        Fraction of each interval's width added on both sides.

    Returns
    -------
    ndarray
        ``(d, 2)`` array of ``[low, high]`` per component.
    """
    v = np.asarray(vertices, dtype=np.float64)
    low = v.min(axis=0)
    high = v.max(axis=0)
    width = np.maximum(high - low, 1e-6)
    return np.stack([low - pad * width, high + pad * width], axis=1)


def clip_polygon(
    polygon: NDArray[np.float64], normal: tuple[float, float], offset: float
) -> NDArray[np.float64]:
    """Clip a convex polygon by the half-plane ``normal·p ≤ offset``.

    Parameters
    ----------
    polygon
        Vertices ``(n, 2)`` in order (either orientation).
    normal, offset
        The half-plane.

    Returns
    -------
    ndarray
        The clipped polygon ``(m, 2)``; ``m = 0`` when nothing is left.
    """
    n = polygon.shape[0]
    if n == 0:
        return polygon
    side = polygon @ np.asarray(normal, dtype=np.float64) - offset
    if np.all(side <= 0.0):
        return polygon
    if np.all(side > 0.0):
        return polygon[:0]
    out: list[NDArray[np.float64]] = []
    for k in range(n):
        p, q = polygon[k], polygon[(k + 1) % n]
        sp, sq = side[k], side[(k + 1) % n]
        if sp <= 0.0:
            out.append(p)
        if (sp <= 0.0) != (sq <= 0.0):
            t = sp / (sp - sq)
            out.append(p + t * (q - p))
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def slice_polygon(
    A: ArrayLike,
    b: ArrayLike,
    x: ArrayLike,
    i: int,
    j: int,
    box: ArrayLike,
) -> NDArray[np.float64]:
    """The hull ``A·x ≤ b`` cut by the plane through ``x`` spanned by components i, j.

    Parameters
    ----------
    A, b
        Half-spaces ``(m, d)`` and ``(m,)``.
    x
        The point ``(d,)`` whose other components fix the plane.
    i, j
        The two free components (``i != j``): the polygon's first and second coordinate.
    box
        ``(2, 2)`` bounds ``[[u_low, u_high], [v_low, v_high]]`` that contain the slice
        (e.g. two rows of :func:`axis_ranges`).

    Returns
    -------
    ndarray
        Vertices ``(n, 2)`` of the convex polygon in counter-clockwise order; empty when
        the plane misses the hull.
    """
    A_ = np.asarray(A, dtype=np.float64)
    b_ = np.asarray(b, dtype=np.float64)
    x_ = np.asarray(x, dtype=np.float64).copy()
    if i == j:
        raise ValueError("the two components of a slice must differ")
    bounds = np.asarray(box, dtype=np.float64)
    x_[i] = 0.0
    x_[j] = 0.0
    offsets = b_ - A_ @ x_
    normals = A_[:, [i, j]]
    (u0, u1), (v0, v1) = bounds
    polygon = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], dtype=np.float64)
    # A half-plane that every corner of the box satisfies cannot cut it: skip it.
    corner_side = polygon @ normals.T - offsets  # (4, m)
    cutting = np.flatnonzero(corner_side.max(axis=0) > 0.0)
    # Clip by the most violated first: the polygon shrinks quickly.
    cutting = cutting[np.argsort(-corner_side[:, cutting].max(axis=0))]
    for k in cutting:
        polygon = clip_polygon(polygon, (normals[k, 0], normals[k, 1]), offsets[k])
        if polygon.shape[0] == 0:
            break
    return polygon


def shadow_polygon(vertices: ArrayLike, i: int, j: int) -> NDArray[np.float64]:
    """The hull's outline seen along the other components: its projection on (i, j).

    A slice through a point at the hull's tip (a material outside the MERL hull is a
    vertex of its edit hull) can be a single point; the projection shows where the
    hull lies in the plane whatever the other components are.

    Parameters
    ----------
    vertices
        The hull's vertices ``(n, d)``.
    i, j
        The plane's components (``i != j``).

    Returns
    -------
    ndarray
        Vertices ``(k, 2)`` of the convex polygon, counter-clockwise; empty when the
        projected points are fewer than 3 or collinear.
    """
    from scipy.spatial import ConvexHull, QhullError

    if i == j:
        raise ValueError("the two components of a projection must differ")
    points = np.asarray(vertices, dtype=np.float64)[:, [i, j]]
    if points.shape[0] < 3:
        return np.zeros((0, 2))
    try:
        hull = ConvexHull(points)
    except QhullError:
        return np.zeros((0, 2))
    # In 2-D, Qhull lists the hull's vertices counter-clockwise.
    return np.ascontiguousarray(points[hull.vertices])


def point_in_polygon(point: ArrayLike, polygon: ArrayLike) -> bool:
    """Whether ``point`` (2,) lies inside or on a convex counter-clockwise polygon."""
    p = np.asarray(point, dtype=np.float64)
    poly = np.asarray(polygon, dtype=np.float64)
    if poly.shape[0] < 3:
        return False
    edges = np.roll(poly, -1, axis=0) - poly
    rel = p - poly
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    scale = np.abs(edges).max() + 1e-300
    return bool(np.all(cross >= -1e-12 * scale))


def heat_grid(
    evaluate: Evaluate,
    x: ArrayLike,
    i: int,
    j: int,
    box: ArrayLike,
    n: int = 48,
) -> NDArray[np.float64]:
    """Values of a scalar function over the ``(i, j)`` plane through ``x``.

    Parameters
    ----------
    evaluate
        Maps points ``(..., d)`` to values ``(...)``.
    x
        Point ``(d,)`` fixing the other components.
    i, j
        Free components: ``j`` varies along rows, ``i`` along columns.
    box
        ``(2, 2)`` bounds for components ``i`` and ``j``.
    n
        Cells per side.

    Returns
    -------
    ndarray
        ``(n, n)`` values at cell centres; row 0 is the *highest* ``v`` (image order, as
        implot's heat map draws the first row at the top).
    """
    bounds = np.asarray(box, dtype=np.float64)
    u = bounds[0, 0] + (np.arange(n) + 0.5) / n * (bounds[0, 1] - bounds[0, 0])
    v = bounds[1, 0] + (np.arange(n) + 0.5) / n * (bounds[1, 1] - bounds[1, 0])
    points = np.broadcast_to(np.asarray(x, dtype=np.float64), (n, n, len(np.asarray(x)))).copy()
    points[:, :, i] = u[None, :]
    points[:, :, j] = v[::-1, None]
    return np.asarray(evaluate(points), dtype=np.float64)


def profiles(
    evaluate: Evaluate,
    x: ArrayLike,
    ranges: ArrayLike,
    n: int = 64,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A scalar function along each component through ``x`` (others fixed).

    Parameters
    ----------
    evaluate
        Maps points ``(..., d)`` to values ``(...)``.
    x
        Point ``(d,)``.
    ranges
        ``(d, 2)`` interval per component.
    n
        Samples per component.

    Returns
    -------
    (ts, values)
        ``ts`` ``(d, n)`` the component values, ``values`` ``(d, n)`` the function.
    """
    x_ = np.asarray(x, dtype=np.float64)
    r = np.asarray(ranges, dtype=np.float64)
    d = x_.shape[0]
    ts = r[:, :1] + np.linspace(0.0, 1.0, n)[None, :] * (r[:, 1:] - r[:, :1])
    points = np.broadcast_to(x_, (d, n, d)).copy()
    for k in range(d):
        points[k, :, k] = ts[k]
    return ts, np.asarray(evaluate(points), dtype=np.float64)


def line_interval(A: ArrayLike, b: ArrayLike, x: ArrayLike, k: int) -> tuple[float, float] | None:
    """The values of component ``k`` for which ``x`` (others fixed) stays in ``A·x ≤ b``.

    Returns
    -------
    (low, high) or None
        The interval, or ``None`` when the line misses the hull.
    """
    A_ = np.asarray(A, dtype=np.float64)
    x_ = np.asarray(x, dtype=np.float64).copy()
    x_[k] = 0.0
    rhs = np.asarray(b, dtype=np.float64) - A_ @ x_
    coef = A_[:, k]
    low, high = -np.inf, np.inf
    pos, neg, zero = coef > 1e-15, coef < -1e-15, np.abs(coef) <= 1e-15
    if np.any(rhs[zero] < 0.0):
        return None
    if np.any(pos):
        high = float(np.min(rhs[pos] / coef[pos]))
    if np.any(neg):
        low = float(np.max(rhs[neg] / coef[neg]))
    if low > high:
        return None
    return low, high
