"""MERL BRDF binaries: reading, writing and the index math.

A MERL file holds three little-endian int32 (90, 90, 180) — the resolutions of
θh, θd and φd — followed by 3 × 90·90·180 little-endian float64: all red, then green,
then blue. Within a channel the index is ``iθh·90·180 + iθd·180 + iφd``. Stored values
are scaled; the physical BRDF (sr⁻¹) is ``stored × SCALE``. Negative stored values
mark unmeasured entries and are never reflectance.

Index ↔ angle (Matusik et al. 2003): ``iθh = floor(sqrt(θh/(π/2))·90)``,
``iθd = floor(θd/(π/2)·90)``, ``iφd = floor(φd/π·180)`` with φd folded into [0, π)
by reciprocity. Bin reference angles: θh = (i/90)²·π/2, θd = i·π/180, φd = i·π/180.
"""

from __future__ import annotations

import io
import math
import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from . import fileio
from ._blas import BLOCK_ENTRIES, for_blocks
from .errors import InputError, MerlFormatError

__all__ = [
    "HEADER_BYTES",
    "MAX_VALUE",
    "N_ENTRIES",
    "N_PHI_D",
    "N_THETA_D",
    "N_THETA_H",
    "SCALE",
    "SHAPE",
    "MerlBRDF",
    "angles_to_index",
    "bin_reference_angles",
    "cosine_weights",
    "directions_to_half_diff",
    "geometric_mask",
    "half_diff_to_directions",
    "lookup",
    "open_checked",
    "read",
    "read_blocks",
    "reference_grid",
    "write",
    "writer",
]

N_THETA_H = 90
N_THETA_D = 90
N_PHI_D = 180
SHAPE: tuple[int, int, int] = (N_THETA_H, N_THETA_D, N_PHI_D)
N_ENTRIES = N_THETA_H * N_THETA_D * N_PHI_D
HEADER_BYTES = 12
#: physical = stored × SCALE, per channel R, G, B.
SCALE: npt.NDArray[np.float64] = np.array([1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0])

_HEADER_DTYPE = np.dtype("<i4")
_DATA_DTYPE = np.dtype("<f8")
_T = TypeVar("_T")
# Largest file we accept before reading it: the 360-bin variant.
_SIZE_360 = HEADER_BYTES + 3 * N_THETA_H * N_THETA_D * 2 * N_PHI_D * 8


@dataclass(frozen=True, eq=False)
class MerlBRDF:
    """A tabulated isotropic BRDF on the MERL grid.

    Parameters
    ----------
    stored
        Array of shape (3, 90, 90, 180), float64: the values as stored in a MERL file
        (physical / SCALE); negative entries are unmeasured.
    path
        The file it was read from, if any.
    """

    stored: npt.NDArray[np.float64]
    path: Path | None = None

    def __post_init__(self) -> None:
        if self.stored.shape != (3, *SHAPE):
            raise InputError(f"MERL table must have shape {(3, *SHAPE)}, found {self.stored.shape}")

    @property
    def rgb(self) -> npt.NDArray[np.float64]:
        """Physical BRDF values (sr⁻¹), shape (3, 90, 90, 180); invalid entries negative."""
        return self.stored * SCALE[:, None, None, None]

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Entries measured in all three channels, shape (90, 90, 180)."""
        return np.all(self.stored >= 0.0, axis=0)

    @property
    def n_valid(self) -> int:
        """Number of valid entries (of 1,458,000)."""
        return int(np.count_nonzero(self.valid))

    @classmethod
    def from_rgb(
        cls,
        rgb: npt.ArrayLike,
        valid: npt.ArrayLike | None = None,
        path: Path | None = None,
    ) -> MerlBRDF:
        """Make a table from physical values.

        Parameters
        ----------
        rgb
            Physical BRDF values, shape (3, 90, 90, 180), finite, ≥ 0 where valid.
        valid
            Optional mask of shape (90, 90, 180); entries where it is False are stored
            as −1 (unmeasured).
        """
        values = np.asarray(rgb, dtype=np.float64)
        if values.shape != (3, *SHAPE):
            raise InputError(f"MERL table must have shape {(3, *SHAPE)}, found {values.shape}")
        stored = values / SCALE[:, None, None, None]
        if valid is not None:
            mask = np.asarray(valid, dtype=bool)
            if mask.shape != SHAPE:
                raise InputError(f"valid mask must have shape {SHAPE}, found {mask.shape}")
            stored = np.where(mask[None], stored, -1.0)
        return cls(stored=stored, path=path)


def _fold_phi360(stored360: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Fold a (3, 90, 90, 360) table to 180 φd bins by reciprocity (φd ≡ φd − π)."""
    first, second = stored360[..., :N_PHI_D], stored360[..., N_PHI_D:]
    both = (first >= 0) & (second >= 0)
    # 0.5·a + 0.5·b cannot overflow; equal halves are kept bit for bit.
    mean = np.where(first == second, first, 0.5 * first + 0.5 * second)
    folded = np.where(both, mean, np.where(first >= 0, first, second))
    return np.ascontiguousarray(folded)


