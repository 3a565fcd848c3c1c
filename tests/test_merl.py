"""Tests of brdfedit.merl: MERL binary IO and the index math.

Expectations are computed here independently of the module under test: file bytes
are built and parsed with :mod:`struct` and numpy, the formulas of DESIGN §2 are coded
again below, and directions are checked geometrically.
"""

from __future__ import annotations

import errno
import math
import os
import struct
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from brdfedit import merl
from brdfedit.errors import InputError, MerlFormatError

# --- the format, coded independently (DESIGN §2) -------------------------------------

N_H, N_D, N_P = 90, 90, 180
N = N_H * N_D * N_P
HEADER = struct.pack("<3i", N_H, N_D, N_P)
FILE_BYTES = 12 + 3 * N * 8
MY_SCALE = np.array([1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0])
HALF_PI = math.pi / 2


def random_stored(seed: int, frac_invalid: float = 0.05) -> npt.NDArray[np.float64]:
    """A random valid table in stored units, with some negative (unmeasured) entries."""
    rng = np.random.default_rng(seed)
    stored = rng.lognormal(mean=0.0, sigma=2.0, size=(3, N_H, N_D, N_P))
    invalid = rng.random((N_H, N_D, N_P)) < frac_invalid
    stored[:, invalid] = -1.0
    # A few other negative markers seen in the wild, per channel.
    stored[1, rng.random((N_H, N_D, N_P)) < 0.001] = -0.5
    stored[2, 0, 0, :3] = (0.0, -0.0, 5e-324)
    return stored


def file_bytes(stored: npt.NDArray[np.float64], dims: tuple[int, int, int] | None = None) -> bytes:
    """MERL file bytes built with struct + numpy only."""
    header = dims if dims is not None else stored.shape[1:]
    return struct.pack("<3i", *header) + stored.astype("<f8").tobytes()


def parse(data: bytes) -> npt.NDArray[np.float64] | None:
    """The stored table if ``data`` is a valid 180-bin MERL file, else None (the oracle)."""
    if len(data) < 12:
        return None
    dims = struct.unpack("<3i", data[:12])
    if dims not in ((90, 90, 180), (90, 90, 360)):
        return None
    if len(data) != 12 + 3 * dims[0] * dims[1] * dims[2] * 8:
        return None
    values = np.frombuffer(data, dtype="<f8", offset=12)
    if not np.all(np.isfinite(values)):
        return None
    # Physical values (MERL's channel scales 1/1500, 1.15/1500, 1.66/1500) beyond
    # 1e12 sr^-1 are refused too (issue 23).
    scale = np.array([1.0, 1.15, 1.66])[:, None] / 1500.0
    if np.any(np.abs(values.reshape(3, -1)) * scale > 1e12):
        return None
    return values.reshape(3, *dims)


def bits(a: npt.NDArray[Any]) -> npt.NDArray[np.uint64]:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


@pytest.fixture(scope="module")
def valid_stored() -> npt.NDArray[np.float64]:
    return random_stored(seed=1)


@pytest.fixture(scope="module")
def valid_bytes(valid_stored: npt.NDArray[np.float64]) -> bytes:
    return file_bytes(valid_stored)


class Blob:
    """35 MB of bytes with a short repr (hypothesis prints its test's arguments)."""

    def __init__(self, data: bytes) -> None:
        self.data = data

    def __repr__(self) -> str:
        return f"<{len(self.data)} bytes of a valid MERL file>"


@pytest.fixture(scope="module")
def valid_blob(valid_bytes: bytes) -> Blob:
    return Blob(valid_bytes)


@pytest.fixture(scope="module")
def valid_file(tmp_path_factory: pytest.TempPathFactory, valid_bytes: bytes) -> Path:
    path = tmp_path_factory.mktemp("merl") / "valid.binary"
    path.write_bytes(valid_bytes)
    return path


# --- reading and writing -------------------------------------------------------------


def test_valid_file_layout_is_what_design_says(valid_bytes: bytes) -> None:
    # Guards the fixtures themselves: 12-byte LE header then 3·N doubles.
    assert len(valid_bytes) == FILE_BYTES == 34_992_012
    assert valid_bytes[:12] == bytes([90, 0, 0, 0, 90, 0, 0, 0, 180, 0, 0, 0])


def test_read_returns_stored_values_bit_for_bit(
    valid_file: Path, valid_stored: npt.NDArray[np.float64]
) -> None:
    brdf = merl.read(valid_file)
    assert brdf.stored.shape == (3, N_H, N_D, N_P)
    assert brdf.stored.dtype == np.float64
    np.testing.assert_array_equal(bits(brdf.stored), bits(valid_stored))
    assert brdf.path == valid_file


