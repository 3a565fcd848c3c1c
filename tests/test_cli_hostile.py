"""Hostile input, round three (issue 23): each item of its list, at its cause.

Every refusal is one line on stderr naming the option or file and what is wrong,
exit 2, before any work and without a partial output.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from brdfedit import config, merl, space
from brdfedit.commands import _apps
from brdfedit.render import lambertian_table
from cli_helpers import one_line, run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")


# ------------------------------------------------------------ functionals report


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--seed", "-1"), "--seed -1"),
        (("--seed", "4294967296"), "--seed 4294967296"),
        (("--folds", "0"), "--folds 0"),
        (("--folds", "1"), "--folds 1"),
        (("--folds", "-3"), "--folds -3"),
    ],
)
def test_functionals_report_options_named(args: tuple[str, ...], needle: str) -> None:
    status, out, err = run_main("functionals", "report", *args)
    one_line(status, err, needle)
    assert out == ""


def test_functionals_report_too_many_folds_named() -> None:
    status, _, err = run_main("functionals", "report", "--folds", "100000")
    one_line(status, err, "--folds 100000", "folds must be in 2..")


# ------------------------------------------------------------ tampered space caches


@pytest.fixture(scope="module")
def saved_space() -> dict[str, np.ndarray]:
    """The arrays of the cached space, as :meth:`brdfedit.space.Space.save` wrote them."""
    space.load_space()
    path = config.cache_dir() / f"space-{space.space_cache_key()}.npz"
    with np.load(path) as data:
        return {name: np.array(data[name]) for name in data.files}


def _tamper(arrays: dict[str, np.ndarray], kind: str) -> dict[str, np.ndarray]:
    out = dict(arrays)
    if kind == "align_matrix 4x4":
        out["align_matrix"] = np.eye(4)
    elif kind == "NaN in basis":
        out["basis"] = out["basis"].copy()
        out["basis"][123, 2] = np.nan
    elif kind == "Inf in median":
        out["median"] = out["median"].copy()
        out["median"][7] = np.inf
    elif kind == "integer weights":
        out["weights"] = out["weights"].astype(np.int64)
    elif kind == "zero weights":
        out["weights"] = np.zeros_like(out["weights"])
    elif kind == "short mean":
        out["mean"] = out["mean"][:-1]
    elif kind == "mask too short":
        out["mask"] = out["mask"][:100]
    elif kind == "basis 1-d":
        out["basis"] = out["basis"][:, 0]
    elif kind == "meta not JSON":
        out["meta"] = np.frombuffer(b"\xff\xfe{", np.uint8)
    elif kind == "meta a list":
        out["meta"] = np.frombuffer(b"[1, 2]", np.uint8)
    elif kind == "names do not match":
        meta = json.loads(bytes(out["meta"]).decode())
        meta["names"] = meta["names"][:3]
        out["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    elif kind == "singular align_matrix":
        out["align_matrix"] = np.zeros_like(out["align_matrix"])
    else:
        raise AssertionError(kind)
    return out


TAMPERS = ["align_matrix 4x4", "NaN in basis", "Inf in median", "integer weights",
           "zero weights", "short mean", "mask too short", "basis 1-d", "meta not JSON",
           "meta a list", "names do not match", "singular align_matrix"]  # fmt: skip


def test_intact_space_cache_loads(saved_space: dict[str, np.ndarray], tmp_path: Path) -> None:
    # The control: the same arrays, saved again untouched, are a space.
    path = tmp_path / "space.npz"
    np.savez(path, **saved_space)
    loaded = space._load_cached_file(path)
    assert loaded is not None
    assert loaded.basis.shape == saved_space["basis"].shape


@pytest.mark.parametrize("kind", TAMPERS)
def test_tampered_space_cache_is_rebuilt_not_used(
    saved_space: dict[str, np.ndarray], tmp_path: Path, kind: str
) -> None:
    # It loaded before: a 4x4 align_matrix was a ValueError traceback at the first
    # projection, a NaN in the basis made `info --json` print null everywhere, exit 0.
    path = tmp_path / "space.npz"
    np.savez(path, **_tamper(saved_space, kind))
    assert space._load_cached_file(path) is None


# ------------------------------------------------------------------ strip sizes


def test_strip_shape_is_what_compose_strip_makes() -> None:
    frames = [[np.zeros((9, 7, 3), np.uint8)] * 4] * 2
    labels = [["a"] * 4] * 2
    for titles in (None, ["x", "y"]):
        strip = _apps.compose_strip(frames, labels, titles)
        width, height = _apps.strip_shape((7, 9), 4, rows=2, titles=titles is not None)
        assert strip.shape[:2] == (height, width)


@pytest.mark.parametrize(
    ("command", "size", "steps", "suffix", "needle"),
    [
        ("sweep", "8192", "64", ".png", "more than 268,435,456"),
        ("sweep", "1008", "64", ".jpg", "a JPEG side is at most 65500"),
        ("interpolate", "4096x8192", "8", ".png", "more than 268,435,456"),
    ],
)
def test_oversized_strip_refused_before_the_work(
    tmp_path: Path, command: str, size: str, steps: str, suffix: str, needle: str
) -> None:
    # Both ran: 7.8 GB after 60 s for the first, a JPEG error after 42 s for the second.
    out = tmp_path / f"strip{suffix}"
    inputs = ["gray-plastic"] if command == "sweep" else ["gray-plastic", "chrome"]
    extra = ["--attr", "glossy", "--to", "0.5"] if command == "sweep" else []
    status, _, err = run_main(command, *inputs, *extra, "--size", size, "--steps", steps,
                              "--env", "none", "-o", str(out))  # fmt: skip
    one_line(status, err, f"-o {out}", needle)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ empty values


@pytest.fixture(scope="module")
def lambert_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("in") / "lambert.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(lambertian_table((0.5, 0.4, 0.3))))
    return path


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("edit", "IN", "--ab", "", "-o", "OUT"), "--ab: empty value"),
        (("similar", "IN", "--by", ""), "--by: empty value"),
        (("similar", "IN", "--by", ","), "--by ','"),
        (("similar", "IN", "--by", "glossy,"), "--by 'glossy,'"),
        (("analysis", "--attrs", ""), "--attrs: empty value"),
        (("analysis", "--attrs", ",,"), "--attrs ',,'"),
        (("gamut", "IN", "--keep", "", "-o", "OUT"), "--keep: empty value"),
        (("gamut", "IN", "--keep", ",,", "-o", "OUT"), "--keep ,,"),
        (("gamut", "IN", "--keep", "glossy", "--keep", ",", "-o", "OUT"), "--keep ,"),
        (("info", ""), "FILE: empty value"),
        (("render", "IN", "-o", "OUT.png", "--env", ""), "--env: empty value"),
        (("render", "IN", "-o", "OUT.png", "--mesh", ""), "--mesh: empty value"),
        (("--datasets", "", "info", "IN"), "--datasets: empty value"),
        (("--cache", "", "info", "IN"), "--cache: empty value"),
    ],
)
def test_empty_values_are_refused(
    tmp_path: Path, lambert_file: Path, args: tuple[str, ...], needle: str
) -> None:
    # Each passed silently: no shift, every attribute compared or kept, "." as a file.
    out = tmp_path / "out.binary"
    argv = [
        str(lambert_file) if a == "IN" else str(out) if a == "OUT" else
        str(tmp_path / "out.png") if a == "OUT.png" else a
        for a in args
    ]  # fmt: skip
    status, stdout, err = run_main(*argv)
    one_line(status, err, needle)
    assert stdout == "" and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("option", "value"), [("--by", "shiny"), ("--attrs", "shiny"), ("--by", "glossy,glossy")]
)
def test_attribute_lists_name_the_option(lambert_file: Path, option: str, value: str) -> None:
    args = ("similar", str(lambert_file)) if option == "--by" else ("analysis",)
    status, _, err = run_main(*args, option, value)
    one_line(status, err, f"{option} {value!r}: ")


# ---------------------------------------------- outputs checked before the work


@pytest.mark.parametrize("command", ["edit", "gamut", "preset"])
def test_unwritable_output_folder_refused_before_the_work(
    tmp_path: Path, lambert_file: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    # Tests may run as root, where only a read-only mount refuses a write: access() is
    # faked for the folder. They did the work first (and, as root, wrote the file).
    folder = tmp_path / "locked"
    folder.mkdir()
    real = os.access
    monkeypatch.setattr(
        os, "access", lambda p, m, **kw: False if Path(p) == folder else real(p, m, **kw)
    )
    out = folder / "out.binary"
    argv = {
        "edit": ["edit", str(lambert_file), "--set", "glossy=0.5", "-o", str(out)],
        "gamut": ["gamut", str(lambert_file), "--nearest", "-o", str(out)],
        "preset": ["preset", "gray-plastic", "-o", str(out), "--quiet"],
    }[command]
    status, _, err = run_main(*argv)
    one_line(status, err, f"-o {out}: cannot write there: folder {folder} is not writable")
    assert list(folder.iterdir()) == []


# ------------------------------------------------------------------------ meshes


def _binary_stl(header: bytes) -> bytes:
    triangle = np.zeros(12, "<f4")
    triangle[3:] = [0, 0, 0, 1, 0, 0, 0, 1, 0]
    return header.ljust(80, b"\0") + np.array([1], "<u4").tobytes() + triangle.tobytes() + b"\0\0"


def test_binary_stl_with_a_non_utf8_header_loads(tmp_path: Path) -> None:
    # The control of the next test: a well-formed binary STL whose free-text header is
    # not UTF-8 loads (the retry with a blank header must not break what trimesh reads).
    from brdfedit.render.meshes import load_mesh

    path = tmp_path / "tri.stl"
    path.write_bytes(_binary_stl(b"\xff\xfe made by a tool in latin-1 \xe9"))
    mesh = load_mesh(path)
    assert mesh.triangles.shape == (1, 3)
    assert sorted(map(tuple, mesh.positions.round(6).tolist())) == sorted(
        map(tuple, load_mesh_reference(path).tolist())
    )


def load_mesh_reference(path: Path) -> np.ndarray:
    """The triangle's corners read straight from the file, centred and scaled as
    :func:`brdfedit.render.meshes.load_mesh` documents (bounding box centre, radius 1)."""
    corners = np.frombuffer(path.read_bytes()[84 + 12 : 84 + 48], "<f4").reshape(3, 3)
    centred = corners - 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    return np.round(centred / np.sqrt((centred**2).sum(axis=1)).max(), 6)


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"solid x\nfacet garbage\n", "no triangles"),
        (b"\xff" * 84, "cannot read mesh"),
    ],
)
def test_malformed_stl_is_one_line(
    tmp_path: Path, lambert_file: Path, content: bytes, needle: str
) -> None:
    # trimesh guesses the encoding of text that is not UTF-8 with charset_normalizer,
    # not a dependency: "cannot read mesh (ModuleNotFoundError: No module named ...)".
    path = tmp_path / "bad.stl"
    path.write_bytes(content)
    status, _, err = run_main("render", str(lambert_file), "-o", str(tmp_path / "x.png"),
                              "--mesh", str(path), "--env", "none")  # fmt: skip
    line = one_line(status, err, f"{path}: ", needle)
    assert "ModuleNotFoundError" not in line


def test_mesh_beyond_float_range_is_refused_without_warnings(
    tmp_path: Path, lambert_file: Path
) -> None:
    # Eight RuntimeWarnings, exit 0, and no object in the picture.
    path = tmp_path / "huge.obj"
    path.write_text("v 1e308 1e308 1e308\nv -1e308 1e308 0\nv 0 -1e308 1e308\nf 1 2 3\n")
    status, _, err = run_main("render", str(lambert_file), "-o", str(tmp_path / "x.png"),
                              "--mesh", str(path), "--env", "none")  # fmt: skip
    one_line(status, err, f"{path}: vertex coordinates up to 1e+308", "at most 1e+30")
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("kind", ["folder", "fifo", "device"])
def test_mesh_that_is_not_a_file_is_named(tmp_path: Path, lambert_file: Path, kind: str) -> None:
    # "mesh file not found", although something is there.
    path = {"folder": tmp_path / "m.obj", "fifo": tmp_path / "m.obj", "device": Path(os.devnull)}
    target = path[kind]
    if kind == "folder":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)
    status, _, err = run_main("render", str(lambert_file), "-o", str(tmp_path / "x.png"),
                              "--mesh", str(target), "--env", "none")  # fmt: skip
    expected = {"folder": "a folder", "fifo": "a FIFO", "device": "a device"}[kind]
    one_line(status, err, f"{target}: expected a mesh file, found {expected}")


# ------------------------------------------------------------------------ lights


def test_huge_light_direction_is_a_direction() -> None:
    # (1e308, 1e308, 1e308) overflowed the norm: a RuntimeWarning, then a refusal as a
    # zero vector that did not name --light.
    from brdfedit.render.scene import DirectionalLight

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for d in [(1e308, 1e308, 1e308), (-1.7e308, 0.0, 1.7e308), (5e-324, 0.0, 0.0)]:
            unit = DirectionalLight(d).unit_direction()
            expected = np.sign(d) * (np.abs(d) > 0) / np.sqrt(np.count_nonzero(d))
            np.testing.assert_allclose(unit, expected, rtol=1e-15)


def test_huge_light_renders_as_its_direction(tmp_path: Path, lambert_file: Path) -> None:
    images = []
    for light in ("1e308,1e308,1e308", "1,1,1"):
        out = tmp_path / f"{light[:3]}.png"
        status, _, err = run_main("render", str(lambert_file), "-o", str(out), "--size", "8",
                                  "--spp", "1", "--env", "none", "--light", light)  # fmt: skip
        assert (status, err) == (0, "")
        images.append(np.asarray(Image.open(out)))
    np.testing.assert_array_equal(images[0], images[1])


# ------------------------------------------------------------- extreme tables


def _table_file(path: Path, value: float) -> Path:
    header = np.array(merl.SHAPE, "<i4").tobytes()
    path.write_bytes(header + np.full(3 * merl.N_ENTRIES, value, "<f8").tobytes())
    return path


@pytest.mark.parametrize("value", [np.finfo(float).max, -1e300, 2e15])
def test_values_beyond_a_physical_bound_are_refused(tmp_path: Path, value: float) -> None:
    # DBL_MAX everywhere read as L -46,449 and attributes near +-28,411, exit 0; fit
    # printed scipy warnings and returned its starting guess.
    path = _table_file(tmp_path / "huge.binary", value)
    peak = abs(value) * float(np.max(merl.SCALE))
    for command in (("info", "--json"), ("fit",)):
        status, out, err = run_main(command[0], str(path), *command[1:])
        one_line(status, err, f"{path}: bad values", "within ±1e+12 sr^-1", f"{peak:.3g}")
        assert out == ""


def test_values_within_the_bound_are_read(tmp_path: Path) -> None:
    # The control: 1e14 stored is 6.7e10..1.1e11 sr^-1, inside the bound.
    table = merl.read(_table_file(tmp_path / "bright.binary", 1e14))
    assert float(np.max(table.rgb)) == pytest.approx(1e14 * float(np.max(merl.SCALE)))


def test_display_clamp_is_said_once(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    # interpolate printed the one "clamped" line once per frame (three times).
    from brdfedit.render import texture

    monkeypatch.setattr(texture, "_CLAMP_SAID", [])
    table = np.full((3, *merl.SHAPE), 5e13, np.float32)
    with caplog.at_level(logging.INFO, logger=texture.__name__):
        for _ in range(3):
            peak = np.max(texture.prepare_table(table)[..., :3])
            assert peak == np.float32(texture.MAX_RENDER_VALUE)
    levels = [r.levelno for r in caplog.records if "clamped" in r.getMessage()]
    assert levels == [logging.WARNING, logging.INFO, logging.INFO]


# -------------------------------------------------- datasets and cache folders


def _datasets_without_chrome(tmp_path: Path) -> Path:
    """A datasets folder of links to the real files, chrome's left for the test to make."""
    real = config.datasets_dir()
    root = tmp_path / "datasets"
    (root / "merl_nbrdf").mkdir(parents=True)
    (root / "serrano2016").symlink_to(real / "serrano2016")
    for h5 in (real / "merl_nbrdf").glob("*.h5"):
        if h5.stem != "chrome":
            (root / "merl_nbrdf" / h5.name).symlink_to(h5)
    return root