def open_checked(p: Path) -> tuple[io.BufferedReader, tuple[int, int, int]]:
    """Open a MERL binary and check its header and size before any allocation.

    Returns
    -------
    fh, dims
        The open file (the caller closes it) and its dimensions, (90, 90, 180) or
        (90, 90, 360).

    Raises
    ------
    MerlFormatError
        If the file is missing, not a file, unreadable, or its header or size is wrong.
    """
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise MerlFormatError(p, "file", "an existing MERL .binary file", "no such file") from None
    except OSError as exc:
        raise MerlFormatError(p, "file", "a readable file", exc.strerror or str(exc)) from None
    if p.is_dir():
        raise MerlFormatError(p, "file", "a MERL .binary file", "a directory")
    if size < HEADER_BYTES:
        raise MerlFormatError(p, "file size", f">= {HEADER_BYTES} bytes (header)", f"{size} bytes")
    try:
        fh = p.open("rb")
    except OSError as exc:
        raise MerlFormatError(p, "file", "a readable file", exc.strerror or str(exc)) from None
    try:
        header = np.frombuffer(fh.read(HEADER_BYTES), dtype=_HEADER_DTYPE)
        dims = (int(header[0]), int(header[1]), int(header[2]))
        if dims not in ((N_THETA_H, N_THETA_D, N_PHI_D), (N_THETA_H, N_THETA_D, 2 * N_PHI_D)):
            raise MerlFormatError(p, "header dimensions", "(90, 90, 180) or (90, 90, 360)", dims)
        expected = HEADER_BYTES + 8 * 3 * dims[0] * dims[1] * dims[2]
        if size != expected:
            raise MerlFormatError(
                p, "file size", f"{expected} bytes for dimensions {dims}", f"{size} bytes"
            )
    except OSError as exc:
        fh.close()
        raise MerlFormatError(p, "file", "a readable file", exc.strerror or str(exc)) from None
    except BaseException:
        fh.close()
        raise
    return fh, dims


def read_blocks(
    p: Path,
    fh: io.BufferedReader,
    out: npt.NDArray[np.float64],
    visit: Callable[[int, int], _T] | None = None,
    block: int = BLOCK_ENTRIES,
) -> list[_T | None]:
    """Read a checked file's values into ``out`` block by block, over threads.

    Each block of entries is read straight into ``out`` (its three channels, with
    positioned reads that need no shared file offset), put into native byte order in
    place, checked for NaN/Inf while it is in cache, and handed to ``visit`` before the
    next block is read, so that a kernel can consume the values while they are still
    in cache. Where positioned reads are missing (Windows), the file is read whole
    first and ``visit`` runs on the blocks afterwards.

    Parameters
    ----------
    p, fh
        The file and its open handle, as returned by :func:`open_checked`.
    out
        Shape (3, m), float64, C-contiguous: m entries per channel.
    visit
        Called with each block's first and one-past-last entry; its results are
        returned in block order (None when ``visit`` is None).
    block
        Entries per block, ≥ 1.

    Raises
    ------
    MerlFormatError
        If reading fails, the file shrank meanwhile, or it holds NaN/Inf values
        (``visit`` may have run on some blocks by then).
    """
    m = out.shape[1]
    fd = fh.fileno()
    positioned = hasattr(os, "preadv")
    nonfinite = []
    swap = sys.byteorder != "little"

    def read_block(s: int, e: int) -> _T | None:
        values = out[:, s:e]
        if positioned:
            for c in range(3):
                view = memoryview(values[c]).cast("B")
                start = HEADER_BYTES + 8 * (c * m + s)
                got = 0
                while got < len(view):  # a read may return less (e.g. after a signal)
                    n = os.preadv(fd, [view[got:]], start + got)
                    if n == 0:
                        raise MerlFormatError(
                            p, "file size", "a file that does not change while read", "it shrank"
                        )
                    got += n
            if swap:
                values.byteswap(inplace=True)
        # Σx² of finite values is finite unless it overflows (|x| > 1e154): only then,
        # or when a value is NaN/Inf, is the block checked value by value. A BLAS dot
        # product reads the block once, several times faster than np.isfinite.
        with np.errstate(over="ignore", invalid="ignore"):
            total = sum(float(np.dot(row, row)) for row in values)
        if not math.isfinite(total) and not np.isfinite(values).all():
            nonfinite.append(s)
        return None if visit is None else visit(s, e)

    try:
        if not positioned:
            fh.seek(HEADER_BYTES)
            got = fh.readinto(memoryview(out).cast("B"))  # type: ignore[arg-type]
            if got != out.nbytes:
                raise MerlFormatError(
                    p, "file size", "a file that does not change while read", "it shrank"
                )
            if swap:
                out.byteswap(inplace=True)
        results = for_blocks(read_block, m, block)
    except OSError as exc:
        raise MerlFormatError(p, "file", "a readable file", exc.strerror or str(exc)) from None
    if nonfinite:
        bad = int(np.count_nonzero(~np.isfinite(out)))
        raise MerlFormatError(p, "values", "finite numbers", f"{bad} NaN/Inf entries")
    return results


