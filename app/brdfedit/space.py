"""The perceptual PCA control space (Serrano et al. 2016, after Nielsen et al. 2015).

Per valid entry e and channel c of a table with physical values ρ:

1. cosine weight ``w_e = cosθi·cosθo`` at the bin reference angles (φh = 0); valid
   entries have both cosines > 0 (1,111,432 of 1,458,000);
2. median reference ``m_e`` = median of ρ·w over the 300 training observations
   (100 materials × 3 channels);
3. log-relative mapping ``z = ln((ρ·w + ε)/(m + ε))``, ε = 0.001;
4. PCA of the 300 mapped observations: ``z ≈ Q·α + μ`` where the columns of Q are the
   first principal directions scaled by their singular values, so the training
   coefficients have unit norm per component;
5. per component i, (α_R[i], α_G[i], α_B[i]) is read as a linear RGB colour and turned
   into CIE 1976 L*a*b* with the authors' constants ("Lab-like" coordinates);
6. an affine map, fitted on the 94 MERL materials that the paper also published,
   aligns our basis (which differs by signs and a small rotation) with the authors'
   coordinates; everything downstream uses the aligned coordinates.

The space is built once from the neural BRDFs and cached in the user cache directory,
keyed by a hash of the input files and of the code that builds it.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import logging
import threading
import time
import zipfile
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import config, fileio, merl, nbrdf
from . import hull as hull_module
from ._blas import BLOCK_ENTRIES, N_THREADS, for_blocks, with_single_threaded_blas
from .constants import N_COMPONENTS
from .errors import DatasetError, InputError
from .hull import published_merl_coordinates

__all__ = [
    "ALBEDO_STRIDE",
    "EPSILON",
    "N_COMPONENTS",
    "RGB_TO_XYZ",
    "TIKHONOV_ETA",
    "WHITE_XYZ",
    "FastReconstructor",
    "Projection",
    "Space",
    "build_space",
    "lab_to_rgb",
    "load_space",
    "published_merl_coordinates",
    "rgb_to_lab",
    "space_cache_key",
]

EPSILON = 0.001
#: The authors' damping of the least-squares projection (on the singular values).
TIKHONOV_ETA = 40.0
RGB_TO_XYZ: npt.NDArray[np.float64] = np.array(
    [
        [0.412453, 0.357580, 0.180423],
        [0.212671, 0.715160, 0.072169],
        [0.019334, 0.119193, 0.950227],
    ]
)
XYZ_TO_RGB: npt.NDArray[np.float64] = np.asarray(np.linalg.inv(RGB_TO_XYZ), dtype=np.float64)
WHITE_XYZ: npt.NDArray[np.float64] = np.array([0.950456, 1.0, 1.088754])
_DELTA_T = 0.008856
_KAPPA = 7.787
_BUILD_VERSION = "space-v1"
#: Every ALBEDO_STRIDE-th entry is used to estimate a material's albedo colour.
ALBEDO_STRIDE = 37
ProgressFn = Callable[[str, float], None]
#: Entries per block of the streaming kernels (tests set odd values).
_BLOCK = BLOCK_ENTRIES
#: Longest float32 sum of a projection's block products (see Space.project).
_F32_RUN = BLOCK_ENTRIES
#: Fewest measured entries of the space that a projection accepts.
_MIN_MEASURED = 1000
#: Largest value a display table may hold: keeps an overflowed e^Δ finite.
_DISPLAY_MAX = np.float32(1e30)
#: Stored → physical, as a column that scales the three channels of a block.
_SCALE_COLUMN: npt.NDArray[np.float64] = merl.SCALE[:, None]
_SCRATCH = threading.local()


def _scratch(rows: int, length: int) -> npt.NDArray[np.float32]:
    """A float32 (rows, length) work array of the calling thread, reused across calls
    (a fresh one per block would cost an allocation and, when large, page faults)."""
    key = (rows, length)
    cache: dict[tuple[int, int], npt.NDArray[np.float32]] | None = getattr(_SCRATCH, "arrays", None)
    if cache is None:
        cache = _SCRATCH.arrays = {}
    out = cache.get(key)
    if out is None:
        out = cache[key] = np.empty(key, dtype=np.float32)
    return out


# --------------------------------------------------------------------------- Lab


def _f(t: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    # The linear branch also covers negative t, as in the authors' code.
    return np.where(t > _DELTA_T, np.cbrt(np.maximum(t, _DELTA_T)), _KAPPA * t + 16.0 / 116.0)


def _f_inv(f: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    f_delta = _DELTA_T ** (1.0 / 3.0)
    return np.where(f > f_delta, f**3, (f - 16.0 / 116.0) / _KAPPA)


def rgb_to_lab(rgb: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The "Lab-like" transform of linear RGB triples.

    Parameters
    ----------
    rgb
        Array of shape (..., 3): linear RGB (here, PCA coefficients per channel).

    Returns
    -------
    ndarray
        CIE 1976 L*a*b* with the authors' constants, shape (..., 3); L in [0, 100]
        for colours in [0, 1], but any real value is accepted.
    """
    xyz = np.asarray(rgb, dtype=np.float64) @ RGB_TO_XYZ.T / WHITE_XYZ
    fx, fy, fz = _f(xyz[..., 0]), _f(xyz[..., 1]), _f(xyz[..., 2])
    return np.stack([116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)], axis=-1)


