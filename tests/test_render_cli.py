"""Tests of ``brdfedit render``: the output contract and the one-line errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from brdfedit import cli, merl
from brdfedit.commands.render import parse_light, parse_size
from brdfedit.errors import InputError
from brdfedit.render import lambertian_table
from brdfedit.render.environments import read_exr
from brdfedit.render.tonemap import to_display_uint8
from render_reference import ortho_sphere

ALBEDO = (0.6, 0.4, 0.2)


@pytest.fixture(scope="module")
def lambert_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Lambertian MERL file (ρ = albedo/π)."""
    path = tmp_path_factory.mktemp("merl") / "lambert.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(lambertian_table(ALBEDO)))
    return path


def _run(*args: str) -> int:
    return cli.main(["render", *args])


def test_parse_size_and_light() -> None:
    assert parse_size("64") == (64, 64) and parse_size("640x480") == (640, 480)
    assert parse_light("0,0,1") == ((0.0, 0.0, 1.0), 1.0)
    assert parse_light("1, -2.5e-1 ,3:2.5") == ((1.0, -0.25, 3.0), 2.5)
    for bad in ("0", "x", "10x", "0x5", "9000"):
        with pytest.raises(InputError):
            parse_size(bad)
    for bad in ("1,2", "0,0,0", "1,2,3:-1", "a,b,c", "1,2,3:", "nan,0,1"):
        with pytest.raises(InputError):
            parse_light(bad)


@pytest.mark.gl
def test_ortho_contract_png_alpha_and_linear_npy(
    gl_ctx: Any, lambert_file: Path, tmp_path: Path
) -> None:
    out, lin = tmp_path / "s.png", tmp_path / "s.npy"
    light = np.array([0.0, 0.8, 0.6])
    code = _run(
        str(lambert_file), "-o", str(out), "--mesh", "sphere", "--camera", "ortho",
        "--env", "none", "--light", "0,0.8,0.6:2", "--size", "48", "--spp", "1",
        "--no-background", "--linear-out", str(lin), "--quiet",
    )  # fmt: skip
    assert code == 0
    png = np.asarray(Image.open(out))
    assert png.shape == (48, 48, 4)
    linear = np.load(lin)
    assert linear.dtype == np.float32 and linear.shape == (48, 48, 3)
    normals, inside, radius = ortho_sphere(48)
    # Lambertian: L = albedo/π · 2 · max(n·l, 0); the light comes from above, so the
    # top rows (first in the file) are lit and the background is 0.
    expected = np.asarray(ALBEDO) / np.pi * 2.0 * np.clip(normals @ light, 0, None)[..., None]
    m = inside & (radius < 0.95)
    assert np.allclose(linear[m], expected[m], rtol=0.02, atol=2e-3)
    assert np.all(linear[radius > 1.05] == 0)
    assert linear[5, 24].sum() > 0 and linear[-5, 24].sum() == 0
    assert np.all(png[radius > 1.05][:, 3] == 0) and np.all(png[radius < 0.95][:, 3] == 255)


@pytest.mark.gl
def test_teapot_studio_with_background_and_exr(
    gl_ctx: Any, lambert_file: Path, tmp_path: Path
) -> None:
    out, lin = tmp_path / "t.png", tmp_path / "t.exr"
    code = _run(
        str(lambert_file), "-o", str(out), "--mesh", "teapot", "--env", "studio",
        "--size", "40x30", "--spp", "2", "--tonemap", "linear", "--exposure", "0.5",
        "--linear-out", str(lin), "--quiet",
    )  # fmt: skip
    assert code == 0
    png = np.asarray(Image.open(out))
    assert png.shape == (30, 40, 3)  # opaque pictures are written without alpha
    linear = read_exr(lin)
    assert linear.shape == (30, 40, 3) and linear.max() > 0
    assert linear[0, 0].sum() == 0  # background is 0 in the linear output
    # On the teapot, the picture is the linear output through the documented display
    # transform (the numpy reference of the shader): exposure, linear curve, sRGB.
    from scipy import ndimage

    teapot = linear.sum(axis=-1) > 0
    assert 0.05 < teapot.mean() < 0.9  # the teapot is in the frame, not all of it
    # Inside only: edge pixels mix the teapot with the background in the picture.
    interior = ndimage.binary_erosion(teapot, np.ones((3, 3)))
    assert interior.sum() > 50
    expected = to_display_uint8(linear, 0.5, "linear")
    diff = np.abs(png.astype(int) - expected.astype(int))[interior]
    assert diff.max() <= 2, diff.max()


