"""The command line's promises (README): outputs checked before the work, repeated or
conflicting options refused instead of dropped, one-line errors that say what is wrong."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cli_helpers import one_line, run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")


# ------------------------------------------------------------ outputs before the work


def test_render_read_only_folder_named_before_the_work(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    # Tests may run as root, where a 0o555 folder is still writable: access() is faked.
    folder = tmp_path / "ro"
    folder.mkdir()
    real = os.access

    def no_write_in_ro(path: object, mode: int, **kwargs: object) -> bool:
        if mode & os.W_OK and os.path.abspath(os.fspath(path)) == str(folder):  # type: ignore[arg-type]
            return False
        return real(path, mode, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "access", no_write_in_ro)
    from brdfedit.render import context

    def no_render() -> None:
        raise AssertionError("rendered before the output was checked")

    monkeypatch.setattr(context, "create_headless_context", no_render)
    status, out, err = run_main("render", "chrome", "-o", str(folder / "x.png"), "--size", "8")
    one_line(status, err, f"-o {folder / 'x.png'}", "is not writable")
    assert out == "" and list(folder.iterdir()) == []


@pytest.mark.skip_allowed(reason="root-only: root writes into any folder")
@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0o555 folder")
def test_render_chmod_555_folder(tmp_path: Path) -> None:
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        status, _, err = run_main("render", "chrome", "-o", str(folder / "x.png"), "--size", "8")
    finally:
        folder.chmod(0o755)
    one_line(status, err, "-o", "is not writable")


# ----------------------------------------------- repeated or conflicting options


@pytest.fixture(scope="module")
def paint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("paint") / "bmp2.binary"
    status, _, err = run_main("preset", "blue-metallic-paint2", "-o", str(path))
    assert status == 0, err
    return path


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("edit", "{in}", "-o", "{out}", "--ab", "5,5", "--ab", "-5,-5"), ("--ab", "2 times")),
        (
            ("edit", "{in}", "-o", "{out}", "--chroma", "0", "--chroma", "1"),
            ("--chroma", "2 times"),
        ),
        (("gamut", "{in}", "-o", "{out}", "--keep", "glossy,glossy"), ("'glossy' given twice",)),
        (("gamut", "{in}", "-o", "{out}", "--keep", "glossy", "--keep", "glossy"), ("twice",)),
        (("gamut", "{in}", "-o", "{out}", "--keep", "all", "--keep", "glossy"), ("'all'",)),
        (("fit", "chrome", "--set", "glossy=-0.1", "--set", "glossy=0.3"), ("set twice",)),
        (("fit", "chrome", "--set", "glossy=0.3", "--hold", "glossy"), ("--hold 'glossy'",)),
        (("fit", "--all", "--set", "glossy=0.3"), ("fit --all takes no --set",)),
        (("fit", "--all", "--hold", "glossy"), ("fit --all takes no --hold",)),
    ],
)
def test_repeated_or_conflicting_options_are_refused(
    paint: Path, tmp_path: Path, args: tuple[str, ...], needles: tuple[str, ...]
) -> None:
    out = tmp_path / "out.binary"
    argv = [a.replace("{in}", str(paint)).replace("{out}", str(out)) for a in args]
    status, stdout, err = run_main(*argv)
    one_line(status, err, *needles)
    assert stdout == "" and not out.exists()


def test_gamut_keep_repeated_keeps_the_union(paint: Path, tmp_path: Path) -> None:
    import json

    out = tmp_path / "g.binary"
    argv = ["gamut", str(paint), "-o", str(out), "--json", "--keep", "glossy", "--keep", "bright"]
    status, stdout, err = run_main(*argv)
    assert status == 0, err
    assert json.loads(stdout)["keep"] == ["glossy", "bright"]


def test_edit_chroma_then_ab_both_applied(paint: Path, tmp_path: Path) -> None:
    from brdfedit.commands._common import open_materials

    for order in (("--chroma", "0", "--ab", "10,10"), ("--ab", "10,10", "--chroma", "0")):
        out = tmp_path / f"{order[0][2:]}.binary"
        status, _, err = run_main("edit", str(paint), "-o", str(out), *order)
        assert status == 0, err
        (material,) = open_materials([str(out)])
        # Grey (a* = b* = 0 for equal channels) tinted by (10, 10), read back from the file.
        _, a, b = material.colour()
        assert a == pytest.approx(10.0, abs=1.0) and b == pytest.approx(10.0, abs=1.0)


# ------------------------------------------------------- messages that say what is wrong

_PLY_HEAD = (
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
)
_TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


@pytest.mark.parametrize(
    ("name", "text", "needles"),
    [
        ("cut.ply", "ply\n", ("bad PLY header", "end_header", "found 1 lines")),
        ("noy.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n",
         ("expected vertex properties x, y, z, found x",)),
        ("junk.ply", "garbage\n", ("expected 'ply' on the first line, found 'garbage'",)),
        ("far.ply", _PLY_HEAD + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
         ("expected faces with vertex indices 0..2 (3 vertices), found 7",)),
        ("far.obj", _TRIANGLE + "f 1 2 9\n", ("line 4", "expected vertex numbers 1..3", "found 9")),
        ("back.obj", _TRIANGLE + "f 1 2 -9\n", ("line 4", "-3..-1", "found -9")),
        ("word.obj", _TRIANGLE + "f 1 2 x\n", ("line 4", "found 'x'")),
    ],
)  # fmt: skip
def test_bad_mesh_files_say_what_is_wrong(
    tmp_path: Path, name: str, text: str, needles: tuple[str, ...]
) -> None:
    from brdfedit.errors import InputError
    from brdfedit.render.meshes import load_mesh

    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_mesh(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    assert "IndexError" not in message and "KeyError" not in message
    for needle in needles:
        assert needle in message, message


def test_good_obj_with_negative_indices_still_loads(tmp_path: Path) -> None:
    from brdfedit.render.meshes import load_mesh

    path = tmp_path / "ok.obj"
    path.write_text(_TRIANGLE + "f -3 -2 -1\n")
    assert load_mesh(path).triangles.shape == (1, 3)


def test_inputs_that_are_not_regular_files(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.binary"
    os.mkfifo(fifo)
    (tmp_path / "dangling.binary").symlink_to(tmp_path / "gone.binary")
    (tmp_path / "loop.binary").symlink_to(tmp_path / "loop.binary")
    cases = {
        str(fifo): "found a FIFO",
        "/dev/zero": "found a device",
        str(tmp_path): "found a folder",
        str(tmp_path / "dangling.binary"): "found a dangling symlink (to ",
        str(tmp_path / "loop.binary"): "found a symlink loop",
    }
    for spec, needle in cases.items():
        for command in (("info", spec), ("fit", spec), ("render", spec, "-o", "x.png")):
            status, out, err = run_main(*command)
            line = one_line(
                status, err, f"{spec}: ", "expected a regular MERL .binary file", needle
            )
            assert "0 bytes" not in line and "neither" not in line and out == ""


def test_fov_names_the_option(tmp_path: Path) -> None:
    # 179.9999 and 1e-300 are shown as given (":g" showed "180", and 1e-300 divided
    # by zero in the camera); 5e-324 is named, not a NaN camera distance.
    for fov in ("0", "170", "-5", "179.9999", "1e-300", "5e-324", "0.00999"):
        status, _, err = run_main("render", "chrome", "-o", str(tmp_path / "x.png"), "--fov", fov)
        one_line(status, err, f"--fov {fov}: field of view must be in [0.01, 170) degrees")


def test_functionals_without_action_is_one_line() -> None:
    status, out, err = run_main("functionals")
    one_line(status, err, "required", "ACTION")
    assert out == ""


@pytest.mark.parametrize("steps", ["0", "1", "65"])
def test_interpolate_steps_one_range(tmp_path: Path, steps: str) -> None:
    argv = ("interpolate", "chrome", "gold-paint", "--steps", steps, "-o", str(tmp_path / "s.png"))
    status, _, err = run_main(*argv)
    one_line(status, err, f"--steps {steps}: must be within 2..64")


# ------------------------------------------------------------- values beyond the metrics


def test_global_metrics_of_huge_values_are_finite() -> None:
    import numpy as np

    from brdfedit.compare import global_metrics

    n = 1000
    a = np.full((3, n), 1e300)
    b = np.zeros((3, n))
    b[1] = 0.5e300
    w = np.linspace(0.1, 1.0, n)
    with np.errstate(all="raise"):  # no overflow inside either
        out = global_metrics(a, b, w)
    # A constant difference d has RMS d, weighted or not; cbrt(1e300) = 1e100.
    assert out["rmse"] == pytest.approx([1e300, 0.5e300, 1e300], rel=1e-12)
    assert out["cosine_weighted_rmse"] == pytest.approx([1e300, 0.5e300, 1e300], rel=1e-12)
    cube = [1e100, 1e100 - np.cbrt(0.5e300), 1e100]
    assert out["cube_root"] == pytest.approx(cube, rel=1e-12)
    small = global_metrics(a * 1e-300, b * 1e-300, w)  # the scaling changes nothing
    assert small["rmse"] == pytest.approx([1.0, 0.5, 1.0], rel=1e-12)


def test_compare_huge_values_no_warning(tmp_path: Path) -> None:
    import json
    import warnings

    import numpy as np

    # Values beyond merl.MAX_VALUE (1e12 sr^-1) are refused on read (issue 23): 1e300
    # is one line; the largest allowed values compare with finite numbers.
    huge = tmp_path / "huge.binary"
    with huge.open("wb") as fh:
        np.array([90, 90, 180], dtype="<i4").tofile(fh)
        np.full(3 * 90 * 90 * 180, 1e300, dtype="<f8").tofile(fh)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status, out, err = run_main("compare", str(huge), "chrome", "--json")
    one_line(status, err, "huge.binary", "within ±1e+12 sr^-1")
    assert [str(w.message) for w in caught] == [] and out == ""
    bright = tmp_path / "bright.binary"
    with bright.open("wb") as fh:
        np.array([90, 90, 180], dtype="<i4").tofile(fh)
        np.full(3 * 90 * 90 * 180, 1e12 * 1500 / 1.66, dtype="<f8").tofile(fh)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status, out, err = run_main("compare", str(bright), "chrome", "--json")
    assert status == 0, err
    assert [str(w.message) for w in caught] == [] and "Warning" not in err
    assert "Infinity" not in out and "NaN" not in out
    data = json.loads(out)
    for key in ("rmse", "cosine_weighted_rmse", "cube_root"):
        assert np.isfinite(data[key]) and data[key] > 1e3