def lab_to_rgb(lab: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Inverse of :func:`rgb_to_lab`, shape (..., 3) → (..., 3)."""
    lab_arr = np.asarray(lab, dtype=np.float64)
    fy = (lab_arr[..., 0] + 16.0) / 116.0
    fx = fy + lab_arr[..., 1] / 500.0
    fz = fy - lab_arr[..., 2] / 200.0
    xyz = np.stack([_f_inv(fx), _f_inv(fy), _f_inv(fz)], axis=-1) * WHITE_XYZ
    return xyz @ XYZ_TO_RGB.T


def _y_from_l(lightness: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return _f_inv((np.asarray(lightness, dtype=np.float64) + 16.0) / 116.0)


def _l_from_y(y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return 116.0 * _f(np.asarray(y, dtype=np.float64)) - 16.0


# ------------------------------------------------------------------------ Space


@dataclass(frozen=True, eq=False)
class Projection:
    """A table's coordinates in the space, with what it takes to rebuild it exactly.

    :meth:`Space.project` computes the coordinates and the mapped values on the whole
    MERL grid in one pass; the per-entry arrays on the space's entries (:attr:`valid`,
    :attr:`rho`, :attr:`centred`, :attr:`residual`) are derived from them on first
    use and kept. The projection refers to the table's stored values without copying
    them, so that table must not be modified afterwards.

    Attributes
    ----------
    lab
        (L, a, b) per component, shape (5, 3), in the authors' aligned coordinates.
    alpha
        The unaligned coefficients α, shape (3, k).
    centred_grid
        z − μ on the whole grid, shape (3, 1458000), float64: 0 outside the space's
        mask, and Q·α on entries the source did not measure (so their residual is 0).
    measured_grid
        Whether the source measured each grid entry, shape (1458000,).
    stored
        The source table's stored values, shape (3, 1458000) (a reference).
    fill_index, fill_rho
        The space's entries the source did not measure, and their 5-component physical
        values, shape (3, len(fill_index)).
    mask_flat, basis
        The space's mask (1458000,) and basis (n, k) (references).
    """

    lab: npt.NDArray[np.float64]
    alpha: npt.NDArray[np.float64]
    centred_grid: npt.NDArray[np.float64] = field(repr=False)
    measured_grid: npt.NDArray[np.bool_] = field(repr=False)
    stored: npt.NDArray[np.float64] = field(repr=False)
    fill_index: npt.NDArray[np.intp] = field(repr=False)
    fill_rho: npt.NDArray[np.float64] = field(repr=False)
    mask_flat: npt.NDArray[np.bool_] = field(repr=False)
    basis: npt.NDArray[np.float64] = field(repr=False)
    _derived: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def x(self) -> npt.NDArray[np.float64]:
        """The functional input L/100, shape (5,)."""
        return self.lab[:, 0] / 100.0

    def _get(self, key: str, make: Callable[[], Any]) -> Any:
        value = self._derived.get(key)
        if value is None:
            value = make()
            self._derived[key] = value
        return value

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Which of the space's entries the source measured, shape (n,)."""
        return self._get("valid", lambda: self.measured_grid[self.mask_flat])

    @property
    def rho_grid(self) -> npt.NDArray[np.float64]:
        """Physical values on the whole grid, ≥ 0, shape (3, 1458000), float64; the
        space's unmeasured entries hold the 5-component values, others outside the
        mask the source's own (0 where unmeasured)."""

        def make() -> npt.NDArray[np.float64]:
            # fmax: an in-memory NaN (unmeasured, as for project) shows as 0, not NaN.
            out = np.fmax(self.stored, 0.0) * merl.SCALE[:, None]
            out[:, self.fill_index] = self.fill_rho
            return out

        return self._get("rho_grid", make)

    @property
    def rho(self) -> npt.NDArray[np.float64]:
        """The source's physical values on the space's entries, shape (3, n); entries
        it did not measure hold the 5-component reconstruction instead."""
        return self._get("rho", lambda: self.rho_grid[:, self.mask_flat])

    @property
    def centred(self) -> npt.NDArray[np.float64]:
        """z − μ on the space's entries, shape (3, n) (Q·α where unmeasured)."""
        return self._get("centred", lambda: self.centred_grid[:, self.mask_flat])

    @property
    def residual(self) -> npt.NDArray[np.float64]:
        """z − Q·α − μ per channel on the space's entries, shape (3, n), float64 (0 on
        entries the source did not measure)."""
        return self._get(
            "residual", lambda: _residual(self.centred, self.alpha, self.basis, self.valid)
        )


def _residual(
    centred: npt.NDArray[np.float64],
    alpha: npt.NDArray[np.float64],
    basis: npt.NDArray[np.float64],
    valid: npt.NDArray[np.bool_],
) -> npt.NDArray[np.float64]:
    out = np.empty_like(centred)
    n = centred.shape[1]

    def block(s: int, e: int) -> None:
        np.matmul(alpha, basis[s:e].T, out=out[:, s:e])
        np.subtract(centred[:, s:e], out[:, s:e], out=out[:, s:e])

    for_blocks(block, n, _BLOCK)
    out[:, ~valid] = 0.0
    return out


