"""Iso-contour extraction and the walk along a contour, against analytic functions."""

from __future__ import annotations

import numpy as np
import pytest

from brdfedit.gui import contours, slicing


def _radial(centre: tuple[float, float], i: int = 1, j: int = 3):
    cu, cv = centre

    def f(points: np.ndarray) -> np.ndarray:
        return np.hypot(points[..., i] - cu, points[..., j] - cv)

    return f


@pytest.mark.parametrize("radius", [0.15, 0.3])
def test_iso_segments_of_a_radial_function_are_circles(radius: float) -> None:
    x = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    box = np.array([[-0.5, 0.5], [-0.4, 0.6]])
    centre = (0.05, 0.12)
    n = 64
    grid = slicing.heat_grid(_radial(centre), x, 1, 3, box, n)
    segments = contours.iso_segments(grid, radius, box)
    assert segments.shape[1:] == (2, 2) and segments.shape[0] > 20
    ends = segments.reshape(-1, 2)
    distance = np.hypot(ends[:, 0] - centre[0], ends[:, 1] - centre[1])
    cell = (box[0, 1] - box[0, 0]) / n
    # Linear interpolation of a distance function is exact along the axes and off by
    # at most about cell² / radius elsewhere.
    assert np.abs(distance - radius).max() < cell * cell / radius + 1e-9
    length = np.hypot(*(segments[:, 1] - segments[:, 0]).T).sum()
    assert length == pytest.approx(2 * np.pi * radius, rel=0.01)
    # A closed curve: every end point is shared by exactly two segments.
    keys, counts = np.unique(np.round(ends, 9), axis=0, return_counts=True)
    assert np.all(counts == 2), keys[counts != 2]


def test_iso_segments_of_a_plane_are_one_straight_line() -> None:
    box = np.array([[0.0, 1.0], [0.0, 1.0]])
    x = np.zeros(5)

    def f(points: np.ndarray) -> np.ndarray:
        return 2.0 * points[..., 0] + points[..., 2]

    grid = slicing.heat_grid(f, x, 0, 2, box, 20)
    segments = contours.iso_segments(grid, 1.2, box)
    ends = segments.reshape(-1, 2)
    np.testing.assert_allclose(2.0 * ends[:, 0] + ends[:, 1], 1.2, atol=1e-12)
    assert contours.iso_segments(grid, 10.0, box).shape == (0, 2, 2)


def test_a_saddle_is_split_by_the_centre_value() -> None:
    # Corners above, below, above, below: the centre decides which corners join.
    grid = np.array([[1.0, 0.0], [0.0, 1.0]])  # image order: TL, TR / BL, BR
    box = np.array([[0.0, 1.0], [0.0, 1.0]])
    low = contours.iso_segments(grid, 0.4, box)  # centre 0.5 above: TL–BR joined
    high = contours.iso_segments(grid, 0.6, box)  # centre below: TR–BL joined
    assert low.shape == high.shape == (2, 2, 2)
    centre = np.array([0.5, 0.5])

    # Each segment cuts off one corner; the cut-off corners are the below ones at 0.4
    # (TR, BL) and the above ones at 0.6 (TL, BR).
    def cut_corners(segments: np.ndarray) -> set[tuple[float, float]]:
        corners = {(0.25, 0.25), (0.75, 0.25), (0.75, 0.75), (0.25, 0.75)}
        out = set()
        for seg in segments:
            mid = seg.mean(axis=0)
            nearest = min(corners, key=lambda c: np.hypot(*(np.array(c) - mid)))
            assert np.hypot(*(mid - centre)) > 0.05
            out.add(nearest)
        return out

    assert cut_corners(low) == {(0.75, 0.75), (0.25, 0.25)}
    assert cut_corners(high) == {(0.25, 0.75), (0.75, 0.25)}


def test_step_along_a_circle_keeps_the_radius_and_walks_the_arc() -> None:
    centre = (0.2, -0.1)
    f = _radial(centre, 0, 4)
    x = np.array([0.5, 0.7, 0.1, 0.9, -0.1])  # radius 0.3 from the centre
    step = contours.step_along_contour(f, x, 0, 4, 0.2)
    assert step.stopped == ""
    r = np.hypot(step.x[0] - centre[0], step.x[4] - centre[1])
    assert r == pytest.approx(0.3, abs=contours.CONTOUR_TOLERANCE)
    np.testing.assert_array_equal(step.x[[1, 2, 3]], x[[1, 2, 3]])
    # Arc of length 0.2 on a circle of radius 0.3: an angle of 2/3 rad; positive
    # distance goes counter-clockwise round a minimum's level set (gradient outward).
    a0 = np.arctan2(x[4] - centre[1], x[0] - centre[0])
    a1 = np.arctan2(step.x[4] - centre[1], step.x[0] - centre[0])
    assert a1 - a0 == pytest.approx(0.2 / 0.3, abs=0.01)
    back = contours.step_along_contour(f, step.x, 0, 4, -0.2)
    np.testing.assert_allclose(back.x, x, atol=2e-3)


