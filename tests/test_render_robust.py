"""``brdfedit render`` under bad input (issue 11, points 2, 4 and 11 of its list).

The overwrite rule of the other commands (``--force``, never the input), finite outputs,
one-line messages for lights, environments and tables beyond what the renderer takes.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import stat
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from brdfedit import cli, merl
from brdfedit.errors import InputError
from brdfedit.render import lambertian_table
from brdfedit.render.environments import finite_float32, read_exr, write_exr, write_hdr
from brdfedit.render.texture import MAX_RENDER_VALUE, prepare_table

FAST = ("--size", "16", "--spp", "1", "--env", "none", "--light", "0,0,1")


@pytest.fixture(scope="module")
def lambert_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("merl") / "lambert.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(lambertian_table((0.5, 0.5, 0.5))))
    return path


def run(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main(["render", *args])
    return status, out.getvalue(), err.getvalue()


def one_line_error(status: int, err: str, *needles: str) -> None:
    assert status == 2
    lines = err.splitlines()
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]


# ----------------------------------------------------------- checked before rendering


def test_own_input_never_overwritten(lambert_file: Path, tmp_path: Path) -> None:
    # The case: `cp m.binary m.png; brdfedit render m.png -o m.png`.
    disguised = tmp_path / "m.png"
    shutil.copy(lambert_file, disguised)
    original = disguised.read_bytes()
    for extra in ((), ("--force",)):
        status, _, err = run(str(disguised), "-o", str(disguised), *FAST, *extra)
        one_line_error(status, err, "also an input")
    status, _, err = run(
        str(lambert_file), "-o", str(tmp_path / "x.png"), "--linear-out", str(disguised),
        "--force", *FAST,
    )  # fmt: skip
    assert status == 2 and "m.png" in err
    assert disguised.read_bytes() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.png"]


def test_existing_output_needs_force(gl_ctx: object, lambert_file: Path, tmp_path: Path) -> None:
    out, lin = tmp_path / "r.png", tmp_path / "r.npy"
    out.write_bytes(b"keep me")
    status, _, err = run(str(lambert_file), "-o", str(out), *FAST)
    one_line_error(status, err, "file exists", "--force")
    assert out.read_bytes() == b"keep me"
    lin.write_bytes(b"keep me too")
    status, _, err = run(str(lambert_file), "-o", str(tmp_path / "new.png"),
                         "--linear-out", str(lin), *FAST)  # fmt: skip
    one_line_error(status, err, "--linear-out", "file exists")
    assert not (tmp_path / "new.png").exists()
    status, _, err = run(str(lambert_file), "-o", str(out), "--linear-out", str(lin), "--force",
                         *FAST)  # fmt: skip
    assert status == 0, err
    with Image.open(out) as picture:
        assert picture.size == (16, 16)
    assert np.load(lin).shape == (16, 16, 3)


def test_outputs_follow_the_umask_and_no_bar_off_a_terminal(
    gl_ctx: object, lambert_file: Path, tmp_path: Path
) -> None:
    old = os.umask(0o022)
    try:
        status, out, err = run(str(lambert_file), "-o", str(tmp_path / "a.png"),
                               "--linear-out", str(tmp_path / "a.exr"), *FAST)  # fmt: skip
    finally:
        os.umask(old)
    assert status == 0, err
    assert err == "" and out == ""  # stderr is not a terminal: no progress bar
    for name in ("a.png", "a.exr"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name


@pytest.mark.parametrize("target", ["dir/", "."])
def test_folder_as_output(lambert_file: Path, tmp_path: Path, target: str) -> None:
    (tmp_path / "dir").mkdir()
    status, _, err = run(str(lambert_file), "-o", f"{tmp_path}{os.sep}{target}", *FAST)
    one_line_error(status, err, "-o", "folder")


def test_fifo_output_refused_even_with_force(lambert_file: Path, tmp_path: Path) -> None:
    fifo = tmp_path / "p.png"
    os.mkfifo(fifo)
    status, _, err = run(str(lambert_file), "-o", str(fifo), "--force", *FAST)
    one_line_error(status, err, "FIFO")
    assert stat.S_ISFIFO(fifo.lstat().st_mode)


def test_negative_size_is_named(lambert_file: Path, tmp_path: Path) -> None:
    status, _, err = run(str(lambert_file), "-o", str(tmp_path / "a.png"), "--size", "-5x5")
    one_line_error(status, err, "--size", "-5x5")
    assert "expected one argument" not in err


# ------------------------------------------------------------------- extreme inputs


def test_huge_light_refused(lambert_file: Path, tmp_path: Path) -> None:
    status, _, err = run(str(lambert_file), "-o", str(tmp_path / "a.png"),
                         "--linear-out", str(tmp_path / "a.exr"), "--env", "none",
                         "--light", "0,0,1:1e308")  # fmt: skip
    one_line_error(status, err, "--light")
    assert list(tmp_path.iterdir()) == []


def test_very_bright_environment_refused(lambert_file: Path, tmp_path: Path) -> None:
    env = tmp_path / "bright.hdr"
    write_hdr(env, np.full((8, 16, 3), 1e30, np.float32))
    status, _, err = run(str(lambert_file), "-o", str(tmp_path / "a.png"), "--env", str(env))
    one_line_error(status, err, "bright.hdr", "radiance")


def test_dbl_max_table_refused_without_warnings(tmp_path: Path) -> None:
    path = tmp_path / "max.binary"
    merl.write(path, merl.MerlBRDF(stored=np.full((3, *merl.SHAPE), np.finfo(float).max)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        status, _, err = run(str(path), "-o", str(tmp_path / "a.png"), *FAST)
    one_line_error(status, err, "max.binary", "bad values", "within ±1e+12 sr^-1")


def test_dbl_max_table_uploads_finite_without_warnings() -> None:
    # The editor opens such a file too: the texture data are clamped, never Inf.
    table = np.full((3, *merl.SHAPE), np.finfo(float).max)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        data = prepare_table(table)
    assert np.all(np.isfinite(data))
    assert float(data[..., :3].max()) == pytest.approx(MAX_RENDER_VALUE, rel=1e-6)


def test_linear_data_clamped_to_float32_and_exr_reads_back(tmp_path: Path) -> None:
    image = np.array([[[np.inf, 1e300, -np.inf]]], dtype=np.float64).repeat(2, 0).repeat(2, 1)
    finite = finite_float32(image)
    top = np.finfo(np.float32).max
    assert finite.dtype == np.float32
    np.testing.assert_array_equal(finite[0, 0], [top, top, -top])
    path = tmp_path / "x.exr"
    write_exr(path, image)
    back = read_exr(path)  # the project reads its own EXR
    assert np.all(np.isfinite(back))
    np.testing.assert_array_equal(back[0, 0], [top, top, -top])
    with pytest.raises(InputError, match="NaN"):
        finite_float32(np.full((2, 2, 3), np.nan))