@dataclass(eq=False)
class Space:
    """A built control space.

    Attributes
    ----------
    mask
        Entries of the MERL grid used (both cosines > 0), shape (90, 90, 180).
    weights
        cosθi·cosθo on those entries, shape (n,).
    median
        Median reference m, shape (n,).
    mean
        PCA offset μ, shape (n,).
    basis
        Q, shape (n, k): principal directions scaled by their singular values.
    singular_values
        All singular values of the centred training matrix, shape (300,).
    align_matrix, align_offset
        The affine map of our α (per channel) to the authors': α' = α·M + t, with M of
        shape (5, 5) and t of shape (5,).
    training_names
        The 100 material names; ``training_alpha`` has shape (100, 3, k).
    report
        Figures measured while building (see :meth:`report_dict`).
    """

    mask: npt.NDArray[np.bool_]
    weights: npt.NDArray[np.float64]
    median: npt.NDArray[np.float64]
    mean: npt.NDArray[np.float64]
    basis: npt.NDArray[np.float64]
    singular_values: npt.NDArray[np.float64]
    align_matrix: npt.NDArray[np.float64]
    align_offset: npt.NDArray[np.float64]
    training_names: list[str]
    training_alpha: npt.NDArray[np.float64]
    report: dict[str, Any] = field(default_factory=dict)
    key: str = ""
    _fast: dict[str, Any] = field(default_factory=dict, repr=False)

    # ---------------------------------------------------------------- properties
    @property
    def n_entries(self) -> int:
        """Number of entries of the space (valid entries of the grid)."""
        return int(self.weights.shape[0])

    @property
    def explained_variance(self) -> npt.NDArray[np.float64]:
        """Fraction of the variance explained by each kept component, shape (k,)."""
        s2 = self.singular_values**2
        return s2[: self.basis.shape[1]] / s2.sum()

    @property
    def align_inverse(self) -> npt.NDArray[np.float64]:
        """M⁻¹ of the alignment."""
        if "align_inv" not in self._fast:
            self._fast["align_inv"] = np.linalg.inv(self.align_matrix)
        return self._fast["align_inv"]

    # ---------------------------------------------------------------- mapping
    def to_z(self, rho: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Log-relative mapping of physical values on the space's entries, (..., n)."""
        values = np.asarray(rho, dtype=np.float64)
        return np.log((values * self.weights + EPSILON) / (self.median + EPSILON))

    def from_z(
        self, z: npt.ArrayLike, index: npt.NDArray[np.intp] | None = None
    ) -> npt.NDArray[np.float64]:
        """Inverse of :meth:`to_z`, clamped at 0, (..., n).

        With ``index``, ``z`` holds only those of the space's entries.
        """
        zz = np.asarray(z, dtype=np.float64)
        median = self.median if index is None else self.median[index]
        weights = self.weights if index is None else self.weights[index]
        rho = (np.exp(zz) * (median + EPSILON) - EPSILON) / weights
        return np.maximum(rho, 0.0)

    def alpha_to_lab(self, alpha: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Unaligned coefficients (..., 3, k) → aligned (L, a, b) per component (..., k, 3)."""
        aligned = np.asarray(alpha, dtype=np.float64) @ self.align_matrix + self.align_offset
        return rgb_to_lab(np.swapaxes(aligned, -1, -2))

    def lab_to_alpha(self, lab: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Inverse of :meth:`alpha_to_lab`: (..., k, 3) → (..., 3, k)."""
        aligned = np.swapaxes(lab_to_rgb(lab), -1, -2)
        return (aligned - self.align_offset) @ self.align_inverse

    # ---------------------------------------------------------------- projection
    def project_alpha(
        self, rho: npt.NDArray[np.float64], valid: npt.NDArray[np.bool_] | None = None
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Damped least-squares coefficients of one table.

        Parameters
        ----------
        rho
            Physical values on the space's entries, shape (3, n).
        valid
            Entries to use, shape (n,); default all.

        Returns
        -------
        alpha, z
            Unaligned coefficients (3, k) and the mapped values z (3, n).
        """
        z = self.to_z(np.maximum(rho, 0.0))
        centred = z - self.mean
        if valid is None or bool(np.all(valid)):
            q = self.basis
            gram = self._gram_full()
            rhs = centred @ q
        else:
            q = self.basis[valid]
            gram = q.T @ q
            rhs = centred[:, valid] @ q
        damped = gram + TIKHONOV_ETA**2 * np.eye(gram.shape[0])
        alpha = np.asarray(np.linalg.solve(damped, rhs.T).T, dtype=np.float64)
        return alpha, z

    def _gram_full(self) -> npt.NDArray[np.float64]:
        if "gram" not in self._fast:
            self._fast["gram"] = self.basis.T @ self.basis
        return self._fast["gram"]

    def _grid_constants(
        self,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float32]]:
        """Weights, z offsets and transposed float32 basis on the whole grid (made once
        per space).

        Outside the mask the weight is 0, the offset ln ε (so z − μ is exactly 0 there)
        and the basis 0 (so those entries add nothing to a projection). The basis is
        (k, 1458000) (the first rows of :meth:`_basis_mean32`): a block of it is k
        contiguous runs, which BLAS multiplies about twice as fast as the (block, k)
        rows of the untransposed layout, and float32 halves what a projection reads.
        """
        if "grid" not in self._fast:
            flat = self.mask.reshape(-1)
            weights = np.zeros(merl.N_ENTRIES)
            weights[flat] = self.weights
            # z − μ = ln(ρ·w + ε) − (ln(m + ε) + μ): one subtraction per value.
            offset = np.full(merl.N_ENTRIES, np.log(EPSILON))
            offset[flat] = np.log(self.median + EPSILON) + self.mean
            self._fast["grid"] = (weights, offset)
        weights, offset = self._fast["grid"]
        return weights, offset, self._basis_mean32()[: self.basis.shape[1]]

    def _basis_mean32(self) -> npt.NDArray[np.float32]:
        """Q and μ on the whole grid as (k + 1, 1458000) float32 rows (0 outside the mask),
        made once per space; shared by projections and display reconstructors."""
        if "basis_mean32" not in self._fast:
            k = self.basis.shape[1]
            rows = np.zeros((k + 1, merl.N_ENTRIES), dtype=np.float32)
            rows[:, self.mask.reshape(-1)] = np.vstack([self.basis.T, self.mean])
            self._fast["basis_mean32"] = rows
            self._fast["basis_t32"] = rows[:k]  # one object per space (a GPU upload key)
        rows32: npt.NDArray[np.float32] = self._fast["basis_mean32"]
        return rows32

    def project_streamed_bytes(self, with_file: bool = False) -> int:
        """Bytes one :meth:`project` (or, ``with_file``, one :meth:`read_project`) must
        read and write: the table (or the file, read, and the table, written), the grid
        constants, and z − μ and the measured flags, written."""
        weights, offset, basis_t = self._grid_constants()
        table = 3 * merl.N_ENTRIES * 8
        written = table + merl.N_ENTRIES  # z − μ (float64) and the flags (bool)
        return (
            (2 if with_file else 1) * table
            + weights.nbytes
            + offset.nbytes
            + basis_t.nbytes
            + written
        )

    def _project_block(
        self,
        stored: npt.NDArray[np.float64],
        centred: npt.NDArray[np.float64],
        measured: npt.NDArray[np.bool_],
        s: int,
        e: int,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.intp] | None]:
        """One block of :meth:`project`, in cache: flags, z − μ, and its share of Qᵀ(z − μ).

        Returns the block's (3, k) right-hand side and the grid indices of the space's
        entries in it that the source did not measure (None if there are none).
        """
        weights, offset, basis_t32 = self._grid_constants()
        raw = stored[:, s:e]
        ok = measured[s:e]
        np.greater_equal(raw.min(axis=0), 0.0, out=ok)
        c = centred[:, s:e]
        np.maximum(raw, 0.0, out=c)
        c *= _SCALE_COLUMN
        c *= weights[s:e]
        c += EPSILON
        np.log(c, out=c)
        c -= offset[s:e]
        bad = None
        if not ok.all():
            holes = np.flatnonzero(~ok)
            c[:, holes] = 0.0  # out of the fit; filled below
            inside = holes[self.mask.reshape(-1)[s:e][holes]]
            bad = inside + s if inside.size else None
        c32 = _scratch(3, e - s)
        np.copyto(c32, c, casting="same_kind")
        part = np.zeros((3, basis_t32.shape[0]))
        # float32 sums over at most _F32_RUN entries each, added up in float64: the
        # rounding stays that of a default block whatever the block length.
        for j in range(s, e, _F32_RUN):
            k = min(j + _F32_RUN, e)
            part += np.matmul(c32[:, j - s : k - s], basis_t32[:, j:k].T)
        return part, bad

    def project(self, brdf: merl.MerlBRDF) -> Projection:
        """Coordinates of a table, its invalid entries excluded.

        One streaming pass over the whole grid, in threads over blocks that stay in
        cache: each block of the table's values is scaled, mapped (z − μ) and multiplied
        into the right-hand side of the damped least squares with the same block of
        the basis, so the table and the basis are each read once and z − μ is written
        once. z − μ is float64 (exact to rounding: the save path and the residual use
        it); each block's share of Qᵀ(z − μ) is a float32 product (half the bytes of
        the basis to read) over at most 16384 entries, summed in float64, so the
        coefficients α agree with a plain float64 solve to 1e-5 of the largest of their
        channel (about 1e-6 typical; L*a*b* within 1e-3), which the tests check; the
        sums run in a fixed block order, so a table always gives the same coordinates.
        Working on the grid, not on the space's entries, avoids a gather (the weights
        and the basis are 0 outside the mask). Entries the source did not measure are
        left out of the fit, then given the 5-component values.

        Raises
        ------
        InputError
            If the table has too few valid entries on the space's grid to project.
        """
        stored = np.ascontiguousarray(brdf.stored.reshape(3, merl.N_ENTRIES))
        centred = np.empty((3, merl.N_ENTRIES))
        measured = np.empty(merl.N_ENTRIES, dtype=bool)
        parts = for_blocks(
            lambda s, e: self._project_block(stored, centred, measured, s, e),
            merl.N_ENTRIES,
            _BLOCK,
        )
        return self._solve_projection(brdf, stored, centred, measured, parts)

    def read_project(self, path: str | Path) -> tuple[merl.MerlBRDF, Projection]:
        """:func:`merl.read` and :meth:`project` in one pass over the file.

        Each block of entries is read from the file straight into the table and
        projected while it is still in cache (see :func:`merl.read_blocks`), so the
        values go through memory once: the file is read, the table and z − μ written.
        The result is the same, bit for bit, as ``project(merl.read(path))``; files of
        360 φd bins, which are folded first, take that route.

        Raises
        ------
        MerlFormatError
            As :func:`merl.read` (nothing is returned for a bad file).
        InputError
            As :meth:`project`.
        """
        p = Path(path)
        fh, dims = merl.open_checked(p)
        with fh:
            if dims != merl.SHAPE:
                fh.close()
                brdf = merl.read(p)
                return brdf, self.project(brdf)
            stored = np.empty((3, merl.N_ENTRIES))
            centred = np.empty((3, merl.N_ENTRIES))
            measured = np.empty(merl.N_ENTRIES, dtype=bool)

            def visit(
                s: int, e: int
            ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.intp] | None]:
                # A NaN/Inf value (reported by read_blocks) must not warn on its way.
                with np.errstate(invalid="ignore", over="ignore"):
                    return self._project_block(stored, centred, measured, s, e)

            parts = merl.read_blocks(p, fh, stored, visit, block=_BLOCK)
        brdf = merl.MerlBRDF(stored=stored.reshape(3, *merl.SHAPE), path=p)
        done = [part for part in parts if part is not None]
        return brdf, self._solve_projection(brdf, stored, centred, measured, done)

    def _solve_projection(
        self,
        brdf: merl.MerlBRDF,
        stored: npt.NDArray[np.float64],
        centred: npt.NDArray[np.float64],
        measured: npt.NDArray[np.bool_],
        parts: list[tuple[npt.NDArray[np.float64], npt.NDArray[np.intp] | None]],
    ) -> Projection:
        """The damped least squares from the blocks' right-hand sides, and the fill of
        the space's entries that the source did not measure."""
        flat_mask = self.mask.reshape(-1)
        rhs = np.zeros((3, self.basis.shape[1]))
        bad_parts = []
        for part, bad in parts:
            rhs += part
            if bad is not None:
                bad_parts.append(bad)
        bad_all = np.concatenate(bad_parts) if bad_parts else np.zeros(0, dtype=np.intp)
        n_valid = self.n_entries - int(bad_all.size)
        if n_valid < _MIN_MEASURED:
            where = f"{brdf.path}: " if brdf.path else ""
            raise InputError(
                f"{where}too few measured entries to project: "
                f"expected >= {_MIN_MEASURED}, found {n_valid}"
            )
        gram = self._gram_full()
        if "entry_of_grid" not in self._fast:  # grid index → the space's entry
            self._fast["entry_of_grid"] = (np.cumsum(flat_mask) - 1).astype(np.intp)
        entry = self._fast["entry_of_grid"][bad_all]
        q_bad = self.basis[entry]
        if bad_all.size:
            gram = gram - q_bad.T @ q_bad
        damped = gram + TIKHONOV_ETA**2 * np.eye(gram.shape[0])
        alpha = np.asarray(np.linalg.solve(damped, rhs.T).T, dtype=np.float64)
        fill_rho = np.zeros((3, 0))
        if bad_all.size:
            fitted = alpha @ q_bad.T
            centred[:, bad_all] = fitted
            fill_rho = self.from_z(fitted + self.mean[entry], entry)
        return Projection(
            lab=self.alpha_to_lab(alpha),
            alpha=alpha,
            centred_grid=centred,
            measured_grid=measured,
            stored=stored,
            fill_index=bad_all,
            fill_rho=fill_rho,
            mask_flat=flat_mask,
            basis=self.basis,
        )

    # ------------------------------------------------------------ reconstruction
    @with_single_threaded_blas
    def reconstruct_entries(
        self,
        lab: npt.ArrayLike,
        source: Projection | None = None,
        residual_weight: float = 1.0,
        index: npt.NDArray[np.intp] | None = None,
    ) -> npt.NDArray[np.float64]:
        """Physical values on the space's entries from coordinates, float64, (3, n).

        Parameters
        ----------
        lab
            (L, a, b) per component, shape (5, 3).
        source
            The projection of the material being edited. With it, the result keeps
            ``residual_weight`` × the source's residual (1: all of it, 0: none), and is
            computed relative to the source, ρ = ρ_src·e^Δ + (ε/w)·(e^Δ − 1) with
            Δ = Q·(α − α_src) − (1 − weight)·r. This equals the plain formula
            (e^z·(m + ε) − ε)/w but gives the source back exactly when Δ = 0, where the
            plain one loses digits on entries with ρ·w ≪ ε.
        residual_weight
            In [0, 1].
        index
            Compute only these of the space's entries (result (3, len(index))).
        """
        alpha = self.lab_to_alpha(lab)
        basis = self.basis if index is None else self.basis[index]
        if source is None:
            mean = self.mean if index is None else self.mean[index]
            return self.from_z(alpha @ basis.T + mean, index)
        delta = (alpha - self.lab_to_alpha(source.lab)) @ basis.T
        residual = source.residual if index is None else source.residual[:, index]
        rho_src = source.rho if index is None else source.rho[:, index]
        weights = self.weights if index is None else self.weights[index]
        if residual_weight != 1.0:
            delta -= (1.0 - residual_weight) * residual
        rho = rho_src * np.exp(delta) + (EPSILON / weights) * np.expm1(delta)
        return np.maximum(rho, 0.0)

    def reconstruct(
        self,
        lab: npt.ArrayLike,
        source: Projection | None = None,
        residual_weight: float = 1.0,
        carry: merl.MerlBRDF | None = None,
    ) -> merl.MerlBRDF:
        """A full MERL table from (L, a, b) coordinates.

        Parameters
        ----------
        lab
            Shape (5, 3).
        source
            Projection of the edited material (see :meth:`reconstruct_entries`); its
            unmeasured entries stay unmeasured (−1).
        residual_weight
            Share of the source's residual kept, in [0, 1].
        carry
            Entries outside the space's mask are carried over from this table (else 0).
        """
        return self.table_from_entries(
            self.reconstruct_entries(lab, source, residual_weight), source, carry
        )

    def table_from_entries(
        self,
        rho: npt.NDArray[np.float64],
        source: Projection | None = None,
        carry: merl.MerlBRDF | None = None,
    ) -> merl.MerlBRDF:
        """The full MERL table of physical values ``rho`` (3, n) on the space's entries
        (:meth:`reconstruct_entries`'s); ``source`` and ``carry`` as for :meth:`reconstruct`.
        ``rho`` is not modified."""
        flat_mask = self.mask.reshape(-1)
        if carry is not None:
            stored = carry.stored.reshape(3, -1).copy()
        else:
            stored = np.zeros((3, merl.N_ENTRIES))
        values = rho / merl.SCALE[:, None]
        if source is not None:
            values[:, ~source.valid] = -1.0
        stored[:, flat_mask] = values
        return merl.MerlBRDF(stored=stored.reshape(3, *merl.SHAPE))

    def _albedo_sample(self) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.float64]]:
        # A fixed subsample of entries with their share of the measure ∫∫ … cosθi cosθo
        # dωi dωo; dωi dωo = 4 cosθd sinθh sinθd dθh dθd dφh dφd (Rusinkiewicz).
        if "albedo" not in self._fast:
            _, td, _ = merl.reference_grid()
            th_edges = (np.arange(merl.N_THETA_H + 1) / merl.N_THETA_H) ** 2 * (np.pi / 2)
            dth = np.diff(th_edges)[:, None, None]
            centre_h = 0.5 * (th_edges[:-1] + th_edges[1:])[:, None, None]
            centre_d = td + 0.5 * (np.pi / 2 / merl.N_THETA_D)
            measure = 4.0 * np.cos(centre_d) * np.sin(centre_h) * np.sin(centre_d) * dth
            measure = np.broadcast_to(measure, merl.SHAPE)[self.mask]
            index = np.arange(0, self.n_entries, ALBEDO_STRIDE)
            w = measure[index] * self.weights[index]
            # The quadrature of ∫∫ cosθi cosθo dωi dωo (= π²) is normalised to π², so
            # a Lambertian ρ = A/π gives albedo (1/π)·(A/π)·π² = A.
            w = np.pi * w / w.sum()
            self._fast["albedo"] = (index, w)
        return self._fast["albedo"]

    def albedo(
        self, lab: npt.ArrayLike, source: Projection | None = None, residual_weight: float = 1.0
    ) -> npt.NDArray[np.float64]:
        """The material's cosine-weighted mean reflectance per channel (linear RGB).

        ``A_c = (1/π) ∫∫ ρ_c cosθi cosθo dωi dωo``, which is the albedo A for a
        Lambertian ρ = A/π; estimated on a fixed subsample of the space's entries.

        Parameters
        ----------
        lab
            Coordinates, shape (..., 5, 3).
        source, residual_weight
            As for :meth:`reconstruct_entries`.

        Returns
        -------
        ndarray
            Shape (..., 3), linear RGB in the MERL colour space (≈ linear sRGB).
        """
        index, w = self._albedo_sample()
        return self.reconstruct_entries(lab, source, residual_weight, index) @ w

    def fast_reconstructor(
        self, source: Projection | None = None, table: merl.MerlBRDF | None = None
    ) -> FastReconstructor:
        """A float32 reconstructor for interactive display (see :class:`FastReconstructor`).

        ``table`` is accepted for compatibility and not needed: the projection refers
        to its source's values, which fill the grid outside the space's mask.
        """
        return FastReconstructor(self, source, table)

    # ------------------------------------------------------------------ report
    def report_dict(self) -> dict[str, Any]:
        """The figures of the build (see ``brdfedit space report``)."""
        out: dict[str, Any] = {
            "valid_entries": self.n_entries,
            "n_components": int(self.basis.shape[1]),
            "explained_variance": [float(v) for v in self.explained_variance],
        }
        out.update(self.report)
        return out

    # ------------------------------------------------------------ persistence
    def save(self, path: Path) -> None:
        """Save to an ``.npz`` file atomically."""
        arrays = {
            "mask": np.packbits(self.mask.reshape(-1)),
            "weights": self.weights,
            "median": self.median,
            "mean": self.mean,
            "basis": self.basis,
            "singular_values": self.singular_values,
            "align_matrix": self.align_matrix,
            "align_offset": self.align_offset,
            "training_alpha": self.training_alpha,
            "meta": np.frombuffer(
                json.dumps(
                    {"names": self.training_names, "report": self.report, "key": self.key}
                ).encode(),
                dtype=np.uint8,
            ),
        }

        def writer(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                np.savez(fh, **arrays)  # type: ignore[arg-type]

        fileio.write_file(path, writer, overwrite=True)

    @classmethod
    def load(cls, path: Path) -> Space:
        """Load a space saved by :meth:`save`.

        Raises
        ------
        ValueError
            The file loads but is not a space: an array of the wrong shape or dtype,
            a NaN/Inf value, a zero weight, or malformed metadata (the cache is then
            rebuilt, never used: a tampered basis made every value NaN).
        """
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(bytes(_array(data, "meta", np.uint8, 1)).decode())
            packed = _array(data, "mask", np.uint8, 1)
            if packed.shape != ((merl.N_ENTRIES + 7) // 8,):
                raise ValueError(f"mask has shape {packed.shape}")
            mask = np.unpackbits(packed)[: merl.N_ENTRIES].astype(bool).reshape(merl.SHAPE)
            n = int(mask.sum())
            arrays = {name: _array(data, name, np.floating, ndim) for name, ndim in _SAVED_FLOATS}
        basis = arrays["basis"]
        k = basis.shape[1]
        n_names = arrays["training_alpha"].shape[0]
        expected = {
            "weights": (n,),
            "median": (n,),
            "mean": (n,),
            "basis": (n, k),
            "align_matrix": (k, k),
            "align_offset": (k,),
            "training_alpha": (n_names, 3, k),
        }
        for name, shape in expected.items():
            if arrays[name].shape != shape:
                raise ValueError(f"{name} has shape {arrays[name].shape}, expected {shape}")
        if k < 1 or arrays["singular_values"].shape[0] < k:
            raise ValueError(f"{k} components for {arrays['singular_values'].shape[0]} values")
        if not np.all(arrays["weights"] > 0):
            raise ValueError("weights must be > 0")
        if abs(np.linalg.det(arrays["align_matrix"])) == 0.0:
            raise ValueError("align_matrix is singular")
        names, report, key = meta["names"], meta["report"], meta["key"]
        if not (isinstance(names, list) and all(isinstance(x, str) for x in names)):
            raise ValueError("meta names must be a list of strings")
        if len(names) != n_names or not isinstance(report, dict) or not isinstance(key, str):
            raise ValueError("meta does not match the arrays")
        return cls(
            mask=mask,
            weights=arrays["weights"],
            median=arrays["median"],
            mean=arrays["mean"],
            basis=basis,
            singular_values=arrays["singular_values"],
            align_matrix=arrays["align_matrix"],
            align_offset=arrays["align_offset"],
            training_names=list(names),
            training_alpha=arrays["training_alpha"],
            report=dict(report),
            key=key,
        )


#: The float arrays of a saved space and their number of dimensions.
_SAVED_FLOATS: tuple[tuple[str, int], ...] = (
    ("weights", 1),
    ("median", 1),
    ("mean", 1),
    ("basis", 2),
    ("singular_values", 1),
    ("align_matrix", 2),
    ("align_offset", 1),
    ("training_alpha", 3),
)


def _array(data: Any, name: str, kind: Any, ndim: int) -> npt.NDArray[Any]:
    """``data[name]`` checked: dtype of ``kind``, ``ndim`` dimensions, finite values
    (floats, returned as float64). ValueError (or KeyError) otherwise."""
    value = np.asarray(data[name])
    if not np.issubdtype(value.dtype, kind) or value.ndim != ndim:
        raise ValueError(f"{name} is {value.dtype} of {value.ndim} dimensions")
    if kind is np.floating:
        value = value.astype(np.float64, copy=False)
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} holds NaN or Inf")
    return value


class FastReconstructor:
    """Float32 reconstruction of full tables for display.

    Without a source: ρ = e^(Q·α + μ)·A − B, with A = (m + ε)/w and B = ε/w. With a
    source projection: ρ = ρ_src + (e^Δ − 1)·(ρ_src + B), Δ = Q·(α − α_src) −
    (1 − weight)·r, the relative form of :meth:`Space.reconstruct_entries`.

    Accuracy: float32 throughout; against the float64 :meth:`Space.reconstruct` the
    error stays below 4e-6 × (ρ + ε/w) on every entry of the space (the scale of the
    log-domain mapping; where ρ ≫ ε/w that is 4e-6 relative, and about 1e-7 typical),
    which the tests check; enough for display. An unedited source comes back exactly
    (Δ = 0). Saves use :meth:`Space.reconstruct` in float64.

    The kernel streams its inputs once: the arrays are laid out on the whole MERL grid
    (zeros outside the space's mask, where the relative form then leaves ρ_src and the
    plain one gives 0), so the result is written straight into the table with no
    scatter; the work is split into cache-sized blocks shared by two threads (numpy
    releases the GIL in its loops), and within a block one matrix product gives the
    exponent: the rows of the basis carry μ (plain) or the residual r (relative) as
    extra rows, with coefficient 1 or −(1 − weight), so no separate pass adds them.
    """

    def __init__(
        self,
        space: Space,
        source: Projection | None = None,
        table: merl.MerlBRDF | None = None,
    ) -> None:
        self.space = space
        self.source = source
        flat_mask = space.mask.reshape(-1)
        k = space.basis.shape[1]

        def full(values: npt.ArrayLike, rows: int, fill: float = 0.0) -> npt.NDArray[np.float32]:
            out = np.full((rows, merl.N_ENTRIES), fill, dtype=np.float32)
            out[:, flat_mask] = values
            return out

        # The basis on the whole grid, with μ as an extra row, is the same for every
        # material: made once per space.
        basis_mean = space._basis_mean32()
        #: Q on the grid, (k, 1458000), float32, shared by the space's reconstructors.
        self.basis_t: npt.NDArray[np.float32] = space._fast["basis_t32"]
        scale_b = EPSILON / space.weights
        if source is None:
            #: The rows that the coefficients multiply: Q and μ, (k + 1, 1458000).
            self.rows: npt.NDArray[np.float32] = basis_mean
            self.mean = basis_mean[k]
            self.scale_a = full(((space.median + EPSILON) / space.weights)[None], 1)[0]
            self.scale_b = full(scale_b[None], 1)[0]
        else:
            self.alpha_src = space.lab_to_alpha(source.lab)
            # A copy of Q and the source's residual r per channel, (k + 3, 1458000).
            self.rows = np.empty((k + 3, merl.N_ENTRIES), dtype=np.float32)
            self.residual = self.rows[k:]
            # Outside the mask the display shows the source's own values (≥ 0).
            self.rho_src = np.empty((3, merl.N_ENTRIES), dtype=np.float32)
            self.scale_c = np.empty((3, merl.N_ENTRIES), dtype=np.float32)
            offset_b = full(scale_b[None], 1)[0]
            rho = source.rho_grid

            def prepare(s: int, e: int) -> None:
                self.rows[:k, s:e] = basis_mean[:k, s:e]
                self.rho_src[:, s:e] = rho[:, s:e]
                np.add(rho[:, s:e], offset_b[s:e], out=self.scale_c[:, s:e], casting="same_kind")
                fitted = source.alpha @ basis_mean[:k, s:e]
                np.subtract(
                    source.centred_grid[:, s:e],
                    fitted,
                    out=self.residual[:, s:e],
                    casting="same_kind",
                )

            for_blocks(prepare, merl.N_ENTRIES, _BLOCK)

    def _fill(
        self,
        out: npt.NDArray[np.float32],
        coef: npt.NDArray[np.float32],
        s: int,
        e: int,
    ) -> None:
        """One block of entries, fused: every input is read once, the result written once.

        ``coef`` multiplies the used rows of :attr:`rows`; ``out`` is (3, N) planar or a
        (3, N) view of an (N, 4) interleaved array.
        """
        tmp = _scratch(3, e - s)
        np.matmul(coef, self.rows[: coef.shape[1], s:e], out=tmp)
        with np.errstate(over="ignore"):  # an overflowed e^Δ is clipped below
            if self.source is None:
                np.exp(tmp, out=tmp)
                tmp *= self.scale_a[s:e]
                tmp -= self.scale_b[s:e]
            else:
                np.expm1(tmp, out=tmp)
                tmp *= self.scale_c[:, s:e]
                tmp += self.rho_src[:, s:e]
        # ≥ 0, and finite even where e^Δ overflowed (a texture must hold no inf).
        np.clip(tmp, 0.0, _DISPLAY_MAX, out=out[:, s:e])

    def streamed_bytes(self, residual_weight: float = 1.0, rgba: bool = False) -> int:
        """Bytes one :meth:`table` call must read and write (its memory-traffic floor)."""
        k = self.space.basis.shape[1]
        per_row = merl.N_ENTRIES * 4
        if self.source is None:
            arrays = [self.scale_a, self.scale_b]
            rows = k + 1
        else:
            arrays = [self.scale_c, self.rho_src]
            rows = k + (3 if residual_weight != 1.0 else 0)
        written = merl.N_ENTRIES * (4 if rgba else 3) * 4
        return rows * per_row + int(sum(a.nbytes for a in arrays)) + written

    def _coefficients(self, lab: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """The (3, k) coefficients of :attr:`basis_t`: α, or α − α_src with a source."""
        alpha = self.space.lab_to_alpha(lab)
        if self.source is not None:
            alpha = alpha - self.alpha_src
        return np.ascontiguousarray(alpha, dtype=np.float32)

    def _row_coefficients(self, lab: npt.ArrayLike, weight: float) -> npt.NDArray[np.float32]:
        """The (3, r) coefficients of the first r rows of :attr:`rows`: α and 1 for μ
        (plain), α − α_src (whole residual), or that and −(1 − weight) for r."""
        alpha = self._coefficients(lab)
        k = alpha.shape[1]
        if self.source is None:
            return np.hstack([alpha, np.ones((3, 1), dtype=np.float32)])
        if weight == 1.0:
            return alpha
        coef = np.zeros((3, k + 3), dtype=np.float32)
        coef[:, :k] = alpha
        coef[np.arange(3), k + np.arange(3)] = np.float32(-(1.0 - weight))
        return coef

    def table(
        self,
        lab: npt.ArrayLike,
        residual_weight: float = 1.0,
        out: npt.NDArray[np.float32] | None = None,
    ) -> npt.NDArray[np.float32]:
        """A full (3, 90, 90, 180) float32 physical table (every entry is written)."""
        if out is None:
            out = np.empty((3, *merl.SHAPE), dtype=np.float32)
        if out.shape != (3, *merl.SHAPE) or out.dtype != np.float32 or not out.flags.c_contiguous:
            raise InputError(f"output must be a C-contiguous float32 {(3, *merl.SHAPE)} array")
        self._run(out.reshape(3, -1), lab, residual_weight)
        return out

    def table_rgba(
        self,
        lab: npt.ArrayLike,
        residual_weight: float = 1.0,
        out: npt.NDArray[np.float32] | None = None,
    ) -> npt.NDArray[np.float32]:
        """The same table as texture data: (90, 90, 180, 4) float32, RGB + 1, C order.

        Every entry is finite and ≥ 0, so it can be uploaded as it is (see
        :func:`brdfedit.render.texture.prepare_table`, which this skips).
        """
        shape = (*merl.SHAPE, 4)
        if out is None:
            out = np.empty(shape, dtype=np.float32)
            out[..., 3] = 1.0
        if out.shape != shape or out.dtype != np.float32 or not out.flags.c_contiguous:
            raise InputError(f"output must be a C-contiguous float32 {shape} array")
        flat = out.reshape(-1, 4)
        self._run(flat[:, :3].T, lab, residual_weight)
        return out

    def _run(self, flat: npt.NDArray[np.float32], lab: npt.ArrayLike, weight: float) -> None:
        coef = self._row_coefficients(lab, weight)
        for_blocks(lambda s, e: self._fill(flat, coef, s, e), merl.N_ENTRIES, _BLOCK)


# ------------------------------------------------------------------------ build


def _hash_files(paths: list[Path], digest: Any) -> None:
    for path in paths:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())


def space_cache_key() -> str:
    """Hash of the build inputs (datasets files) and of the code that builds the space."""
    digest = hashlib.sha256(_BUILD_VERSION.encode())
    nbrdf_dir = config.merl_nbrdf_dir()
    _hash_files(sorted(nbrdf_dir.glob("*.h5")), digest)
    _hash_files(sorted((config.serrano_dir() / "projections_Lab").glob("* _5PCs.mat")), digest)
    # The code that shapes the cached arrays: the build functions and the modules
    # they read tables with (not the rest of this module, so editing, say, the
    # reconstruction does not force a rebuild).
    for obj in (
        build_space,
        _fit_alignment,
        _alignment_figures,
        rgb_to_lab,
        _f,
        _f_inv,
        _y_from_l,
        _l_from_y,
        published_merl_coordinates,
        hull_module._projection_files,
        nbrdf,
        merl,
    ):
        digest.update(inspect.getsource(obj).encode())
    return digest.hexdigest()[:16]


def _fit_alignment(
    ours_y: npt.NDArray[np.float64], published_y: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Least-squares affine map Y_pub ≈ Y_ours·M + t."""
    design = np.hstack([ours_y, np.ones((ours_y.shape[0], 1))])
    coef, *_ = np.linalg.lstsq(design, published_y, rcond=None)
    coef64: npt.NDArray[np.float64] = np.asarray(coef, dtype=np.float64)
    return coef64[:-1], coef64[-1]


def _alignment_figures(
    ours_y: npt.NDArray[np.float64],
    published_l: npt.NDArray[np.float64],
) -> dict[str, Any]:
    published_y = _y_from_l(published_l)
    matrix, offset = _fit_alignment(ours_y, published_y)
    fitted = ours_y @ matrix + offset
    ss_res = ((fitted - published_y) ** 2).sum(axis=0)
    ss_tot = ((published_y - published_y.mean(axis=0)) ** 2).sum(axis=0)
    r2 = 1.0 - ss_res / ss_tot
    loo_pred = np.empty_like(published_l)
    for i in range(ours_y.shape[0]):
        keep = np.arange(ours_y.shape[0]) != i
        m_i, t_i = _fit_alignment(ours_y[keep], published_y[keep])
        loo_pred[i] = _l_from_y(ours_y[i] @ m_i + t_i)
    loo_rmse = np.sqrt(((loo_pred - published_l) ** 2).mean(axis=0))
    corr = [
        float(np.corrcoef(ours_y[:, i], published_y[:, i])[0, 1]) for i in range(ours_y.shape[1])
    ]
    return {
        "matrix": matrix,
        "offset": offset,
        "alignment_r2": [float(v) for v in r2],
        "loo_L_rmse": [float(v) for v in loo_rmse],
        "correlation_with_published": corr,
        "published_L_std": [float(v) for v in published_l.std(axis=0)],
    }


@with_single_threaded_blas
def build_space(progress: ProgressFn | None = None, n_components: int = N_COMPONENTS) -> Space:
    """Build the space from the neural BRDFs.

    Parameters
    ----------
    progress
        Called with a stage name and a fraction in [0, 1].
    n_components
        Principal components kept (≥ :data:`N_COMPONENTS`; the first
        :data:`N_COMPONENTS` are aligned with the published coordinates).
    """
    report_progress = progress or (lambda stage, fraction: None)
    start = time.perf_counter()
    mask = merl.geometric_mask()
    weights = merl.cosine_weights()[mask]
    names = nbrdf.list_materials()
    # Read every input file first: a damaged one fails at once, naming itself.
    for name in names:
        nbrdf.load(name)
    pub_names, pub_l = published_merl_coordinates()
    n = int(weights.shape[0])
    # Observations ρ·w, float32 to halve the 1.3 GB working set.
    obs = np.empty((3 * len(names), n), dtype=np.float32)
    w32 = weights.astype(np.float32)
    inputs = nbrdf.grid_inputs()[mask]
    done = 0

    def tabulate(i: int) -> None:
        rho = nbrdf.load(names[i]).evaluate(inputs).T
        np.maximum(rho, 0.0, out=rho)
        np.multiply(rho, w32, out=obs[3 * i : 3 * i + 3])

    # numpy releases the GIL in its loops, so two threads use both cores.
    with ThreadPoolExecutor(max_workers=N_THREADS) as pool:
        for _ in pool.map(tabulate, range(len(names))):
            done += 1
            report_progress("tabulating the 100 materials", done / len(names))
    t_tab = time.perf_counter() - start

    chunk = 1 << 15
    starts = list(range(0, n, chunk))
    median = np.empty(n)
    half = obs.shape[0] // 2

    def median_block(s: int) -> None:
        # Partition a transposed, contiguous block: faster than np.median(axis=0).
        block = np.ascontiguousarray(obs[:, s : s + chunk].T)
        part = np.partition(block, (half - 1, half), axis=1)
        median[s : s + chunk] = 0.5 * (
            part[:, half - 1].astype(np.float64) + part[:, half].astype(np.float64)
        )

    with ThreadPoolExecutor(max_workers=N_THREADS) as pool:
        for k, _ in enumerate(pool.map(median_block, starts)):
            report_progress("median reference", (k + 1) / len(starts))

    # One pass: z = ln((ρw + ε)/(m + ε)), its mean, the centred values (kept in obs,
    # float32) and their Gram matrix (float64).
    mean = np.empty(n)

    def gram_block(s: int) -> npt.NDArray[np.float64]:
        block = obs[:, s : s + chunk].astype(np.float64)
        block += EPSILON
        block /= median[s : s + chunk] + EPSILON
        np.log(block, out=block)
        mu = block.mean(axis=0)
        mean[s : s + chunk] = mu
        block -= mu
        obs[:, s : s + chunk] = block
        return block @ block.T

    gram = np.zeros((obs.shape[0], obs.shape[0]))
    with ThreadPoolExecutor(max_workers=N_THREADS) as pool:
        for k, part_gram in enumerate(pool.map(gram_block, starts)):
            gram += part_gram
            report_progress("principal components", 0.7 * (k + 1) / len(starts))
    evals, evecs = np.linalg.eigh(gram)
    order = np.argsort(evals)[::-1]
    evals, evecs = np.clip(evals[order], 0.0, None), evecs[:, order]
    u = evecs[:, :n_components]
    # Fix each component's sign so that the build is deterministic.
    u *= np.sign(u.sum(axis=0) + 1e-300)
    basis = np.empty((n, n_components))
    for k, s in enumerate(starts):
        basis[s : s + chunk] = obs[:, s : s + chunk].T.astype(np.float64) @ u
        report_progress("principal components", 0.7 + 0.3 * (k + 1) / len(starts))
    t_pca = time.perf_counter() - start - t_tab
    training_alpha = u.reshape(len(names), 3, n_components)

    # Alignment with the published coordinates (read above) on the materials both have.
    index = {name: i for i, name in enumerate(names)}
    missing = [name for name in pub_names if name not in index]
    if missing:
        raise DatasetError(f"published materials without a neural BRDF: {', '.join(missing)}")
    ours_alpha = training_alpha[[index[name] for name in pub_names]]
    ours_y = ours_alpha[:, :, :N_COMPONENTS].transpose(0, 2, 1) @ RGB_TO_XYZ[1]
    figures = _alignment_figures(ours_y, pub_l)
    matrix = np.eye(n_components)
    offset = np.zeros(n_components)
    matrix[:N_COMPONENTS, :N_COMPONENTS] = figures.pop("matrix")
    offset[:N_COMPONENTS] = figures.pop("offset")
    space = Space(
        mask=mask,
        weights=weights,
        median=median,
        mean=mean,
        basis=basis,
        singular_values=np.sqrt(evals),
        align_matrix=matrix,
        align_offset=offset,
        training_names=names,
        training_alpha=training_alpha,
    )
    space.report.update(figures)
    space.report["tabulate_seconds"] = round(t_tab, 3)
    space.report["pca_seconds"] = round(t_pca, 3)
    space.report["build_seconds"] = round(time.perf_counter() - start, 3)
    report_progress("done", 1.0)
    return space


_LOADED: dict[str, Space] = {}
log = logging.getLogger(__name__)


def load_space(
    progress: ProgressFn | None = None, rebuild: bool = False, cache: bool = True
) -> Space:
    """The space: from memory, from the cache, or built (and cached) if neither has it.

    Parameters
    ----------
    progress
        Build progress callback (stage, fraction).
    rebuild
        Build even if a cached copy exists.
    cache
        Write the built space to the cache directory.
    """
    key = space_cache_key()
    if not rebuild and key in _LOADED:
        return _LOADED[key]
    path = config.cache_dir() / f"space-{key}.npz"
    space = None if rebuild else _load_cached_file(path)
    if space is None:
        # One build at a time per cache folder: a second process waits, then loads.
        with _build_lock(path.parent):
            space = None if rebuild else _load_cached_file(path)
            if space is None:
                space = build_space(progress)
                space.key = key
                if cache:
                    space.save(path)
                    for old in path.parent.glob("space-*.npz"):
                        if old != path:
                            old.unlink(missing_ok=True)  # spaces of other inputs or code
    _LOADED[key] = space
    return space


def _load_cached_file(path: Path) -> Space | None:
    if not path.is_file():
        return None
    try:
        return Space.load(path)
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        log.info("damaged space cache %s is rebuilt (%s)", path, exc)
        return None


@contextlib.contextmanager
def _build_lock(folder: Path) -> Iterator[None]:
    lock_path = folder / "space.lock"
    with open(lock_path, "a+b") as fh:
        try:
            import fcntl
        except ImportError:  # Windows: no advisory lock; builds may overlap
            yield
            return
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