def read(path: str | os.PathLike[str]) -> MerlBRDF:
    """Read a MERL binary.

    The header and the file size are checked before any allocation; 90×90×360 files
    are folded to 180 φd bins. The values are read block by block over two threads
    straight into the table (see :func:`read_blocks`).

    Parameters
    ----------
    path
        File to read.

    Returns
    -------
    MerlBRDF
        The table as stored (use :attr:`MerlBRDF.rgb` for physical values).

    Raises
    ------
    MerlFormatError
        If the file is missing, empty, truncated, oversized, has other dimensions,
        or holds NaN/Inf values or values beyond :data:`MAX_VALUE`.
    """
    p = Path(path)
    fh, dims = open_checked(p)
    with fh:
        stored = np.empty((3, dims[0] * dims[1] * dims[2]))
        read_blocks(p, fh, stored)
    _check_magnitude(p, stored)
    table = stored.reshape(3, *dims)
    if dims[2] == 2 * N_PHI_D:
        table = _fold_phi360(table)
    return MerlBRDF(stored=table, path=p)


#: Largest magnitude of a physical value (sr⁻¹) a file may hold: far beyond any
#: measured BRDF (MERL's sharpest peaks are some 1e4), and what the renderer takes.
#: A file of DBL_MAX everywhere read as L −46,449 with attributes near ±28,411.
MAX_VALUE = 1e12


def _check_magnitude(p: Path, stored: npt.NDArray[np.float64]) -> None:
    """Refuse values beyond :data:`MAX_VALUE` sr⁻¹ (as physical values), naming ``p``."""
    peak = max(float(np.max(np.abs(stored[c]), initial=0.0)) * SCALE[c] for c in range(3))
    if peak > MAX_VALUE:
        raise MerlFormatError(
            p, "values", f"physical values within ±{MAX_VALUE:g} sr^-1", f"{peak:.3g}"
        )


def write(
    path: str | os.PathLike[str],
    brdf: MerlBRDF,
    *,
    overwrite: bool = True,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
) -> Path:
    """Write a MERL binary atomically.

    Through :func:`brdfedit.fileio.write_file`: a temporary file in the same folder is
    renamed over ``path``; a failure leaves any existing file untouched.

    Parameters
    ----------
    path
        Destination.
    brdf
        Table to write (its ``stored`` values are written bit for bit).
    overwrite
        If False and ``path`` exists, raise :class:`InputError`.
    inputs
        Files the caller read; ``path`` may not be one of them.

    Returns
    -------
    Path
        The file written (a symlink's target when ``path`` is a symlink).

    Raises
    ------
    InputError
        If the table holds NaN/Inf, or ``path`` exists and ``overwrite`` is False,
        or the folder cannot be written.
    """
    p = Path(path)
    return fileio.write_file(p, writer(p, brdf), overwrite, inputs=inputs)


