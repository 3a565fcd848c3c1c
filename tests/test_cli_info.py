"""Tests of ``brdfedit info``: the JSON report on real tables, and the one-line error
contract on malformed files (run as real subprocesses, to see exactly what a user sees).

Expectations are computed here independently: valid entries counted from the raw
bytes, the attributes recomputed from the released RBF ``.mat`` files with our own
formula, the coordinates compared with the paper's published ones.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import subprocess
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io

from brdfedit import cli, config, hull, merl, nbrdf, space
from cli_helpers import run_cli

NAME = "blue-metallic-paint2"
N = 90 * 90 * 180
HEADER = np.array([90, 90, 180], dtype="<i4").tobytes()


# ----------------------------------------------------------------------------- helpers


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *names: str) -> str:
    """Exit status 2, nothing on stdout, one stderr line naming ``names``, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert proc.stdout == "", proc.stdout
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def attribute_keys() -> list[str]:
    """The 14 keys of ``serrano2016/attributes.txt``, in file order."""
    text = (config.serrano_dir() / "attributes.txt").read_text()
    return [line.strip() for line in text.splitlines() if line.strip()]


def released_functionals(x: np.ndarray) -> np.ndarray:
    """The released RBF networks at x = L/100 (shape (5,)), by our own formula.

    φ(x) = θ0 + Σ θi·gi / Σ gj with gi = exp(−βi·‖x − ci‖²), from ``Centers`` (10×5),
    ``betas`` (10×1) and ``Theta`` (11×1) of ``trained_RBF/RBFN_att_KK_*.mat``.
    """
    folder = config.serrano_dir() / "trained_RBF"
    values = []
    for k in range(1, 15):
        (path,) = sorted(folder.glob(f"RBFN_att_{k:02d}_*.mat"))
        mat = scipy.io.loadmat(path)
        centres = np.asarray(mat["Centers"], dtype=float)
        betas = np.asarray(mat["betas"], dtype=float).ravel()
        theta = np.asarray(mat["Theta"], dtype=float).ravel()
        g = np.exp(-betas * np.sum((x[None, :] - centres) ** 2, axis=1))
        values.append(theta[0] + float(np.dot(theta[1:], g)) / float(g.sum()))
    return np.array(values)


def published_l(name: str) -> np.ndarray:
    """The paper's 5 L coordinates of a MERL material (``"<name> _5PCs.mat"``)."""
    mat = scipy.io.loadmat(config.serrano_dir() / "projections_Lab" / f"{name} _5PCs.mat")
    return np.asarray(mat["L"], dtype=float).ravel()


def count_valid(path: Path) -> int:
    """Entries measured in all three channels, counted from the file's raw doubles."""
    data = np.fromfile(path, dtype="<f8", offset=12).reshape(3, N)
    return int(np.count_nonzero(np.all(data >= 0.0, axis=0)))


# ---------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def ready() -> space.Space:
    """The space and the attribute normalisation, built or loaded once (default cache),
    so that the subprocesses below find them cached."""
    loaded = space.load_space()
    hull.load_normalisation()
    return loaded


@pytest.fixture(scope="module")
def preset_file(tmp_path_factory: pytest.TempPathFactory, ready: space.Space) -> Path:
    """The preset written once by ``brdfedit preset`` (in process)."""
    path = tmp_path_factory.mktemp("info") / f"{NAME}.binary"
    assert cli.main(["preset", NAME, "-o", str(path), "--quiet"]) == 0
    return path


@pytest.fixture(scope="module")
def preset_info(preset_file: Path) -> dict[str, Any]:
    """``brdfedit info PRESET --json`` run as a subprocess."""
    proc = run_cli("info", str(preset_file), "--json")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    data: dict[str, Any] = json.loads(proc.stdout)
    return data


# ------------------------------------------------------------------------ the report


