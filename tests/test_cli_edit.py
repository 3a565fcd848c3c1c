"""Tests of ``brdfedit edit`` (issue 3, point 7 and its "Done when" list).

Successful edits run in process through :func:`brdfedit.cli.main` (the space stays
loaded); the headline preset edit and every error case run as real subprocesses, to see
exactly what a user sees. Independent expectations: the hull is rebuilt here with scipy
from the presets' points, the colour of a saved file is its cosine-weighted
albedo integrated here from the table and turned into CIELab with colour-science.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import warnings
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from brdfedit import cli, hull, merl, space
from brdfedit.commands.edit import parse_ab, parse_set
from brdfedit.errors import InputError
from cli_helpers import run_cli

NAME = "blue-metallic-paint2"
N = 90 * 90 * 180
HEADER = np.array([90, 90, 180], dtype="<i4").tobytes()
# The solver's tolerance on targets and held attributes (issue 3).
TOL = 0.01


# ----------------------------------------------------------------------------- helpers


def main_json(*args: str) -> dict[str, Any]:
    """Run ``brdfedit ARGS --json`` in process; return the parsed JSON."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main([*args, "--json"])
    assert status == 0, err.getvalue()
    assert err.getvalue() == ""
    data: dict[str, Any] = json.loads(out.getvalue())
    return data


def info(path: Path) -> dict[str, Any]:
    """``brdfedit info PATH --json``, in process."""
    return main_json("info", str(path))


def stored_of(path: Path) -> np.ndarray:
    """A MERL file's stored doubles, (3, 90, 90, 180), read with plain numpy."""
    return np.fromfile(path, dtype="<f8", offset=12).reshape(3, *merl.SHAPE)


def write_raw(path: Path, stored: np.ndarray) -> None:
    with path.open("wb") as fh:
        fh.write(HEADER)
        fh.write(np.ascontiguousarray(stored, dtype="<f8").tobytes())


def merl_hull_facets() -> tuple[np.ndarray, np.ndarray]:
    """Facet normals and offsets (n·x + d ≤ 0 inside) of the MERL hull, built here with
    Qhull from the 100 presets' points x = L/100 (issue 8: our own projections of the
    presets; test_hull checks those points against opening the presets)."""
    names, points = hull.merl_coordinates()
    assert len(names) == 100
    equations = ConvexHull(points).equations
    return equations[:, :-1], equations[:, -1]


def inside_merl_hull(x: np.ndarray, tol: float = 1e-9) -> bool:
    normals, offsets = merl_hull_facets()
    return bool(np.all(normals @ x + offsets <= tol))


def _bin_measure() -> np.ndarray:
    """Per-bin weight of (1/π)∫∫ · cosθi cosθo dωi dωo over the MERL grid.

    dωi dωo = 4 cosθd sinθh sinθd dθh dφh dθd dφd; φh integrates to 2π (isotropy) and
    the folded φd ∈ [0, π) counts twice (reciprocity). Midpoint rule on each bin (θh
    bins are quadratic in the index), cosines at the bin centre.
    """
    i = np.arange(merl.N_THETA_H, dtype=float)
    th_lo = (i / 90.0) ** 2 * (np.pi / 2)
    th_hi = ((i + 1) / 90.0) ** 2 * (np.pi / 2)
    th = 0.5 * (th_lo + th_hi)
    step = np.pi / 180.0
    td = (np.arange(90) + 0.5) * step
    pd = (np.arange(180) + 0.5) * step
    TH, TD, PD = np.meshgrid(th, td, pd, indexing="ij")
    # z of wi and wo for half angle θh (φh = 0) and difference angles (θd, φd).
    cos_i = np.cos(TD) * np.cos(TH) - np.sin(TD) * np.cos(PD) * np.sin(TH)
    cos_o = np.cos(TD) * np.cos(TH) + np.sin(TD) * np.cos(PD) * np.sin(TH)
    cosines = np.where((cos_i > 0) & (cos_o > 0), cos_i * cos_o, 0.0)
    d_omega = 4.0 * np.cos(TD) * np.sin(TH) * np.sin(TD) * (th_hi - th_lo)[:, None, None]
    return cosines * d_omega * step * step * (2.0 * np.pi) * 2.0 / np.pi


def albedo(stored: np.ndarray) -> np.ndarray:
    """Cosine-weighted hemispherical albedo per channel (linear RGB) of stored values;
    a Lambertian ρ = A/π gives A. Unmeasured entries count as 0."""
    rho = stored * (merl.SCALE[:, None, None, None])
    rho = np.where(np.all(stored >= 0, axis=0)[None], rho, 0.0)
    return np.einsum("cijk,ijk->c", rho, _bin_measure())