@pytest.mark.gl
def test_preset_name_as_input(gl_ctx: Any, tmp_path: Path) -> None:
    from brdfedit import nbrdf

    out, ref = tmp_path / "p.png", tmp_path / "ref.png"
    table = tmp_path / "white.binary"
    merl.write(table, nbrdf.preset("white-diffuse-bball"))
    args = ("--size", "24", "--spp", "2", "--quiet")
    assert _run("white-diffuse-bball", "-o", str(out), *args) == 0
    assert _run(str(table), "-o", str(ref), *args) == 0
    # The name means that material: the same picture as its table written to a file.
    with Image.open(out) as by_name, Image.open(ref) as by_file:
        assert by_name.size == (24, 24)
        assert np.array_equal(np.asarray(by_name), np.asarray(by_file))
        assert np.asarray(by_name).std() > 1.0  # a picture, not a flat colour


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--size", "0"], "--size"),
        (["--size", "big"], "--size"),
        (["--light", "0,0,0"], "--light"),
        (["--light", "1,2"], "--light"),
        (["--spp", "0"], "--spp"),
        (["--exposure", "nan"], "--exposure"),
        (["--mesh", "missing.obj"], "missing.obj"),
        (["--env", "missing.hdr"], "missing.hdr"),
        (["--linear-out", "x.txt"], "--linear-out"),
        (["--light", "0,0,1"] * 9, "at most 8"),
    ],
)
def test_bad_arguments_exit_2_without_output(
    lambert_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    message: str,
) -> None:
    out = tmp_path / "o.png"
    out.write_bytes(b"previous")
    # --force: the output may be replaced, so only the bad argument stops the run.
    assert _run(str(lambert_file), "-o", str(out), *args, "--quiet", "--force") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err
    assert out.read_bytes() == b"previous"  # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.png"]


def test_bad_inputs_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o.png"
    junk = tmp_path / "junk.binary"
    junk.write_bytes(b"\x00" * 100)
    for args in (
        [str(junk), "-o", str(out)],
        [str(tmp_path / "none.binary"), "-o", str(out)],
        [str(junk), "-o", str(tmp_path / "nofolder" / "o.png")],
        [str(junk), "-o", str(tmp_path / "o.jpg2")],
    ):
        assert _run(*args, "--quiet") == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("brdfedit: error:") and "\n" not in err
    assert not out.exists()


def test_argparse_choices_exit_2(lambert_file: Path, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        _run(str(lambert_file), "-o", str(tmp_path / "o.png"), "--tonemap", "reinhard")
    assert exc.value.code == 2


@pytest.mark.gl
def test_user_environment_and_mesh_files(gl_ctx: Any, lambert_file: Path, tmp_path: Path) -> None:
    import trimesh

    from brdfedit.render.environments import write_hdr

    env = tmp_path / "uniform.hdr"
    write_hdr(env, np.full((16, 32, 3), 2.0, np.float32))
    mesh = tmp_path / "ico.ply"
    trimesh.creation.icosphere(subdivisions=3).export(mesh)
    out, lin = tmp_path / "u.png", tmp_path / "u.npy"
    code = _run(
        str(lambert_file), "-o", str(out), "--mesh", str(mesh), "--env", str(env),
        "--camera", "ortho", "--size", "32", "--spp", "16", "--linear-out", str(lin), "--quiet",
    )  # fmt: skip
    assert code == 0
    linear = np.load(lin)
    _, inside, radius = ortho_sphere(32)
    # A Lambertian surface under uniform radiance 2 reflects 2 × albedo.
    centre = linear[inside & (radius < 0.8)]
    assert np.allclose(centre.mean(axis=0), 2.0 * np.asarray(ALBEDO), rtol=0.03)