def test_round_trip_is_byte_identical(
    tmp_path: Path, valid_file: Path, valid_bytes: bytes, valid_stored: npt.NDArray[np.float64]
) -> None:
    first = merl.read(valid_file)
    out = tmp_path / "again.binary"
    merl.write(out, first)
    written = out.read_bytes()
    assert written == valid_bytes
    # Header checked with struct, independently of merl.py.
    assert struct.unpack("<3i", written[:12]) == (90, 90, 180)
    second = merl.read(out)
    np.testing.assert_array_equal(bits(second.stored), bits(valid_stored))
    out2 = tmp_path / "third.binary"
    merl.write(out2, second)
    assert out2.read_bytes() == written


def test_write_of_fresh_table_has_layout_of_design(tmp_path: Path) -> None:
    stored = random_stored(seed=2)
    out = tmp_path / "fresh.binary"
    merl.write(out, merl.MerlBRDF(stored=stored))
    data = out.read_bytes()
    assert struct.unpack("<3i", data[:12]) == (90, 90, 180)
    assert len(data) == FILE_BYTES
    # Red channel first, then green, then blue; φd fastest within a channel.
    values = np.frombuffer(data, dtype="<f8", offset=12)
    i_h, i_d, i_p = 37, 11, 123
    for c in range(3):
        k = c * N + i_h * N_D * N_P + i_d * N_P + i_p
        assert values[k] == stored[c, i_h, i_d, i_p]
    np.testing.assert_array_equal(bits(values), bits(stored.ravel()))


def test_physical_scaling_and_validity(valid_file: Path) -> None:
    brdf = merl.read(valid_file)
    stored = parse(valid_file.read_bytes())
    assert stored is not None
    expected = stored * MY_SCALE[:, None, None, None]
    np.testing.assert_allclose(brdf.rgb, expected, rtol=1e-15, atol=0)
    # The scale really is per channel R, G, B (not e.g. reversed).
    k = (5, 6, 7)
    ratios = brdf.rgb[(slice(None), *k)] / stored[(slice(None), *k)]
    np.testing.assert_allclose(ratios, [1 / 1500, 1.15 / 1500, 1.66 / 1500], rtol=1e-15)
    expected_valid = np.all(stored >= 0, axis=0)
    np.testing.assert_array_equal(brdf.valid, expected_valid)
    assert brdf.n_valid == int(expected_valid.sum())
    assert 0 < brdf.n_valid < N
    # Invalid entries stay negative in rgb so they can never pass for reflectance.
    assert np.all(brdf.rgb[stored < 0] < 0)


def test_from_rgb_inverts_scaling_and_marks_invalid() -> None:
    rng = np.random.default_rng(3)
    rgb = rng.random((3, N_H, N_D, N_P))
    valid = rng.random((N_H, N_D, N_P)) > 0.1
    brdf = merl.MerlBRDF.from_rgb(rgb, valid=valid)
    np.testing.assert_allclose(
        brdf.stored[:, valid], (rgb / MY_SCALE[:, None, None, None])[:, valid]
    )
    assert np.all(brdf.stored[:, ~valid] < 0)
    np.testing.assert_array_equal(brdf.valid, valid)
    with pytest.raises(InputError):
        merl.MerlBRDF.from_rgb(rgb[:, :, :, :90])
    with pytest.raises(InputError):
        merl.MerlBRDF.from_rgb(rgb, valid=valid[:, :, :90])


def test_read_folds_360_bin_files(tmp_path: Path, valid_stored: npt.NDArray[np.float64]) -> None:
    # φd ≥ π bins are the reciprocal copies of φd − π (DESIGN §2).
    table360 = np.concatenate([valid_stored, valid_stored], axis=-1)
    path = tmp_path / "wide.binary"
    path.write_bytes(file_bytes(table360, (90, 90, 360)))
    brdf = merl.read(path)
    assert brdf.stored.shape == (3, N_H, N_D, N_P)
    np.testing.assert_array_equal(bits(brdf.stored), bits(valid_stored))