def test_info_json_keys_and_shapes(preset_file: Path, preset_info: dict[str, Any]) -> None:
    assert preset_info["dimensions"] == [90, 90, 180]
    assert preset_info["valid_entries"] == count_valid(preset_file)
    assert preset_info["valid_entries"] == N  # a preset measures every entry
    for key in ("L", "a", "b"):
        values = preset_info[key]
        assert len(values) == 5
        assert all(isinstance(v, float) and math.isfinite(v) for v in values)
    keys = attribute_keys()
    assert len(keys) == 14
    assert list(preset_info["attributes"]) == keys
    assert list(preset_info["attributes_raw"]) == keys


def test_info_attributes_raw_are_the_released_functionals(preset_info: dict[str, Any]) -> None:
    x = np.asarray(preset_info["L"]) / 100.0
    expected = released_functionals(x)
    raw = np.array([preset_info["attributes_raw"][k] for k in attribute_keys()])
    np.testing.assert_allclose(raw, expected, rtol=0, atol=1e-9)


def test_info_attributes_are_normalised_raw(preset_info: dict[str, Any]) -> None:
    keys = attribute_keys()
    raw = np.array([preset_info["attributes_raw"][k] for k in keys])
    normalised = np.array([preset_info["attributes"][k] for k in keys])
    ranges = hull.load_normalisation()
    assert list(ranges.attributes) == keys
    assert np.all(ranges.hi > ranges.lo)
    np.testing.assert_allclose(
        normalised, (raw - ranges.lo) / (ranges.hi - ranges.lo), rtol=0, atol=1e-12
    )
    # A MERL material sits close to its published point, which is inside the hull,
    # where every normalised value is in [0, 1].
    assert np.all(normalised > -0.05) and np.all(normalised < 1.05), normalised


#: Fixed bounds on |L − published L| per component (L units): about a tenth of the
#: published spread (≈ 40 per component), looser for the weaker later components.
L_BOUNDS = np.array([4.0, 2.0, 4.0, 5.0, 10.0])


def test_info_l_close_to_published(preset_info: dict[str, Any], ready: space.Space) -> None:
    ours = np.asarray(preset_info["L"])
    published = published_l(NAME)
    assert np.all(np.abs(ours - published) <= L_BOUNDS), (ours, published)


def test_info_l_close_to_published_second_material(
    tmp_path: Path, ready: space.Space, capsys: pytest.CaptureFixture[str]
) -> None:
    name = "white-diffuse-bball"
    path = tmp_path / "white.binary"
    merl.write(path, nbrdf.preset(name))
    assert cli.main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert np.all(np.abs(np.asarray(info["L"]) - published_l(name)) <= L_BOUNDS)


