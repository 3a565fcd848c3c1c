"""The streaming kernels of the space against straightforward float64 NumPy references.

The kernels work on the whole MERL grid in cache-sized blocks over two threads; the
references below work on the space's entries with plain boolean indexing, in one
piece, in float64, from the formulas of DESIGN §3 (``brdfedit.space`` docstring).
Block sizes are also set to odd values, so that blocks end at unaligned entries and
holes (unmeasured or NaN entries) fall on their edges.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from brdfedit import _blas, merl, nbrdf, space
from brdfedit.errors import MerlFormatError
from brdfedit.space import EPSILON, N_COMPONENTS, TIKHONOV_ETA, Space

#: Relative agreement of the float64 kernels with the references.
F64_RTOL = 1e-10
#: The projection's stated bound on α, relative to the largest of its channel (float32
#: block products, summed in float64).
ALPHA_RTOL = 1e-5
#: The float32 display kernel's stated bound, on the scale ρ + ε/w (FastReconstructor).
F32_BOUND = 4e-6
#: Odd block sizes: a prime, and one that leaves a one-entry last block.
ODD_BLOCKS = [7919, (merl.N_ENTRIES - 1) // 3]


@pytest.fixture(scope="module")
def built() -> Space:
    return space.load_space()


@pytest.fixture(scope="module")
def holey() -> merl.MerlBRDF:
    """A real material with unmeasured entries: random ones, NaN ones, a whole block
    and the entries on both sides of block edges."""
    stored = nbrdf.preset("blue-metallic-paint2").stored.reshape(3, -1).copy()
    rng = np.random.default_rng(12)
    stored[:, rng.random(merl.N_ENTRIES) < 0.03] = -1.0
    stored[1, rng.random(merl.N_ENTRIES) < 0.01] = -0.5  # one channel unmeasured
    stored[2, rng.random(merl.N_ENTRIES) < 0.002] = np.nan
    for edge in (_blas.BLOCK_ENTRIES, *ODD_BLOCKS):
        stored[:, [edge - 1, edge, 2 * edge - 1, 2 * edge]] = -1.0
    stored[:, 5 * _blas.BLOCK_ENTRIES : 6 * _blas.BLOCK_ENTRIES] = -1.0  # a whole block
    stored[:, -1] = -1.0
    return merl.MerlBRDF(stored=stored.reshape(3, *merl.SHAPE))


def _reference_projection(
    sp: Space, brdf: merl.MerlBRDF
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """α (3, k), z − μ (3, n) and the measured flags (n,), on the space's entries."""
    flat = sp.mask.reshape(-1)
    stored = brdf.stored.reshape(3, -1)[:, flat]
    with np.errstate(invalid="ignore"):
        valid = np.all(stored >= 0.0, axis=0)  # NaN compares False: unmeasured
    rho = np.where(valid, stored, 0.0) * merl.SCALE[:, None]
    z = np.log((rho * sp.weights + EPSILON) / (sp.median + EPSILON))
    centred = z - sp.mean
    q = sp.basis[valid]
    damped = q.T @ q + TIKHONOV_ETA**2 * np.eye(q.shape[1])
    alpha = np.linalg.solve(damped, (centred[:, valid] @ q).T).T
    return alpha, centred, valid


def _reference_display(
    sp: Space,
    brdf: merl.MerlBRDF,
    lab: npt.NDArray[np.float64],
    weight: float | None,
    lab_src: npt.NDArray[np.float64] | None = None,
) -> npt.NDArray[np.float64]:
    """The display table on the space's entries, float64: relative to the source at
    coordinates ``lab_src`` (``weight`` = share of the residual kept), or the plain
    formula (``weight`` None)."""
    alpha = sp.lab_to_alpha(lab)
    if weight is None:
        z = alpha @ sp.basis.T + sp.mean
        return np.maximum((np.exp(z) * (sp.median + EPSILON) - EPSILON) / sp.weights, 0.0)
    _, centred, valid = _reference_projection(sp, brdf)
    alpha_src = sp.lab_to_alpha(lab_src)
    fitted = alpha_src @ sp.basis.T
    residual = np.where(valid, centred - fitted, 0.0)
    # The source's values; unmeasured entries hold the 5-component values.
    rho_src = np.where(
        valid,
        np.maximum(brdf.stored.reshape(3, -1)[:, sp.mask.reshape(-1)], 0.0) * merl.SCALE[:, None],
        np.maximum((np.exp(fitted + sp.mean) * (sp.median + EPSILON) - EPSILON) / sp.weights, 0),
    )
    delta = (alpha - alpha_src) @ sp.basis.T - (1.0 - weight) * residual
    return np.maximum(rho_src + np.expm1(delta) * (rho_src + EPSILON / sp.weights), 0.0)