def test_read_360_fold_prefers_the_measured_half(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    lo = rng.random((3, N_H, N_D, N_P)) + 0.5
    hi = lo.copy()
    lo[:, 10, 20, 30] = -1.0  # unmeasured in the first half only
    hi[:, 40, 50, 60] = -1.0  # unmeasured in the second half only
    lo[:, 1, 2, 3] = -1.0
    hi[:, 1, 2, 3] = -1.0  # unmeasured in both
    path = tmp_path / "wide.binary"
    path.write_bytes(file_bytes(np.concatenate([lo, hi], axis=-1), (90, 90, 360)))
    brdf = merl.read(path)
    np.testing.assert_array_equal(brdf.stored[:, 10, 20, 30], hi[:, 10, 20, 30])
    np.testing.assert_array_equal(brdf.stored[:, 40, 50, 60], lo[:, 40, 50, 60])
    assert not brdf.valid[1, 2, 3]
    assert int((~brdf.valid).sum()) == 1


def test_read_360_fold_of_large_finite_values_stays_finite(tmp_path: Path) -> None:
    table = np.full((3, N_H, N_D, 2 * N_P), 1e308)
    # The fold itself (read now refuses values beyond merl.MAX_VALUE, issue 23).
    assert np.all(merl._fold_phi360(table) == 1e308)
    path = tmp_path / "wide.binary"
    path.write_bytes(file_bytes(table, (90, 90, 360)))
    with pytest.raises(MerlFormatError, match=r"physical values within"):
        merl.read(path)


# --- rejections ----------------------------------------------------------------------


def _valid_with(valid_bytes: bytes, index: int, value: float) -> bytes:
    data = bytearray(valid_bytes)
    data[12 + 8 * index : 20 + 8 * index] = struct.pack("<d", value)
    return bytes(data)


def _bad_files(valid_bytes: bytes) -> dict[str, tuple[bytes, list[str]]]:
    """name → (file content, fragments the message must contain)."""
    size = str(FILE_BYTES)
    return {
        "empty": (b"", ["0"]),
        "five_bytes": (b"\x5a\x00\x00\x00\x5a", ["5"]),
        "header_only": (HEADER, [size, "12"]),
        "truncated": (valid_bytes[:-8], [size, str(FILE_BYTES - 8)]),
        "truncated_half": (valid_bytes[: FILE_BYTES // 2], [size, str(FILE_BYTES // 2)]),
        "one_extra_byte": (valid_bytes + b"\x00", [size, str(FILE_BYTES + 1)]),
        "dims_90_90_90": (struct.pack("<3i", 90, 90, 90) + valid_bytes[12:], ["90, 90, 90"]),
        "dims_negative": (struct.pack("<3i", -90, 90, 180) + valid_bytes[12:], ["-90"]),
        "dims_huge": (struct.pack("<3i", 2**31 - 1, 2**31 - 1, 2**31 - 1), [str(2**31 - 1)]),
        "dims_swapped": (struct.pack("<3i", 180, 90, 90) + valid_bytes[12:], ["180, 90, 90"]),
        "big_endian_header": (struct.pack(">3i", 90, 90, 180) + valid_bytes[12:], []),
        "dims_360_size_180": (struct.pack("<3i", 90, 90, 360) + valid_bytes[12:], [size]),
        "nan": (_valid_with(valid_bytes, 1234, math.nan), ["1"]),
        "inf": (_valid_with(valid_bytes, N + 5, math.inf), ["1"]),
        "minus_inf": (_valid_with(valid_bytes, 3 * N - 1, -math.inf), ["1"]),
        "text": (b"This is not a MERL BRDF file.\n" * 1000, []),
    }


BAD_NAMES = list(_bad_files(b"\x00" * FILE_BYTES))


@pytest.mark.parametrize("name", BAD_NAMES)
def test_read_rejects_malformed_file(tmp_path: Path, valid_bytes: bytes, name: str) -> None:
    content, fragments = _bad_files(valid_bytes)[name]
    path = tmp_path / f"{name}.binary"
    path.write_bytes(content)
    with pytest.raises(MerlFormatError) as info:
        merl.read(path)
    err = info.value
    assert type(err) is MerlFormatError
    message = str(err)
    assert "\n" not in message
    assert str(path) in message
    assert str(err.expected) in message and str(err.found) in message
    assert str(err.expected) and str(err.found)
    for fragment in fragments:
        assert fragment in message, (fragment, message)


@pytest.mark.parametrize("nonfinite", [math.nan, math.inf, -math.inf])
def test_read_rejects_nonfinite_anywhere(
    tmp_path: Path, valid_bytes: bytes, nonfinite: float
) -> None:
    for index in (0, N - 1, 2 * N + 17, 3 * N - 1):
        path = tmp_path / "bad.binary"
        path.write_bytes(_valid_with(valid_bytes, index, nonfinite))
        with pytest.raises(MerlFormatError, match="finite"):
            merl.read(path)


def test_read_rejects_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.binary"
    with pytest.raises(MerlFormatError) as info:
        merl.read(path)
    assert type(info.value) is MerlFormatError
    assert str(path) in str(info.value)


def test_read_rejects_directory(tmp_path: Path) -> None:
    with pytest.raises(MerlFormatError) as info:
        merl.read(tmp_path)
    assert type(info.value) is MerlFormatError
    assert str(tmp_path) in str(info.value)
    assert "director" in str(info.value)


@pytest.mark.parametrize(
    "dims", [(90, 90, 180), (90, 90, 360), (2**31 - 1, 2**31 - 1, 2**31 - 1), (-1, -1, -1)]
)
def test_read_checks_size_before_allocating(tmp_path: Path, dims: tuple[int, int, int]) -> None:
    # A tiny file whose header claims a (possibly huge) table must fail fast.
    path = tmp_path / "liar.binary"
    path.write_bytes(struct.pack("<3i", *dims) + b"\x00" * 64)
    tracemalloc.start()
    try:
        with pytest.raises(MerlFormatError):
            merl.read(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000, f"read allocated {peak} bytes for a 76-byte file"


# --- writing -------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_write_refuses_nonfinite_and_leaves_nothing(tmp_path: Path, bad: float) -> None:
    stored = random_stored(seed=5)
    stored[1, 2, 3, 4] = bad
    out = tmp_path / "out.binary"
    with pytest.raises(InputError):
        merl.write(out, merl.MerlBRDF(stored=stored))
    assert list(tmp_path.iterdir()) == []


def test_write_without_overwrite_refuses_existing_file(tmp_path: Path) -> None:
    out = tmp_path / "keep.binary"
    out.write_bytes(b"precious")
    before = out.stat()
    with pytest.raises(InputError, match="exist"):
        merl.write(out, merl.MerlBRDF(stored=random_stored(seed=6)), overwrite=False)
    assert out.read_bytes() == b"precious"
    assert out.stat().st_mtime_ns == before.st_mtime_ns
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.binary"]


def test_write_overwrites_by_default(tmp_path: Path) -> None:
    out = tmp_path / "old.binary"
    out.write_bytes(b"old")
    stored = random_stored(seed=7)
    merl.write(out, merl.MerlBRDF(stored=stored))
    assert out.read_bytes() == file_bytes(stored)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.binary"]


def test_write_into_missing_folder_is_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError):
        merl.write(tmp_path / "no" / "such" / "x.binary", merl.MerlBRDF(stored=random_stored(8)))


def test_write_gives_the_file_normal_permissions(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    os.umask(umask)
    out = tmp_path / "perm.binary"
    merl.write(out, merl.MerlBRDF(stored=random_stored(seed=9)))
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~umask)


def _fail_replace(*args: object, **kwargs: object) -> None:
    raise OSError(errno.EXDEV, "simulated rename failure")


class _DiskFull:
    """A file wrapper whose second write stores half the bytes, then fails."""

    def __init__(self, fh: Any) -> None:
        self._fh = fh
        self._writes = 0

    def write(self, data: bytes) -> int:
        self._writes += 1
        if self._writes >= 2:
            self._fh.write(bytes(data)[: len(data) // 2])
            self._fh.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        return int(self._fh.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._fh, name)

    def __enter__(self) -> _DiskFull:
        return self

    def __exit__(self, *exc: object) -> None:
        self._fh.close()


@pytest.mark.parametrize("failure", ["replace", "disk_full", "interrupt"])
def test_write_failure_leaves_original_and_no_temporaries(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failure: str
) -> None:
    out = tmp_path / "orig.binary"
    original = file_bytes(random_stored(seed=10))
    out.write_bytes(original)
    new = merl.MerlBRDF(stored=random_stored(seed=11))
    expected_exc: type[BaseException] = InputError
    if failure == "replace":
        monkeypatch.setattr(os, "replace", _fail_replace)
    elif failure == "disk_full":
        real_open = Path.open
        monkeypatch.setattr(Path, "open", lambda *a, **k: _DiskFull(real_open(*a, **k)))
    else:

        def interrupt(fd: int) -> None:
            raise KeyboardInterrupt

        monkeypatch.setattr(os, "fsync", interrupt)
        expected_exc = KeyboardInterrupt
    with pytest.raises(expected_exc):
        merl.write(out, new)
    monkeypatch.undo()
    assert out.read_bytes() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["orig.binary"]


# --- property-based: the reader never fails other than cleanly --------------------------

_FUZZ = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _check_read(path: Path, data: bytes, *, sparse_zeros: int = 0) -> None:
    """Write ``data`` (then ``sparse_zeros`` zero bytes as a hole), read it, check it."""
    with path.open("wb") as fh:
        fh.write(data)
        fh.truncate(len(data) + sparse_zeros)
    expected = parse(data + b"\x00" * sparse_zeros)
    try:
        brdf = merl.read(path)
    except MerlFormatError as exc:
        assert expected is None, f"valid file rejected: {exc}"
        assert str(path) in str(exc)
        event(f"rejected: {exc.what}")
        return
    assert expected is not None, "invalid file accepted"
    event("accepted")
    if expected.shape[-1] == N_P:
        np.testing.assert_array_equal(bits(brdf.stored), bits(expected))
    assert np.all(np.isfinite(brdf.stored))


@_FUZZ
@given(data=st.binary(max_size=4096))
def test_read_random_bytes(tmp_path_factory: pytest.TempPathFactory, data: bytes) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "random.binary"
    _check_read(path, data)


_DIMS = st.one_of(
    st.sampled_from(
        [(90, 90, 180), (90, 90, 360), (90, 90, 90), (180, 90, 90), (90, 90, 181), (0, 0, 0)]
    ),
    st.tuples(
        st.sampled_from([90, 180, 360, 0, -90, 2**31 - 1, -(2**31)]),
        st.sampled_from([90, 180, 360, 0, -1]),
        st.sampled_from([90, 180, 360, 1, -(2**31)]),
    ),
)


@_FUZZ
@given(
    dims=_DIMS,
    body_bins=st.sampled_from([180, 360]),
    extra=st.sampled_from([0, 0, 0, -8, 8, -1, 1]) | st.integers(min_value=-24, max_value=24),
)
def test_read_headers_and_sizes_near_valid(
    tmp_path_factory: pytest.TempPathFactory, dims: tuple[int, int, int], body_bins: int, extra: int
) -> None:
    # Zero bodies of the 180- or 360-bin size ± a few bytes, under headers near the valid one.
    path = tmp_path_factory.mktemp("fuzz") / "near.binary"
    size = max(0, 3 * 90 * 90 * body_bins * 8 + extra)
    _check_read(path, struct.pack("<3i", *dims), sparse_zeros=size)
    path.unlink()


_mutation = st.one_of(
    st.tuples(
        st.just("flip_header"),
        st.integers(0, 11),
        st.integers(1, 255),
    ),
    st.tuples(st.just("truncate"), st.integers(0, FILE_BYTES - 1), st.just(0)),
    st.tuples(st.just("append"), st.integers(1, 64), st.integers(0, 255)),
    st.tuples(
        st.just("patch_double"),
        st.integers(0, 3 * N - 1),
        st.sampled_from(["nan", "inf", "-inf", "random", "negative"]),
    ),
)


def _mutate(data: bytearray, op: tuple[str, int, Any], rng: np.random.Generator) -> bytearray:
    kind, a, b = op
    if kind == "flip_header":
        if a < len(data):
            data[a] ^= b
    elif kind == "truncate":
        del data[min(a, len(data)) :]
    elif kind == "append":
        data.extend(rng.integers(0, 256, size=a, dtype=np.uint8).tobytes())
    else:
        value = {
            "nan": struct.pack("<d", math.nan),
            "inf": struct.pack("<d", math.inf),
            "-inf": struct.pack("<d", -math.inf),
            "negative": struct.pack("<d", -1.0),
            "random": rng.integers(0, 256, size=8, dtype=np.uint8).tobytes(),
        }[b]
        start = 12 + 8 * a
        if start + 8 <= len(data):
            data[start : start + 8] = value
    return data


@_FUZZ
@given(
    ops=st.lists(_mutation, min_size=1, max_size=3),
    seed=st.integers(0, 2**32 - 1),
)
def test_read_mutated_valid_file(
    tmp_path_factory: pytest.TempPathFactory,
    valid_blob: Blob,
    ops: list[tuple[str, int, Any]],
    seed: int,
) -> None:
    rng = np.random.default_rng(seed)
    data = bytearray(valid_blob.data)
    for op in ops:
        data = _mutate(data, op, rng)
    path = tmp_path_factory.mktemp("fuzz") / "mutated.binary"
    _check_read(path, bytes(data))
    path.unlink()


_patch = st.tuples(
    st.just("patch_double"),
    st.integers(0, 3 * N - 1),
    st.sampled_from(["nan", "inf", "-inf", "random", "random", "negative"]),
)


@settings(_FUZZ, max_examples=40)
@given(ops=st.lists(_patch, min_size=1, max_size=5), seed=st.integers(0, 2**32 - 1))
def test_read_valid_file_with_patched_values(
    tmp_path_factory: pytest.TempPathFactory,
    valid_blob: Blob,
    ops: list[tuple[str, int, Any]],
    seed: int,
) -> None:
    # Values only: accepted exactly when every patched double is finite.
    rng = np.random.default_rng(seed)
    data = bytearray(valid_blob.data)
    for op in ops:
        data = _mutate(data, op, rng)
    path = tmp_path_factory.mktemp("fuzz") / "patched.binary"
    _check_read(path, bytes(data))
    path.unlink()


# --- index math ----------------------------------------------------------------------


def my_reference_angles() -> tuple[npt.NDArray[np.float64], ...]:
    i = np.arange(90, dtype=np.float64)
    return (i / 90) ** 2 * HALF_PI, i * math.pi / 180, np.arange(180) * math.pi / 180


def my_bin_coordinates(
    th: npt.NDArray[np.float64], td: npt.NDArray[np.float64], pd: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], ...]:
    """Continuous bin coordinates of DESIGN §2 (before flooring)."""
    pd_folded = np.where(pd >= math.pi, pd - math.pi, pd)
    pd_folded = np.where(pd_folded < 0, pd_folded + math.pi, pd_folded)
    return np.sqrt(th / HALF_PI) * 90, td / HALF_PI * 90, pd_folded / math.pi * 180


def test_bin_reference_angles_match_design() -> None:
    for mine, theirs in zip(my_reference_angles(), merl.bin_reference_angles(), strict=True):
        np.testing.assert_allclose(theirs, mine, rtol=1e-15, atol=1e-300)
    th, td, pd = merl.reference_grid()
    assert th.shape == td.shape == pd.shape == (90, 90, 180)
    assert th[7, 0, 0] == th[7, 89, 179] and td[3, 8, 9] == td[0, 8, 0]
    assert pd[1, 2, 100] == pd[89, 89, 100]


def test_angles_to_index_matches_formula_at_random_angles() -> None:
    rng = np.random.default_rng(12)
    n = 200_000
    th = rng.uniform(0, HALF_PI, n)
    td = rng.uniform(0, HALF_PI, n)
    pd = rng.uniform(-math.pi, 2 * math.pi, n)
    coords = my_bin_coordinates(th, td, pd)
    # Stay clear of bin edges, where rounding (or an epsilon) may legitimately differ.
    clear = np.ones(n, dtype=bool)
    for u in coords:
        frac = u - np.floor(u)
        clear &= (frac > 1e-6) & (frac < 1 - 1e-6)
    assert clear.mean() > 0.99
    i_h, i_d, i_p = (np.floor(u).astype(np.int64) for u in coords)
    expected = i_h * 90 * 180 + i_d * 180 + i_p
    got = merl.angles_to_index(th, td, pd)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got[clear], expected[clear])
    assert got.min() >= 0 and got.max() < N


def test_angles_to_index_broadcasts_and_handles_domain_ends() -> None:
    th = np.full((4, 1, 1), 0.3)
    td = np.full((1, 5, 1), 0.2)
    pd = np.linspace(0.1, 3.0, 6).reshape(1, 1, 6)
    assert merl.angles_to_index(th, td, pd).shape == (4, 5, 6)
    # θ = π/2 is in the domain and belongs to the last bin.
    assert merl.angles_to_index(HALF_PI, HALF_PI, math.pi - 1e-4) == N - 1
    assert merl.angles_to_index(0.0, 0.0, 0.0) == 0
    # Reciprocity: φd and φd + π are the same bin.
    pd = np.random.default_rng(13).uniform(0.001, math.pi - 0.001, 1000)
    np.testing.assert_array_equal(
        merl.angles_to_index(0.4, 0.5, pd), merl.angles_to_index(0.4, 0.5, pd + math.pi)
    )


def test_angles_to_index_maps_reference_angles_to_their_own_bin() -> None:
    th, td, pd = my_reference_angles()
    grid = np.meshgrid(th, td, pd, indexing="ij")
    got = merl.angles_to_index(*grid)
    np.testing.assert_array_equal(got.ravel(), np.arange(N))


def _random_upper_directions(rng: np.random.Generator, n: int) -> npt.NDArray[np.float64]:
    v = rng.standard_normal((n, 3))
    v[:, 2] = np.abs(v[:, 2]) + 1e-3
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_half_diff_to_directions_geometry() -> None:
    rng = np.random.default_rng(14)
    n = 50_000
    th = rng.uniform(0, HALF_PI, n)
    td = rng.uniform(0, HALF_PI, n)
    pd = rng.uniform(0, 2 * math.pi, n)
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    assert wi.shape == wo.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(wi, axis=1), 1, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(wo, axis=1), 1, atol=1e-12)
    h = np.stack([np.sin(th), np.zeros(n), np.cos(th)], axis=1)
    # wi and wo are mirror images about h (φh = 0) and make the angle θd with it.
    np.testing.assert_allclose(np.sum(wi * h, axis=1), np.cos(td), atol=1e-12)
    np.testing.assert_allclose(np.sum(wo * h, axis=1), np.cos(td), atol=1e-12)
    np.testing.assert_allclose(wi + wo, 2 * np.cos(td)[:, None] * h, atol=1e-12)
    # φd is the azimuth of wi about h, measured from the (h, y) plane's normal b = (cos, 0, -sin).
    b = np.stack([np.cos(th), np.zeros(n), -np.sin(th)], axis=1)
    x = np.sum(wi * b, axis=1)
    y = wi[:, 1]
    np.testing.assert_allclose(x, np.sin(td) * np.cos(pd), atol=1e-12)
    np.testing.assert_allclose(y, np.sin(td) * np.sin(pd), atol=1e-12)


def test_directions_to_half_diff_round_trips_angles() -> None:
    rng = np.random.default_rng(15)
    n = 50_000
    th = rng.uniform(0, HALF_PI - 1e-3, n)
    td = rng.uniform(1e-3, HALF_PI - 1e-3, n)
    pd = rng.uniform(0, 2 * math.pi, n)
    wi, wo = merl.half_diff_to_directions(th, td, pd)
    th2, td2, pd2 = merl.directions_to_half_diff(wi, wo)
    np.testing.assert_allclose(th2, th, atol=1e-9)
    np.testing.assert_allclose(td2, td, atol=1e-9)
    assert np.all((pd2 >= 0) & (pd2 < 2 * math.pi))
    dphi = np.angle(np.exp(1j * (pd2 - pd)))
    np.testing.assert_allclose(dphi, 0, atol=1e-9)


def test_directions_round_trip_up_to_rotation_about_normal() -> None:
    rng = np.random.default_rng(16)
    wi = _random_upper_directions(rng, 20_000)
    wo = _random_upper_directions(rng, 20_000)
    th, td, pd = merl.directions_to_half_diff(wi, wo)
    wi2, wo2 = merl.half_diff_to_directions(th, td, pd)
    # The pair comes back rotated by −φh about z (φh = azimuth of the half vector).
    h = wi + wo
    phi_h = np.arctan2(h[:, 1], h[:, 0])
    c, s = np.cos(-phi_h), np.sin(-phi_h)

    def rot(v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)

    np.testing.assert_allclose(wi2, rot(wi), atol=1e-9)
    np.testing.assert_allclose(wo2, rot(wo), atol=1e-9)
    # θh, θd independently: angle of h from n, angle of wi from h.
    hn = h / np.linalg.norm(h, axis=1, keepdims=True)
    np.testing.assert_allclose(th, np.arccos(np.clip(hn[:, 2], -1, 1)), atol=1e-7)
    np.testing.assert_allclose(td, np.arccos(np.clip(np.sum(wi * hn, axis=1), -1, 1)), atol=1e-7)
    # Unnormalised inputs give the same angles.
    th3, td3, pd3 = merl.directions_to_half_diff(3 * wi, 0.5 * wo)
    np.testing.assert_allclose(th3, th, atol=1e-12)
    np.testing.assert_allclose(td3, td, atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (pd3 - pd))), 0, atol=1e-9)