def test_step_stops_at_the_edge_of_the_region() -> None:
    f = _radial((0.0, 0.0), 0, 1)
    x = np.array([0.3, 0.0, 0.0, 0.0, 0.0])
    step = contours.step_along_contour(f, x, 0, 1, 1.0, inside=lambda p: p[1] < 0.1)
    assert step.stopped == "outside"
    assert step.x[1] < 0.1 and step.x[1] > 0.1 - 0.011
    assert step.walked < 1.0
    assert abs(step.value - 0.3) <= contours.CONTOUR_TOLERANCE


# ----------------------------------------------------- headless parts of the app panels


def test_tasks_run_in_order_and_report_errors() -> None:
    from brdfedit.gui.apps_state import Tasks

    tasks = Tasks()
    try:
        order: list[int] = []
        futures = [tasks.submit(lambda k=k: order.append(k) or k * k) for k in range(5)]
        assert [f.result(timeout=10) for f in futures] == [0, 1, 4, 9, 16]
        assert order == [0, 1, 2, 3, 4]

        def fail() -> None:
            raise ValueError("broken")

        with pytest.raises(ValueError, match="broken"):
            tasks.submit(fail).result(timeout=10)
    finally:
        tasks.stop()
    assert tasks.submit(lambda: 1).cancelled()


def test_shading_codes_follow_the_paper_rule() -> None:
    from scipy import stats

    from brdfedit.analysis import Correlation
    from brdfedit.gui.apps_panels import class_codes

    rng = np.random.default_rng(7)
    n = 40
    base = rng.normal(size=n)
    # Columns with known strengths of correlation to the first one, and one unrelated.
    columns = [base]
    for weight in (3.0, 1.2, 0.8, -3.0, -1.2):
        columns.append(weight * base + rng.normal(size=n))
    columns.append(rng.normal(size=n))
    values = np.stack(columns, axis=1)
    m = values.shape[1]
    r = np.corrcoef(values, rowvar=False)
    p = np.array(
        [
            [stats.pearsonr(values[:, i], values[:, j]).pvalue if i != j else 0.0 for j in range(m)]
            for i in range(m)
        ]
    )
    codes = class_codes(Correlation("test", "synthetic", n, r, p, r, p))
    for i in range(m):
        for j in range(m):
            size = abs(r[i, j])
            expected = (
                0
                if p[i, j] > 0.05
                else int(np.sign(r[i, j])) * (3 if size > 0.8 else 2 if size > 0.7 else 1)
            )
            assert codes[i, j] == expected
    assert {abs(c) for c in codes[0, 1:]} >= {1, 3}  # the test covers several classes


def test_table_thumbnails_without_gl_make_cpu_previews() -> None:
    from brdfedit.gui.apps_state import TableThumbnails

    thumbs = TableThumbnails(None)
    table = np.full((3, 90, 90, 180), 0.1, dtype=np.float32)
    thumbs.add(("strip", 0), table)
    thumbs.add(("strip", 1), table)
    assert thumbs.pending == 2 and thumbs.texture_id(("strip", 0)) is None
    thumbs.step(1000.0)
    assert thumbs.pending == 0
    assert thumbs.texture_id(("strip", 0)) is not None
    thumbs.clear()
    assert thumbs.texture_id(("strip", 1)) is None


def test_a_contour_walk_stays_in_the_edit_hull_of_an_outside_material() -> None:
    """The walk's region is the hull the material's edits move in (the one the space
    view draws), not the MERL hull widened by how far the material lies outside it."""
    import dataclasses
    import itertools
    from types import SimpleNamespace

    from brdfedit.gamut import edit_hull_for
    from brdfedit.gui.apps_panels import _hull_margin
    from brdfedit.hull import Hull
    from test_gui_state import _snapshot, _state

    # A unit cube stands for the MERL hull; the material sits 0.5 beyond one face.
    cube = Hull(np.array(list(itertools.product((0.0, 1.0), repeat=5))))
    source = np.array([1.5, 0.5, 0.5, 0.5, 0.5])
    edit_hull = edit_hull_for(source, cube)
    state = _state()
    state.core = SimpleNamespace(A=cube.A, b=cube.b)  # type: ignore[assignment]
    state.snap = dataclasses.replace(_snapshot("s", {}), x=source, edit_hull=edit_hull)
    inside = _hull_margin(state)
    # Towards the cube, inside the edit hull (the segment from the source to a corner's
    # neighbourhood): allowed.
    assert inside(0.5 * source + 0.5 * np.array([1.0, 0.9, 0.5, 0.5, 0.5]))
    assert inside(np.full(5, 0.5))
    # As far outside the cube as the source, but beside it: outside the edit hull (only
    # its tip reaches x0 = 1.5), so a walk may not go there.
    beside = np.array([1.5, 1.4, 0.5, 0.5, 0.5])
    assert not bool(edit_hull.contains(beside))
    assert not inside(beside)