@pytest.fixture(params=[None, *ODD_BLOCKS], ids=["default-blocks", "blocks-7919", "blocks-n/3"])
def block(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> int:
    size = request.param or _blas.BLOCK_ENTRIES
    monkeypatch.setattr(space, "_BLOCK", size)
    return int(size)


def test_for_blocks_covers_the_range_once_in_order() -> None:
    for total, size in [(0, 5), (1, 5), (10, 3), (100, 7), (7, 100)]:
        seen = np.zeros(total, dtype=int)

        def mark(s: int, e: int, seen: npt.NDArray[np.int_] = seen) -> int:
            seen[s:e] += 1
            return s

        starts = _blas.for_blocks(mark, total, size)
        assert starts == list(range(0, total, size))
        assert np.all(seen == 1)


def test_for_blocks_raises_after_all_blocks_ran() -> None:
    ran: list[int] = []

    def fail_first(s: int, e: int) -> None:
        ran.append(s)
        if s == 0:
            raise ValueError("first block")

    with pytest.raises(ValueError, match="first block"):
        _blas.for_blocks(fail_first, 40, 10)
    # The other thread's blocks were finished before the error came back.
    assert {10, 30} <= set(ran)


def test_projection_matches_the_float64_reference(
    built: Space, holey: merl.MerlBRDF, block: int
) -> None:
    proj = built.project(holey)
    alpha, centred, valid = _reference_projection(built, holey)
    assert np.array_equal(proj.valid, valid)
    # α: the stated float32 bound of the block products (Space.project).
    scale = np.abs(alpha).max(axis=1, keepdims=True)
    assert np.all(np.abs(proj.alpha - alpha) <= ALPHA_RTOL * scale)
    assert np.allclose(proj.lab, built.alpha_to_lab(alpha), rtol=0.0, atol=1e-3)
    # z − μ of measured entries: float64.
    assert np.allclose(proj.centred[:, valid], centred[:, valid], rtol=F64_RTOL, atol=1e-12)
    # Unmeasured entries get the fitted values of the coefficients found.
    fitted = proj.alpha @ built.basis[~valid].T
    assert np.allclose(proj.centred[:, ~valid], fitted, rtol=1e-9, atol=1e-12)
    outside = ~built.mask.reshape(-1)
    assert np.all(proj.centred_grid[:, outside] == 0.0)
    assert proj.residual.shape == (3, built.n_entries)
    assert np.all(proj.residual[:, ~valid] == 0.0)


def test_projection_does_not_depend_on_the_blocks(built: Space, holey: merl.MerlBRDF) -> None:
    first = built.project(holey)
    space._BLOCK = ODD_BLOCKS[0]
    try:
        other = built.project(holey)
    finally:
        space._BLOCK = _blas.BLOCK_ENTRIES
    measured = first.measured_grid
    assert np.array_equal(measured, other.measured_grid)
    # z − μ of measured entries is computed per entry; α (and the fitted values of
    # the others) come from sums that run in another order.
    assert np.array_equal(first.centred_grid[:, measured], other.centred_grid[:, measured])
    assert np.array_equal(first.fill_index, other.fill_index)
    scale = np.abs(first.alpha).max(axis=1, keepdims=True)
    assert np.all(np.abs(first.alpha - other.alpha) <= ALPHA_RTOL * scale)


def test_read_project_is_read_then_project(
    built: Space, holey: merl.MerlBRDF, block: int, tmp_path: Path
) -> None:
    stored = holey.stored.copy()
    stored[np.isnan(stored)] = -1.0  # a file holds no NaN
    path = merl.write(tmp_path / "holey.binary", merl.MerlBRDF(stored=stored))
    table, proj = built.read_project(path)
    assert table.path == path
    assert np.array_equal(table.stored, stored)
    expected = built.project(merl.read(path))
    assert np.array_equal(proj.alpha, expected.alpha)
    assert np.array_equal(proj.centred_grid, expected.centred_grid)
    assert np.array_equal(proj.measured_grid, expected.measured_grid)
    assert np.array_equal(proj.fill_index, expected.fill_index)


@pytest.mark.parametrize("where", [0, _blas.BLOCK_ENTRIES, 2 * merl.N_ENTRIES + 12345, -1])
def test_read_project_rejects_a_nonfinite_value(
    built: Space, tmp_path: Path, where: int, block: int
) -> None:
    data = np.full(3 * merl.N_ENTRIES, 0.25)
    data[where] = np.inf
    data[7] = np.nan
    path = tmp_path / "bad.binary"
    path.write_bytes(np.array(merl.SHAPE, "<i4").tobytes() + data.astype("<f8").tobytes())
    n_bad = int(np.count_nonzero(~np.isfinite(data)))
    with pytest.raises(MerlFormatError, match=f"{n_bad} NaN/Inf entries"):
        built.read_project(path)
    with pytest.raises(MerlFormatError, match=f"{n_bad} NaN/Inf entries"):
        merl.read(path)


def test_read_accepts_values_up_to_the_physical_bound_and_refuses_beyond(
    tmp_path: Path,
) -> None:
    # The bound is on physical values (stored × the channel's scale): a file just under
    # the bound in every channel reads whole; one entry 1 % beyond it is refused.
    scale = np.asarray(merl.SCALE, dtype=np.float64).reshape(3, 1)
    stored = np.broadcast_to(0.999999 * merl.MAX_VALUE / scale, (3, merl.N_ENTRIES)).copy()
    path = tmp_path / "bright.binary"
    header = np.array(merl.SHAPE, "<i4").tobytes()
    path.write_bytes(header + stored.astype("<f8").tobytes())
    np.testing.assert_array_equal(merl.read(path).stored.reshape(3, -1), stored)
    stored[2, 12345] *= 1.01
    path.write_bytes(header + stored.astype("<f8").tobytes())
    with pytest.raises(MerlFormatError, match=r"bright\.binary: bad values.*found 1\.01e\+12"):
        merl.read(path)


def test_read_project_folds_a_360_bin_file(built: Space, tmp_path: Path) -> None:
    stored = nbrdf.preset("gray-plastic").stored
    both = np.concatenate([stored, stored], axis=-1)
    path = tmp_path / "wide.binary"
    path.write_bytes(np.array((90, 90, 360), "<i4").tobytes() + both.astype("<f8").tobytes())
    table, proj = built.read_project(path)
    assert np.array_equal(table.stored, stored)
    assert np.array_equal(proj.alpha, built.project(merl.MerlBRDF(stored=stored)).alpha)


@pytest.mark.parametrize("weight", [1.0, 0.3, 0.0])
def test_display_table_matches_the_float64_reference(
    built: Space, holey: merl.MerlBRDF, weight: float, block: int
) -> None:
    proj = built.project(holey)
    lab = proj.lab.copy()
    lab[:, 0] += np.array([3.0, -2.0, 1.5, 1.0, -0.5])[:N_COMPONENTS]
    fast = built.fast_reconstructor(proj)
    m = built.mask
    expected = _reference_display(built, holey, lab, weight, proj.lab)
    scale = EPSILON / built.weights
    for table in (fast.table(lab, weight), np.moveaxis(fast.table_rgba(lab, weight), -1, 0)):
        got = table[:3][:, m].astype(np.float64)
        assert np.all(np.abs(got - expected) <= F32_BOUND * (expected + scale))
        # Outside the mask: the source's own values (0 where it did not measure).
        outside = np.where(holey.stored[:, ~m] >= 0, holey.stored[:, ~m], 0.0)
        outside = (outside * merl.SCALE[:, None]).astype(np.float32)
        assert np.array_equal(table[:3][:, ~m], outside)
    assert np.all(fast.table_rgba(lab, weight)[..., 3] == 1.0)


def test_unedited_display_table_is_the_source(built: Space, holey: merl.MerlBRDF) -> None:
    proj = built.project(holey)
    table = built.fast_reconstructor(proj).table(proj.lab, 1.0)
    valid = proj.measured_grid.reshape(merl.SHAPE)
    source = (np.maximum(holey.stored, 0.0) * merl.SCALE[:, None, None, None]).astype(np.float32)
    assert np.array_equal(table[:, valid], source[:, valid])


def test_plain_display_table_matches_the_float64_reference(
    built: Space, holey: merl.MerlBRDF, block: int
) -> None:
    lab = built.project(holey).lab
    got = built.fast_reconstructor().table(lab)
    m = built.mask
    expected = _reference_display(built, holey, lab, None)
    scale = EPSILON / built.weights
    assert np.all(np.abs(got[:, m] - expected) <= F32_BOUND * (expected + scale))
    assert np.all(got[:, ~m] == 0.0)


def test_display_table_stays_finite_when_the_exponent_overflows(
    built: Space, holey: merl.MerlBRDF
) -> None:
    proj = built.project(holey)
    lab = proj.lab.copy()
    lab[0, 0] += 400.0  # e^Δ overflows float32 on many entries
    table = built.fast_reconstructor(proj).table(lab, 0.5)
    assert np.all(np.isfinite(table)) and table.min() >= 0.0


@pytest.mark.parametrize("weight", [1.0, 0.4])
def test_save_reconstruction_matches_the_float64_reference(
    built: Space, holey: merl.MerlBRDF, weight: float
) -> None:
    proj = built.project(holey)
    lab = proj.lab.copy()
    lab[:, 0] += np.array([-2.0, 1.0, 0.5, -1.0, 2.0])[:N_COMPONENTS]
    got = built.reconstruct_entries(lab, proj, weight)
    expected = _reference_display(built, holey, lab, weight, proj.lab)
    scale = EPSILON / built.weights
    assert np.all(np.abs(got - expected) <= 1e-9 * (expected + scale))


@pytest.mark.skipif(not hasattr(os, "preadv"), reason="positioned reads (POSIX) only")
def test_read_completes_short_reads_and_reports_a_shrunk_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    table = nbrdf.preset("gray-plastic")
    path = merl.write(tmp_path / "t.binary", table)
    real = os.preadv

    def short(fd: int, buffers: list[memoryview], offset: int) -> int:
        return real(fd, [buffers[0][:1000]], offset)  # at most 1000 bytes a call

    monkeypatch.setattr(os, "preadv", short)
    assert np.array_equal(merl.read(path).stored, table.stored)
    monkeypatch.setattr(os, "preadv", lambda fd, buffers, offset: 0)
    with pytest.raises(MerlFormatError, match="shrank"):
        merl.read(path)