@pytest.mark.parametrize("kind", ["dangling", "folder"])
def test_broken_preset_file_is_named(tmp_path: Path, kind: str) -> None:
    # "chrome: unknown preset; did you mean chrome, chrome-steel".
    root = _datasets_without_chrome(tmp_path)
    chrome = root / "merl_nbrdf" / "chrome.h5"
    if kind == "dangling":
        chrome.symlink_to(tmp_path / "gone.h5")
    else:
        chrome.mkdir()
    status, _, err = run_main("--datasets", str(root), "info", "chrome")
    what = "a dangling symlink" if kind == "dangling" else "a folder"
    line = one_line(status, err, f"{chrome}: the chrome preset's file is {what}")
    assert "unknown preset" not in line


def test_cache_env_dangling_symlink_is_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # "cache folder is a file".
    link = tmp_path / "cache"
    link.symlink_to(tmp_path / "gone")
    monkeypatch.setenv("BRDFEDIT_CACHE", str(link))
    monkeypatch.setattr(config, "_cache_override", None)
    with pytest.raises(config.CacheError, match=r"cache folder is a dangling symlink"):
        config.cache_dir()


def test_datasets_env_file_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # "datasets folder not found", although a file is there.
    path = tmp_path / "datasets"
    path.write_text("not a folder")
    monkeypatch.setenv("BRDFEDIT_DATASETS", str(path))
    monkeypatch.setattr(config, "_datasets_override", None)
    with pytest.raises(config.DatasetError, match=r"datasets folder is a file, not a folder"):
        config.datasets_dir()