def writer(path: str | os.PathLike[str], brdf: MerlBRDF) -> Callable[[Path], None]:
    """The checked table as a :mod:`brdfedit.fileio` writer callback for ``path``.

    For writing a MERL file as one of a set (:func:`brdfedit.fileio.write_files`);
    :func:`write` is the single-file case.

    Raises
    ------
    InputError
        If the table has the wrong shape or holds NaN/Inf (the message names ``path``).
    """
    p = Path(path)
    stored = np.asarray(brdf.stored)
    if stored.shape != (3, *SHAPE):
        raise InputError(f"{p}: cannot write table of shape {stored.shape}, expected {(3, *SHAPE)}")
    if not np.all(np.isfinite(stored)):
        raise InputError(f"{p}: refusing to write a table with NaN or Inf values")
    header = np.array(SHAPE, dtype=_HEADER_DTYPE)
    data = np.ascontiguousarray(stored, dtype=_DATA_DTYPE)

    def write_to(tmp: Path) -> None:
        with tmp.open("wb") as fh:
            fh.write(header.tobytes())
            fh.write(memoryview(data).cast("B"))  # type: ignore[arg-type]

    return write_to


def bin_reference_angles() -> tuple[
    npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]
]:
    """Reference angles of the bins, in radians.

    Returns
    -------
    theta_h, theta_d, phi_d
        Arrays of 90, 90 and 180 angles: θh = (i/90)²·π/2, θd = i·π/180, φd = i·π/180.
    """
    i_h = np.arange(N_THETA_H, dtype=np.float64)
    theta_h = (i_h / N_THETA_H) ** 2 * (np.pi / 2)
    theta_d = np.arange(N_THETA_D, dtype=np.float64) * (np.pi / 2 / N_THETA_D)
    phi_d = np.arange(N_PHI_D, dtype=np.float64) * (np.pi / N_PHI_D)
    return theta_h, theta_d, phi_d


def reference_grid() -> tuple[
    npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]
]:
    """The bin reference angles broadcast to the full grid, each of shape (90, 90, 180)."""
    th, td, pd = bin_reference_angles()
    grids = np.meshgrid(th, td, pd, indexing="ij")
    return grids[0], grids[1], grids[2]


def angles_to_index(
    theta_h: npt.ArrayLike, theta_d: npt.ArrayLike, phi_d: npt.ArrayLike
) -> npt.NDArray[np.int64]:
    """Flat table index (within one channel) of the bins holding the given angles.

    Parameters
    ----------
    theta_h, theta_d
        Half and difference polar angles in radians, clamped to [0, π/2].
    phi_d
        Difference azimuth in radians, any value (folded into [0, π) by reciprocity).

    Returns
    -------
    ndarray of int64
        ``iθh·90·180 + iθd·180 + iφd``, broadcast shape of the inputs.
    """
    th = np.clip(np.asarray(theta_h, dtype=np.float64), 0.0, np.pi / 2)
    td = np.clip(np.asarray(theta_d, dtype=np.float64), 0.0, np.pi / 2)
    pd = np.mod(np.asarray(phi_d, dtype=np.float64), np.pi)
    # A bin's own reference angle must land in that bin: rounding can leave it a hair
    # below the integer, so floor() gets a tolerance far below one bin.
    edge = 1e-6
    i_h = np.clip(np.floor(np.sqrt(th / (np.pi / 2)) * N_THETA_H + edge), 0, N_THETA_H - 1)
    i_d = np.clip(np.floor(td / (np.pi / 2) * N_THETA_D + edge), 0, N_THETA_D - 1)
    i_p = np.mod(np.floor(pd / np.pi * N_PHI_D + edge), N_PHI_D)
    return (i_h.astype(np.int64) * N_THETA_D + i_d.astype(np.int64)) * N_PHI_D + i_p.astype(
        np.int64
    )