def albedo_lab(stored: np.ndarray) -> np.ndarray:
    """CIELab (D65) of the albedo colour: linear sRGB → XYZ → L*a*b* (colour-science)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour-science warns that matplotlib is absent
        import colour
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    xyz = srgb.matrix_RGB_to_XYZ @ albedo(stored)
    return np.asarray(colour.XYZ_to_Lab(xyz, srgb.whitepoint), dtype=float)


# ---------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def ready() -> space.Space:
    """The space and the attribute normalisation, built or loaded once (default cache)."""
    loaded = space.load_space()
    hull.load_normalisation()
    return loaded


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("edit")


@pytest.fixture(scope="module")
def preset_file(folder: Path, ready: space.Space) -> Path:
    """The preset written once by ``brdfedit preset`` (in process)."""
    path = folder / f"{NAME}.binary"
    assert cli.main(["preset", NAME, "-o", str(path), "--quiet"]) == 0
    return path


@pytest.fixture(scope="module")
def before(preset_file: Path) -> dict[str, Any]:
    return info(preset_file)


@pytest.fixture(scope="module")
def masked_file(folder: Path, preset_file: Path) -> Path:
    """The preset with some entries unmeasured (−1 in every channel)."""
    stored = stored_of(preset_file).copy()
    missing = np.random.default_rng(3).random(merl.SHAPE) < 0.03
    missing[80:, :20, :] = True
    stored[:, missing] = -1.0
    path = folder / "masked.binary"
    write_raw(path, stored)
    return path


# ------------------------------------------------------------------- attribute edits


@pytest.fixture(scope="module")
def metallic_edit(folder: Path, ready: space.Space) -> tuple[Path, dict[str, Any]]:
    """``brdfedit edit blue-metallic-paint2 -o OUT --set metallic=0.3 --json`` (subprocess,
    the preset given by name)."""
    out = folder / "metallic.binary"
    proc = run_cli("edit", NAME, "-o", str(out), "--set", "metallic=0.3", "--json")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    return out, json.loads(proc.stdout)


def test_metallic_target(metallic_edit: tuple[Path, dict[str, Any]]) -> None:
    out, report = metallic_edit
    value = report["after"]["attributes"]["metallic"]
    assert report["before"]["attributes"]["metallic"] > 0.3 + TOL  # it has to move
    # metallic = 0.3 is reachable from this preset (the solver tests): it must be reached.
    assert report["reached"]["metallic"] is True, report["message"]
    assert abs(value - 0.3) <= TOL
    assert report["inside_hull"] is True
    assert inside_merl_hull(np.asarray(report["after"]["L"]) / 100.0)
    assert report["targets"] == {"metallic": 0.3}
    assert report["solve_ms"] > 0
    assert report["colour"] == "keep" and report["others"] == "free"
    # Flagged when the change lies inside the value's own 90 % interval (half its width).
    lo, hi = report["before"]["attribute_intervals"]["metallic"]
    change = abs(value - report["before"]["attributes"]["metallic"])
    assert report["within_uncertainty"] == {"metallic": change <= 0.5 * (hi - lo)}
    assert out.is_file()


def test_metallic_edit_keeps_the_colour_on_the_saved_file(
    metallic_edit: tuple[Path, dict[str, Any]],
) -> None:
    # The albedo's a*, b* (CIELab of the cosine-weighted mean reflectance) of the file
    # written, read back from disk, against the input's: within ΔE 1 (issue 20). The
    # coordinates' own a and b had to move for that (the colour depends on L too).
    from brdfedit.material import Material

    out, report = metallic_edit
    before = Material.open(NAME).colour()
    after = Material.open(out).colour()
    assert math.hypot(*(after[1:] - before[1:])) <= 1.0, (before, after)
    assert report["after"]["a"] != report["before"]["a"]
    assert report["colour_delta_e"] <= 0.05


def test_others_still_moves_the_others_less(
    folder: Path, metallic_edit: tuple[Path, dict[str, Any]]
) -> None:
    # The same edit with --others still: reached as well, and the other 13 attributes'
    # squared change (what still minimises) no larger than the free edit's.
    _, free = metallic_edit
    out = folder / "metallic-still.binary"
    proc = run_cli("edit", NAME, "-o", str(out), "--set", "metallic=0.3", "--others", "still")
    assert proc.returncode == 0, proc.stderr
    assert "others (still): largest change" in proc.stdout
    still = info(out)
    before = free["before"]["attributes"]

    def cost(after: dict[str, float]) -> float:
        return sum((after[k] - before[k]) ** 2 for k in before if k != "metallic")

    assert abs(still["attributes"]["metallic"] - 0.3) <= TOL
    assert cost(still["attributes"]) <= cost(free["after"]["attributes"]) + 1e-4
    assert free["others"] == "free" and set(free["others_moved"]) == set(before) - {"metallic"}


def test_colour_follow_leaves_a_and_b(folder: Path, ready: space.Space) -> None:
    out = folder / "metallic-follow.binary"
    args = ("--set", "metallic=0.3", "--colour", "follow", "--json")
    proc = run_cli("edit", NAME, "-o", str(out), *args)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    # Attribute edits leave the coordinates' a and b alone with --colour follow; the
    # report is the saved file's read-back (issue 19), a and b within its projection's
    # noise.
    np.testing.assert_allclose(report["after"]["a"], report["before"]["a"], rtol=0, atol=1e-3)
    np.testing.assert_allclose(report["after"]["b"], report["before"]["b"], rtol=0, atol=1e-3)
    assert report["colour_delta_e"] is None


def test_metallic_saved_file_shows_same_attributes(
    metallic_edit: tuple[Path, dict[str, Any]],
) -> None:
    out, report = metallic_edit
    saved = info(out)
    assert saved["valid_entries"] == N
    for key, value in report["after"]["attributes"].items():
        assert abs(saved["attributes"][key] - value) <= TOL, key


def test_glossy_with_bright_held(preset_file: Path, folder: Path, before: dict[str, Any]) -> None:
    out = folder / "glossy-held.binary"
    report = main_json(
        "edit", str(preset_file), "-o", str(out), "--set", "glossy=0.2", "--hold", "bright"
    )
    start, end = report["before"]["attributes"], report["after"]["attributes"]
    assert start == before["attributes"]
    assert start["glossy"] > 0.2 + TOL
    assert end["glossy"] < start["glossy"]
    assert report["reached"]["glossy"]
    assert abs(end["glossy"] - 0.2) <= TOL
    assert abs(end["bright"] - start["bright"]) <= TOL
    assert report["hold"] == ["bright"]
    assert report["inside_hull"] is True
    assert inside_merl_hull(np.asarray(report["after"]["L"]) / 100.0)
    saved = info(out)
    assert abs(saved["attributes"]["bright"] - start["bright"]) <= TOL
    assert abs(saved["attributes"]["glossy"] - 0.2) <= TOL


@pytest.mark.parametrize(("setting", "attribute", "delta"), [
    ("glossy=-0.1", "glossy", -0.1),
    ("bright=+0.05", "bright", 0.05),
])  # fmt: skip
def test_relative_targets(
    setting: str,
    attribute: str,
    delta: float,
    preset_file: Path,
    folder: Path,
    before: dict[str, Any],
) -> None:
    out = folder / f"relative-{attribute}.binary"
    report = main_json("edit", str(preset_file), "-o", str(out), "--set", setting)
    start = before["attributes"][attribute]
    assert report["targets"][attribute] == pytest.approx(start + delta, abs=1e-12)
    assert report["reached"][attribute]
    assert abs(report["after"]["attributes"][attribute] - (start + delta)) <= TOL


def test_minus_value_is_a_relative_change(
    preset_file: Path, folder: Path, before: dict[str, Any]
) -> None:
    # By the documented grammar, ATTR=-0.2 is a change of -0.2, not a target of -0.2.
    start = before["attributes"]["metallic"]
    assert start - 0.2 >= 0.0
    out = folder / "minus.binary"
    report = main_json("edit", str(preset_file), "-o", str(out), "--set", "metallic=-0.2")
    assert report["targets"]["metallic"] == pytest.approx(start - 0.2, abs=1e-12)


def test_text_report(preset_file: Path, folder: Path, capsys: Any) -> None:
    out = folder / "text.binary"
    args = ["edit", str(preset_file), "-o", str(out), "--set", "glossy=0.5", "--hold", "hard"]
    assert cli.main(args) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    lines = captured.out.splitlines()
    assert any(line.startswith("glossy") and "target 0.500" in line for line in lines)
    assert any(line.startswith("hard") and "(held)" in line for line in lines)
    assert lines[-1] == f"wrote {out}"
    assert out.is_file()


# ---------------------------------------------------------------- lossless unedited


def test_no_targets_writes_the_input_back(masked_file: Path, folder: Path) -> None:
    out = folder / "unedited.binary"
    report = main_json("edit", str(masked_file), "-o", str(out))
    assert report["reached"] == {} and report["targets"] == {}
    assert report["inside_hull"] is True
    assert report["after"]["L"] == report["before"]["L"]
    src, dst = stored_of(masked_file), stored_of(out)
    valid = np.all(src >= 0, axis=0)
    assert 0 < np.count_nonzero(valid) < N
    # Unmeasured entries stay unmeasured; measured ones come back (in fact bit for bit).
    assert np.all(np.any(dst < 0, axis=0) == ~valid)
    rel = np.abs(dst[:, valid] - src[:, valid]) / np.maximum(np.abs(src[:, valid]), 1e-300)
    assert float(rel.max()) <= 1e-6
    assert out.read_bytes() == masked_file.read_bytes()
    assert report["after"]["valid_entries"] == int(np.count_nonzero(valid))


# ------------------------------------------------------------------------- colour


def test_albedo_integral_of_a_lambertian_table() -> None:
    # Our quadrature: ρ = A/π must integrate to A.
    target = np.array([0.2, 0.5, 0.8])
    stored = np.broadcast_to((target / np.pi / merl.SCALE)[:, None, None, None], (3, *merl.SHAPE))
    np.testing.assert_allclose(albedo(stored), target, rtol=2e-3)


@pytest.fixture(scope="module")
def ab_edit(preset_file: Path, folder: Path) -> tuple[Path, dict[str, Any]]:
    out = folder / "redder.binary"
    return out, main_json("edit", str(preset_file), "-o", str(out), "--ab", "10,0")


def test_ab_makes_redder(preset_file: Path, ab_edit: tuple[Path, dict[str, Any]]) -> None:
    out, report = ab_edit
    lab_in = albedo_lab(stored_of(preset_file))
    lab_out = albedo_lab(stored_of(out))
    assert lab_out[1] - lab_in[1] == pytest.approx(10.0, abs=1.5)
    assert abs(lab_out[2] - lab_in[2]) <= 1.5
    # A colour edit leaves the coordinates' L alone; the report is the saved file's
    # read-back (issue 19), whose L and attributes move within the read-back check.
    saved = info(out)
    np.testing.assert_allclose(report["after"]["L"], saved["L"], rtol=0, atol=1e-6)
    for key, value in report["before"]["attributes"].items():
        assert abs(report["after"]["attributes"][key] - saved["attributes"][key]) <= 1e-6, key
        assert abs(report["after"]["attributes"][key] - value) <= TOL, key
    assert report["after"]["a"] != report["before"]["a"]


def test_ab_saved_file_keeps_l_and_attributes(ab_edit: tuple[Path, dict[str, Any]]) -> None:
    out, report = ab_edit
    saved = info(out)
    assert np.max(np.abs(np.subtract(saved["L"], report["before"]["L"]))) <= 1.0
    for key, value in report["before"]["attributes"].items():
        assert abs(saved["attributes"][key] - value) <= TOL, key


def test_chroma_zero_makes_grey(preset_file: Path, folder: Path) -> None:
    out = folder / "grey.binary"
    report = main_json("edit", str(preset_file), "-o", str(out), "--chroma", "0")
    # The report is the file's read-back (issue 19): a and b near 0, not the state's 0.
    saved = info(out)
    for key in ("L", "a", "b"):
        np.testing.assert_allclose(report["after"][key], saved[key], rtol=0, atol=1e-6)
    lab_in = albedo_lab(stored_of(preset_file))
    assert math.hypot(lab_in[1], lab_in[2]) > 5.0  # a blue paint: there is colour to remove
    lab_out = albedo_lab(stored_of(out))
    assert abs(lab_out[1]) <= 1.0 and abs(lab_out[2]) <= 1.0, lab_out


@pytest.mark.parametrize("scale", [0.5, 2.0])
def test_chroma_scales_the_albedo_chroma_by_its_factor(
    preset_file: Path, folder: Path, scale: float
) -> None:
    # The saved file's albedo, integrated here, has `scale` times the input's C*
    # (multiplying the components' a and b by `scale` alone gave 1.76x for 2x).
    out = folder / f"chroma-{scale:g}.binary"
    main_json("edit", str(preset_file), "-o", str(out), "--chroma", str(scale), "--force")
    lab_in = albedo_lab(stored_of(preset_file))
    lab_out = albedo_lab(stored_of(out))
    ratio = math.hypot(lab_out[1], lab_out[2]) / math.hypot(lab_in[1], lab_in[2])
    assert ratio == pytest.approx(scale, rel=0.01)


def test_ab_negative_shift(preset_file: Path, folder: Path) -> None:
    out = folder / "greener.binary"
    proc = run_cli("edit", str(preset_file), "-o", str(out), "--ab", "-5,0")
    assert proc.returncode == 0, proc.stderr
    # a* of the albedo (integrated here, CIELab by colour-science) moved by about -5.
    lab_in = albedo_lab(stored_of(preset_file))
    lab_out = albedo_lab(stored_of(out))
    assert lab_out[1] - lab_in[1] == pytest.approx(-5.0, abs=1.0)
    assert abs(lab_out[2] - lab_in[2]) <= 1.0


def test_several_attributes_held_at_once(
    preset_file: Path, folder: Path, before: dict[str, Any]
) -> None:
    out = folder / "held-three.binary"
    held = ["bright", "rough", "plastic"]
    start = before["attributes"]
    report = main_json(
        "edit", str(preset_file), "-o", str(out), "--set", f"glossy={start['glossy'] - 0.1}",
        *[item for name in held for item in ("--hold", name)],
    )  # fmt: skip
    saved = info(out)
    for name in held:  # no drift on any of them, in the report or in the file
        assert abs(report["after"]["attributes"][name] - start[name]) <= TOL, name
        assert abs(saved["attributes"][name] - start[name]) <= TOL, name
    if report["reached"]["glossy"]:
        assert abs(saved["attributes"]["glossy"] - (start["glossy"] - 0.1)) <= TOL
    else:
        assert "glossy" in report["message"]


def test_edited_file_with_unmeasured_entries(masked_file: Path, folder: Path) -> None:
    out = folder / "masked-edited.binary"
    start = info(masked_file)["attributes"]["glossy"]
    report = main_json("edit", str(masked_file), "-o", str(out), "--set", f"glossy={start - 0.1}")
    src, dst = stored_of(masked_file), stored_of(out)
    measured = np.all(src >= 0, axis=0)
    # Unmeasured entries stay unmeasured; measured ones are edited, never made negative.
    assert np.array_equal(np.all(dst >= 0, axis=0), measured)
    assert np.all(dst[:, ~measured] == -1.0)
    assert not np.array_equal(dst[:, measured], src[:, measured])
    saved = info(out)
    assert saved["valid_entries"] == int(np.count_nonzero(measured))
    for key, value in report["after"]["attributes"].items():
        assert abs(saved["attributes"][key] - value) <= TOL, key


# ------------------------------------------------------------------------- errors


@dataclass(frozen=True)
class ErrorCase:
    """An ``edit`` call that must fail: its arguments after ``IN -o OUT``, the text its
    message must contain, whether OUT exists before (then ``--force`` is added unless
    ``force`` is False) and which input to use."""

    args: tuple[str, ...]
    says: str
    existing: bool = False
    force: bool = True
    source: str = "preset"  # or "empty", "missing", "typo"


ERRORS: dict[str, ErrorCase] = {
    # Checked once the input is projected (a change needs the current value).
    "target_above_one": ErrorCase(("--set", "metallic=1.5"), "metallic"),
    "relative_overflow": ErrorCase(("--set", "metallic=+0.5"), "metallic", True),
    "relative_underflow": ErrorCase(("--set", "fabric=-0.5"), "fabric"),
    "target_nan": ErrorCase(("--set", "metallic=nan"), "metallic", True),
    "unknown_attribute": ErrorCase(("--set", "shiny=0.5"), "shiny", True),
    "unknown_held": ErrorCase(("--set", "glossy=0.2", "--hold", "shiny"), "shiny"),
    "held_also_set": ErrorCase(("--set", "glossy=0.2", "--hold", "glossy"), "glossy", True),
    # Checked before the space loads.
    "malformed_input": ErrorCase(("--set", "glossy=0.2"), "empty.binary", source="empty"),
    "malformed_input_existing": ErrorCase((), "empty.binary", True, source="empty"),
    "missing_input": ErrorCase((), "missing.binary", source="missing"),
    "preset_typo": ErrorCase((), "blue-metalic-paint2", True, source="typo"),
    "output_exists": ErrorCase(("--set", "glossy=0.5"), "out.binary", True, force=False),
    "output_exists_no_edit": ErrorCase((), "out.binary", True, force=False),
    "output_folder_missing": ErrorCase((), "no-such-folder", source="preset-nofolder"),
    "ab_one_number": ErrorCase(("--ab", "10"), "--ab"),
    "ab_not_numbers": ErrorCase(("--ab", "a,b"), "--ab", True),
    "ab_three_numbers": ErrorCase(("--ab", "1,2,3"), "--ab"),
    "ab_nan": ErrorCase(("--ab", "nan,0"), "--ab", True),
    "chroma_negative": ErrorCase(("--chroma=-1",), "chroma"),
    "chroma_nan": ErrorCase(("--chroma", "nan"), "chroma", True),
}

EXISTING = b"an existing output file\n"


def _run_error_case(
    case: ErrorCase, root: Path, preset_file: Path, empty: Path
) -> tuple[subprocess.CompletedProcess[str], Path, list[str], list[str]]:
    root.mkdir()
    out = root / "out.binary"
    source = {
        "preset": str(preset_file),
        "preset-nofolder": str(preset_file),
        "empty": str(empty),
        "missing": str(root.parent / "missing.binary"),
        "typo": "blue-metalic-paint2",
    }[case.source]
    if case.source == "preset-nofolder":
        out = root / "no-such-folder" / "out.binary"
    if case.existing:
        out.write_bytes(EXISTING)
    listing_before = sorted(p.name for p in root.iterdir())
    args = ["edit", source, "-o", str(out), *case.args]
    if case.existing and case.force:
        args.append("--force")
    proc = run_cli(*args, cwd=root)
    listing_after = sorted(p.name for p in root.iterdir())
    return proc, out, listing_before, listing_after


@pytest.fixture(scope="module")
def error_results(
    tmp_path_factory: pytest.TempPathFactory, preset_file: Path, ready: space.Space
) -> Iterator[dict[str, tuple[subprocess.CompletedProcess[str], Path, list[str], list[str]]]]:
    """Every error case, run a few subprocesses at a time."""
    base = tmp_path_factory.mktemp("edit-errors")
    empty = base / "empty.binary"
    empty.write_bytes(b"")
    with ThreadPoolExecutor(max_workers=3) as pool:
        futures = {
            name: pool.submit(_run_error_case, case, base / name, preset_file, empty)
            for name, case in ERRORS.items()
        }
        yield {name: f.result() for name, f in futures.items()}


@pytest.mark.parametrize("name", list(ERRORS))
def test_edit_error(
    name: str,
    error_results: dict[str, tuple[subprocess.CompletedProcess[str], Path, list[str], list[str]]],
    before: dict[str, Any],
) -> None:
    case = ERRORS[name]
    proc, out, listing_before, listing_after = error_results[name]
    if name == "relative_overflow":
        assert before["attributes"]["metallic"] + 0.5 > 1.0  # the premise of the case
    if name == "relative_underflow":
        assert before["attributes"]["fabric"] - 0.5 < 0.0
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert case.says in lines[0], lines[0]
    assert proc.stdout == ""
    # Nothing written: no output, no temporary file left, an existing output untouched.
    assert listing_after == listing_before
    if case.existing:
        assert out.read_bytes() == EXISTING
    else:
        assert not out.exists()


@pytest.mark.parametrize(
    "text", ["metallic", "metallic=", "=0.3", "metallic=abc", "metallic=inf", "metallic=0x1"]
)
def test_parse_set_rejects(text: str) -> None:
    with pytest.raises(InputError, match="--set"):
        parse_set(text)


@pytest.mark.parametrize(("text", "expected"), [
    ("metallic=0.3", ("metallic", 0.3, False)),
    (" glossy = 1 ", ("glossy", 1.0, False)),
    ("glossy=-0.1", ("glossy", -0.1, True)),
    ("bright=+0.05", ("bright", 0.05, True)),
])  # fmt: skip
def test_parse_set(text: str, expected: tuple[str, float, bool]) -> None:
    assert parse_set(text) == expected


@pytest.mark.parametrize("text", ["10", "a,b", "1,2,3", "1,", ",", "nan,0", "0,inf"])
def test_parse_ab_rejects(text: str) -> None:
    with pytest.raises(InputError, match="--ab"):
        parse_ab(text)


def test_parse_ab() -> None:
    assert parse_ab("10,0") == (10.0, 0.0)
    assert parse_ab("-5, 2.5") == (-5.0, 2.5)


def test_edit_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["edit", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: brdfedit edit" in out
    for option in ("--set", "--hold", "--ab", "--chroma", "--json", "--force", "-o"):
        assert option in out