def test_fit_runs_without_a_fits_cache_folder(tmp_path: Path, lambert_file: Path) -> None:
    # <cache>/fits a file: "c/fits: File exists", exit 2, instead of a fit.
    from brdfedit import fit

    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "fits").write_text("in the way")
    config.set_cache_dir(cache)
    table = merl.read(lambert_file)
    result = fit.fit(table, "ggx", use_cache=True)
    again = fit.fit(table, "ggx", use_cache=False)
    timeless = [{k: v for k, v in r.to_dict().items() if k != "seconds"} for r in (result, again)]
    assert timeless[0] == timeless[1]
    assert (cache / "fits").read_text() == "in the way"


# ------------------------------------------------------------ JSON text


def test_non_utf8_file_name_is_valid_json(tmp_path: Path, lambert_file: Path) -> None:
    # The name reached the JSON as lone surrogates ("nonutf\\udcff\\udcfe"), which a
    # strict UTF-8 parser rejects; the bytes are now written as the text "\\xff\\xfe".
    name = os.fsdecode(b"nonutf\xff\xfe.binary")
    path = tmp_path / name
    path.write_bytes(lambert_file.read_bytes())
    status, out, err = run_main("info", str(path), "--json")
    assert status == 0, err
    data = json.loads(out.encode("utf-8").decode("utf-8", "strict"))
    assert data["name"] == "nonutf\\xff\\xfe"  # backslash, x, two hex digits per byte
    for text in _strings(data):
        text.encode("utf-8", "strict")  # no lone surrogate anywhere