def test_info_text_output(preset_file: Path, preset_info: dict[str, Any], capsys: Any) -> None:
    assert cli.main(["info", str(preset_file)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    out = captured.out
    assert "valid entries" in out and f"{N:,}" in out
    for value in preset_info["L"]:
        assert f"{value:.3f}" in out
    for key in attribute_keys():
        assert key in out


def test_info_counts_unmeasured_entries(
    preset_file: Path, tmp_path: Path, preset_info: dict[str, Any], capsys: Any
) -> None:
    stored = np.fromfile(preset_file, dtype="<f8", offset=12).reshape(3, *merl.SHAPE)
    rng = np.random.default_rng(7)
    missing = rng.random(merl.SHAPE) < 0.05
    missing[70:, :, :] = True  # and a whole block near grazing half angles
    stored[:, missing] = -1.0
    path = tmp_path / "masked.binary"
    with path.open("wb") as fh:
        fh.write(HEADER)
        fh.write(np.ascontiguousarray(stored, dtype="<f8").tobytes())
    expected = N - int(np.count_nonzero(missing))
    assert count_valid(path) == expected
    assert cli.main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["valid_entries"] == expected
    # Unmeasured entries are left out of the projection, not read as reflectance:
    # the coordinates barely move (reading them as 0 moves L by several units).
    assert np.max(np.abs(np.asarray(info["L"]) - np.asarray(preset_info["L"]))) < 1.0


# ------------------------------------------------------------------ malformed inputs


def _full(values: np.ndarray, header: bytes = HEADER, extra: bytes = b"") -> bytes:
    return header + np.ascontiguousarray(values, dtype="<f8").tobytes() + extra


def _zeros() -> np.ndarray:
    return np.zeros(3 * N)


def _with(index: int, value: float) -> np.ndarray:
    data = _zeros()
    data[index] = value
    return data


MALFORMED: dict[str, Callable[[Path], object]] = {
    "empty": lambda p: p.write_bytes(b""),
    "five_bytes": lambda p: p.write_bytes(HEADER[:5]),
    "header_only": lambda p: p.write_bytes(HEADER),
    "truncated_half": lambda p: p.write_bytes(_full(_zeros())[: 12 + 8 * (3 * N // 2)]),
    "truncated_one_byte": lambda p: p.write_bytes(_full(_zeros())[:-1]),
    "oversized_one_byte": lambda p: p.write_bytes(_full(_zeros(), extra=b"\0")),
    "wrong_header_dims": lambda p: p.write_bytes(
        _full(np.zeros(3 * 90 * 90 * 90), header=np.array([90, 90, 90], "<i4").tobytes())
    ),
    "huge_header_dims": lambda p: p.write_bytes(
        np.array([2**31 - 1] * 3, "<i4").tobytes() + b"\0" * 64
    ),
    "negative_header_dims": lambda p: p.write_bytes(
        _full(_zeros(), header=np.array([-90, 90, 180], "<i4").tobytes())
    ),
    "nan": lambda p: p.write_bytes(_full(_with(12345, math.nan))),
    "inf": lambda p: p.write_bytes(_full(_with(3 * N - 1, math.inf))),
    "minus_inf": lambda p: p.write_bytes(_full(_with(0, -math.inf))),
    "text_file": lambda p: p.write_text("this is not a MERL file\n" * 100),
    "all_unmeasured": lambda p: p.write_bytes(_full(-np.ones(3 * N))),
    "directory": lambda p: p.mkdir(),
    "missing": lambda p: None,
}


@pytest.fixture(scope="module")
def malformed_results(
    tmp_path_factory: pytest.TempPathFactory, ready: space.Space
) -> Iterator[dict[str, tuple[Path, subprocess.CompletedProcess[str]]]]:
    """``brdfedit info FILE`` on every malformed file, a few subprocesses at a time."""
    folder = tmp_path_factory.mktemp("malformed")
    paths = {}
    for case, make in MALFORMED.items():
        path = folder / f"{case}.binary"
        make(path)
        paths[case] = path
    with ThreadPoolExecutor(max_workers=3) as pool:
        futures = {case: pool.submit(run_cli, "info", str(p)) for case, p in paths.items()}
        yield {case: (paths[case], f.result()) for case, f in futures.items()}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_info_malformed_file(
    case: str, malformed_results: dict[str, tuple[Path, subprocess.CompletedProcess[str]]]
) -> None:
    path, proc = malformed_results[case]
    assert_one_line_error(proc, str(path))


def test_info_malformed_json_flag_too(tmp_path: Path, ready: space.Space) -> None:
    path = tmp_path / "empty.binary"
    path.write_bytes(b"")
    assert_one_line_error(run_cli("info", str(path), "--json"), str(path))


def test_info_preset_typo(tmp_path: Path, ready: space.Space) -> None:
    typo = "blue-metalic-paint2"
    assert typo not in nbrdf.list_materials()
    assert_one_line_error(run_cli("info", typo, cwd=tmp_path), typo)


def test_info_preset_name(ready: space.Space, capsys: pytest.CaptureFixture[str]) -> None:
    # A preset name is accepted wherever a file is (evaluated on the fly).
    assert cli.main(["info", NAME, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["name"] == NAME and info["valid_entries"] == N


def test_info_missing_argument(tmp_path: Path) -> None:
    proc = run_cli("info", cwd=tmp_path)
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1 and "Traceback" not in proc.stderr


# ---------------------------------------------------------------------- help, version


def test_info_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["info", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: brdfedit info" in out
    assert "--json" in out and "FILE" in out


def test_version(tmp_path: Path) -> None:
    proc = run_cli("--version", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"brdfedit {importlib.metadata.version('brdfedit')}"