def _my_reference_z() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """z components of wi and wo at the reference angles, from the half-vector frame."""
    th, td, pd = np.meshgrid(*my_reference_angles(), indexing="ij")
    # wi = R_y(θh) d, d = (sinθd cosφd, sinθd sinφd, cosθd); wo = its mirror about h.
    dx, dz = np.sin(td) * np.cos(pd), np.cos(td)
    wi_z = -np.sin(th) * dx + np.cos(th) * dz
    wo_z = np.sin(th) * dx + np.cos(th) * dz
    return wi_z, wo_z


def test_geometric_mask_count_and_definition() -> None:
    mask = merl.geometric_mask()
    assert mask.shape == (90, 90, 180) and mask.dtype == np.bool_
    assert int(mask.sum()) == 1_111_432  # DESIGN §3
    wi_z, wo_z = _my_reference_z()
    np.testing.assert_array_equal(mask, (wi_z > 0) & (wo_z > 0))


def test_cosine_weights_are_cosine_products_of_reference_directions() -> None:
    weights = merl.cosine_weights()
    assert weights.shape == (90, 90, 180)
    wi, wo = merl.half_diff_to_directions(*np.meshgrid(*my_reference_angles(), indexing="ij"))
    product = wi[..., 2] * wo[..., 2]
    mask = (wi[..., 2] > 0) & (wo[..., 2] > 0)
    np.testing.assert_allclose(weights, np.where(mask, product, 0.0), rtol=1e-12, atol=1e-15)
    wi_z, wo_z = _my_reference_z()
    np.testing.assert_allclose(weights[mask], (wi_z * wo_z)[mask], rtol=1e-12, atol=1e-15)
    assert np.all(weights[~merl.geometric_mask()] == 0)
    assert np.all(weights[merl.geometric_mask()] > 0)