def _strings(data: object) -> list[str]:
    if isinstance(data, str):
        return [data]
    if isinstance(data, dict):
        return [s for k, v in data.items() for s in (*_strings(k), *_strings(v))]
    if isinstance(data, list):
        return [s for v in data for s in _strings(v)]
    return []


def test_fit_of_near_zero_data_prints_a_short_relative_error(tmp_path: Path) -> None:
    # Every value 1e-300: the relative error (over the data's cube-root RMS) was printed
    # with 97 digits.
    path = _table_file(tmp_path / "dark.binary", 1e-300)
    status, out, err = run_main("fit", str(path), "--no-cache")
    assert status == 0, err
    # The fit's own line and each export's line (issue 19) give a relative error.
    lines = [x for x in out.splitlines() if "relative" in x]
    assert lines and "cube-root loss" in lines[0], out
    for line in lines:
        shown = line.split("relative ")[1].removeprefix("error ").split()[0].rstrip(";")
        assert len(shown) <= 12 or shown == "undefined", line
    line = lines[0]
    number = line.split("relative ")[1].split()[0]
    status, out_json, _ = run_main("fit", str(path), "--no-cache", "--json")
    expected = json.loads(out_json)["relative_error"]
    if expected is not None:
        assert float(number) == pytest.approx(expected, rel=1e-3)