def _normalize(v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / norm


def directions_to_half_diff(
    wi: npt.ArrayLike, wo: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Rusinkiewicz half/difference angles of direction pairs in the local frame (n = +z).

    Parameters
    ----------
    wi, wo
        Unit (or unnormalised) directions, shape (..., 3).

    Returns
    -------
    theta_h, theta_d, phi_d
        Radians, shape (...); φd in [0, 2π).
    """
    a = _normalize(np.asarray(wi, dtype=np.float64))
    b = _normalize(np.asarray(wo, dtype=np.float64))
    h = _normalize(a + b)
    # atan2 of |n×h| and n·h keeps resolution near the specular peak where acos loses it.
    theta_h = np.arctan2(np.hypot(h[..., 0], h[..., 1]), h[..., 2])
    phi_h = np.arctan2(h[..., 1], h[..., 0])
    # Rotate wi by −φh about z, then by −θh about y, into the half-vector frame.
    c, s = np.cos(-phi_h), np.sin(-phi_h)
    x1 = c * a[..., 0] - s * a[..., 1]
    y1 = s * a[..., 0] + c * a[..., 1]
    z1 = a[..., 2]
    c2, s2 = np.cos(-theta_h), np.sin(-theta_h)
    x2 = c2 * x1 + s2 * z1
    y2 = y1
    z2 = -s2 * x1 + c2 * z1
    theta_d = np.arctan2(np.hypot(x2, y2), z2)
    phi_d = np.mod(np.arctan2(y2, x2), 2 * np.pi)
    return theta_h, theta_d, phi_d


def half_diff_to_directions(
    theta_h: npt.ArrayLike, theta_d: npt.ArrayLike, phi_d: npt.ArrayLike
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Incoming and outgoing directions (n = +z) for half/difference angles with φh = 0.

    Returns
    -------
    wi, wo
        Unit vectors, shape (..., 3).
    """
    th, td, pd = np.broadcast_arrays(
        np.asarray(theta_h, dtype=np.float64),
        np.asarray(theta_d, dtype=np.float64),
        np.asarray(phi_d, dtype=np.float64),
    )
    dx = np.sin(td) * np.cos(pd)
    dy = np.sin(td) * np.sin(pd)
    dz = np.cos(td)
    ct, st = np.cos(th), np.sin(th)
    wi = np.stack([dx * ct + dz * st, dy, -dx * st + dz * ct], axis=-1)
    h = np.stack([st, np.zeros_like(st), ct], axis=-1)
    wo = 2.0 * np.sum(wi * h, axis=-1, keepdims=True) * h - wi
    return wi, wo


def _reference_cosines() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """cosθi and cosθo at the bin reference angles (φh = 0), each (90, 90, 180)."""
    th, td, pd = reference_grid()
    # Closed forms of the z components of wi and wo for φh = 0.
    a = np.cos(td) * np.cos(th)
    c = np.sin(td) * np.cos(pd) * np.sin(th)
    return a - c, a + c


def cosine_weights() -> npt.NDArray[np.float64]:
    """cosθi·cosθo at the bin reference angles (φh = 0), shape (90, 90, 180).

    Zero where either direction is below the horizon (see :func:`geometric_mask`).
    """
    cos_i, cos_o = _reference_cosines()
    return np.where((cos_i > 0) & (cos_o > 0), cos_i * cos_o, 0.0)


def geometric_mask() -> npt.NDArray[np.bool_]:
    """Entries whose reference directions are both above the horizon, shape (90, 90, 180)."""
    cos_i, cos_o = _reference_cosines()
    return (cos_i > 0) & (cos_o > 0)


def lookup(rgb: npt.ArrayLike, wi: npt.ArrayLike, wo: npt.ArrayLike) -> npt.NDArray[Any]:
    """Nearest-bin BRDF values for direction pairs (a plain reference evaluator).

    Parameters
    ----------
    rgb
        Table of shape (3, 90, 90, 180).
    wi, wo
        Directions in the local frame (n = +z), shape (..., 3).

    Returns
    -------
    ndarray
        Values of shape (..., 3); pairs with a direction below the horizon give 0.
    """
    table = np.asarray(rgb)
    a = np.asarray(wi, dtype=np.float64)
    b = np.asarray(wo, dtype=np.float64)
    above = (a[..., 2] > 0) & (b[..., 2] > 0)
    # Pairs below the horizon (including wi = −wo, whose half vector is 0) are masked
    # before indexing so that their NaN angles never reach the integer cast.
    th, td, pd = (np.where(above, v, 0.0) for v in directions_to_half_diff(a, b))
    idx = angles_to_index(th, td, pd)
    flat = table.reshape(3, -1)
    out = np.moveaxis(flat[:, idx], 0, -1)
    return np.where(above[..., None], out, 0.0)