def test_lookup_of_lambertian_table() -> None:
    albedo = np.array([0.2, 0.5, 0.8])
    rgb = np.broadcast_to((albedo / math.pi)[:, None, None, None], (3, 90, 90, 180))
    rng = np.random.default_rng(17)
    wi = _random_upper_directions(rng, 10_000)
    wo = _random_upper_directions(rng, 10_000)
    values = merl.lookup(rgb, wi, wo)
    assert values.shape == (10_000, 3)
    np.testing.assert_allclose(values, np.broadcast_to(albedo / math.pi, (10_000, 3)))
    below = wo.copy()
    below[:, 2] *= -1
    np.testing.assert_array_equal(merl.lookup(rgb, wi, below), 0.0)
    # n-dimensional direction arrays.
    assert merl.lookup(rgb, wi.reshape(100, 100, 3), wo.reshape(100, 100, 3)).shape == (100, 100, 3)


def test_lookup_of_table_depending_on_angles() -> None:
    th_ref, td_ref, pd_ref = my_reference_angles()

    def f(th: Any, td: Any, pd: Any) -> npt.NDArray[np.float64]:
        return np.stack(
            [
                np.exp(-((th / 0.05) ** 2)) + 0 * td,
                1.0 + np.cos(td) + 0 * th,
                2.0 + np.cos(2 * pd) + 0 * th,
            ]
        )

    grid = np.meshgrid(th_ref, td_ref, pd_ref, indexing="ij")
    table = f(*grid)
    rng = np.random.default_rng(18)
    wi = _random_upper_directions(rng, 20_000)
    wo = _random_upper_directions(rng, 20_000)
    # Angles computed here geometrically, then the bin each falls into.
    h = wi + wo
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    th = np.arccos(np.clip(h[:, 2], -1, 1))
    td = np.arccos(np.clip(np.sum(wi * h, axis=1), -1, 1))
    # Half-vector frame (Rusinkiewicz): x_h = R_z(φh) R_y(θh) e_x, y_h = R_z(φh) e_y.
    phi_h = np.arctan2(h[:, 1], h[:, 0])
    xh = np.stack([np.cos(th) * np.cos(phi_h), np.cos(th) * np.sin(phi_h), -np.sin(th)], axis=1)
    yh = np.stack([-np.sin(phi_h), np.cos(phi_h), np.zeros_like(phi_h)], axis=1)
    pd = np.arctan2(np.sum(wi * yh, axis=1), np.sum(wi * xh, axis=1)) % (2 * math.pi)
    u_h, u_d, u_p = my_bin_coordinates(th, td, pd)
    clear = np.ones(len(th), dtype=bool)
    for u in (u_h, u_d, u_p):
        frac = u - np.floor(u)
        clear &= (frac > 1e-6) & (frac < 1 - 1e-6)
    i_h = np.minimum(np.floor(u_h).astype(int), 89)
    i_d = np.minimum(np.floor(u_d).astype(int), 89)
    i_p = np.floor(u_p).astype(int) % 180
    expected = f(th_ref[i_h], td_ref[i_d], pd_ref[i_p]).T
    got = merl.lookup(table, wi, wo)
    np.testing.assert_allclose(got[clear], expected[clear], rtol=1e-12)
    # Reciprocity of the lookup: swapping wi and wo changes nothing.
    np.testing.assert_array_equal(merl.lookup(table, wo, wi)[clear], got[clear])


def test_lookup_at_reference_directions_returns_table() -> None:
    rng = np.random.default_rng(19)
    table = rng.random((3, 90, 90, 180))
    grid = np.meshgrid(*my_reference_angles(), indexing="ij")
    wi, wo = merl.half_diff_to_directions(*grid)
    ok = (wi[..., 2] > 0) & (wo[..., 2] > 0) & (grid[1] > 0)  # φd undefined at θd = 0
    got = merl.lookup(table, wi[ok], wo[ok])
    np.testing.assert_array_equal(got, table[:, ok].T)


def test_lookup_of_opposite_directions_is_zero() -> None:
    table = np.ones((3, 90, 90, 180))
    wi = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    values = merl.lookup(table, wi, -wi)
    np.testing.assert_array_equal(values, 0.0)
