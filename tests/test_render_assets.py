"""Tests of the renderer's CPU side: meshes, environments, image files, tone curves,
table preparation, the sampling-lobe fit and the camera (no OpenGL needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from brdfedit import merl
from brdfedit.errors import InputError
from brdfedit.render import camera as cam
from brdfedit.render import environments as envs
from brdfedit.render import meshes, teapot_data, texture, tonemap
from render_reference import ggx_table

# ------------------------------------------------------------------------------ meshes


def test_uv_sphere_is_the_unit_sphere_wound_outwards() -> None:
    m = meshes.uv_sphere(24, 48)
    assert np.allclose(np.linalg.norm(m.positions, axis=1), 1.0, atol=1e-6)
    assert np.allclose(m.normals, m.positions, atol=1e-6)
    a, b, c = (m.positions[m.triangles[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    assert np.all(np.sum(face * (a + b + c), axis=1) > 0)  # counter-clockwise from outside


def test_teapot_patches_interpolate_their_corner_control_points() -> None:
    # A Bézier patch passes through its four corner control points.
    m = meshes.teapot(subdivisions=5, normalize=False)
    cp = teapot_data.patch_control_points()
    corners = cp[:, [0, 0, 3, 3], [0, 3, 0, 3]].reshape(-1, 3)
    yup = np.stack([corners[:, 0], corners[:, 2], -corners[:, 1]], axis=1)  # z-up → y-up
    pts = m.positions.astype(np.float64)
    dist = np.min(np.linalg.norm(yup[:, None, :] - pts[None, :, :], axis=2), axis=1)
    assert dist.max() < 1e-5
    # Interior points stay within the control hull's bounding box.
    full = np.stack([cp[..., 0].ravel(), cp[..., 2].ravel(), -cp[..., 1].ravel()], axis=1)
    assert np.all(pts >= full.min(axis=0) - 1e-6) and np.all(pts <= full.max(axis=0) + 1e-6)
    normalized = meshes.teapot(subdivisions=5)
    assert normalized.radius == pytest.approx(1.0, abs=1e-6)


def test_teapot_normals_unit_and_consistent_with_winding() -> None:
    m = meshes.teapot()
    assert m.triangles.shape[0] > 10_000
    assert np.all(np.isfinite(m.normals))
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-5)
    a, b, c = (m.positions[m.triangles[:, k]].astype(np.float64) for k in range(3))
    face = np.cross(b - a, c - a)
    agree = np.sum(face * m.normals[m.triangles].sum(axis=1), axis=1) > 0
    assert agree.all()


def test_teapot_cusp_normals_point_along_the_axis() -> None:
    # The lid's knob top and the bottom centre collapse a row of control points.
    # The body axis is x = z = 0 in the data's units.
    m = meshes.teapot(normalize=False)
    p = m.positions.astype(np.float64)
    on_axis = np.hypot(p[:, 0], p[:, 2]) < 1e-6
    top = on_axis & (p[:, 1] > p[:, 1].max() - 1e-4)
    bottom = on_axis & (p[:, 1] < p[:, 1].min() + 1e-4)
    assert top.any() and bottom.any()
    # Knob top and bottom are flat discs: their normals are ±y.
    assert np.allclose(np.abs(m.normals[top, 1]), 1.0, atol=1e-3)
    assert np.allclose(np.abs(m.normals[bottom, 1]), 1.0, atol=1e-3)


def test_teapot_orientation_y_up_spout_plus_x() -> None:
    m = meshes.teapot()
    p = m.positions
    extent = p.max(axis=0) - p.min(axis=0)
    # Newell's teapot: widest along the spout and handle (x), 4 deep (z), 3.15 tall (y).
    assert extent[0] > extent[2] > extent[1]
    assert extent[2] / extent[1] == pytest.approx(4.0 / 3.15, rel=1e-3)
    spout_tip = p[np.argmax(p[:, 0])]
    assert spout_tip[1] > 0.2  # the spout ends high (above the centre), on the +x side


def test_load_mesh_through_trimesh(tmp_path: Path) -> None:
    import trimesh

    box = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    box.apply_translation((5.0, 1.0, -2.0))
    path = tmp_path / "box.obj"
    box.export(path)
    m = meshes.load_mesh(path)
    assert m.radius == pytest.approx(1.0, abs=1e-6)
    assert np.allclose(m.positions.mean(axis=0), 0.0, atol=1e-6)
    assert m.triangles.shape == (12, 3)
    assert meshes.load_mesh(path, normalize=False).radius > 5.0


def test_load_mesh_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        meshes.load_mesh(tmp_path / "missing.obj")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat nonsense\n")
    with pytest.raises(InputError):
        meshes.load_mesh(bad)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(InputError):
        meshes.load_mesh(empty)


# ------------------------------------------------------------------------ environments


def test_latlong_convention() -> None:
    d = envs.uv_to_direction([0.5, 0.75, 0.25, 0.0, 0.3], [0.5, 0.5, 0.5, 0.5, 0.0])
    assert np.allclose(d[0], (0, 0, -1), atol=1e-12)  # centre looks along −z
    assert np.allclose(d[1], (1, 0, 0), atol=1e-12)  # u = 3/4 is +x
    assert np.allclose(d[2], (-1, 0, 0), atol=1e-12)
    assert np.allclose(d[3], (0, 0, 1), atol=1e-12)
    assert np.allclose(d[4], (0, 1, 0), atol=1e-12)  # top row is the zenith
    rng = np.random.default_rng(1)
    u, v = rng.random(500), rng.uniform(0.01, 0.99, 500)
    u2, v2 = envs.direction_to_uv(envs.uv_to_direction(u, v))
    assert np.allclose(u2, u, atol=1e-9) and np.allclose(v2, v, atol=1e-9)


def test_importance_tables_sample_the_luminance_density() -> None:
    rng = np.random.default_rng(2)
    img = (rng.random((16, 32, 3)) ** 4).astype(np.float32)
    img[3:5] = 0.0  # empty rows must never be chosen
    t = envs.importance_tables(img)
    assert t.pdf_uv.mean() == pytest.approx(1.0, rel=1e-5)
    assert t.marginal_cdf[0] == 0 and t.marginal_cdf[-1] == 1
    assert np.all(np.diff(t.marginal_cdf) >= 0)
    assert np.all(np.diff(t.conditional_cdf, axis=1) >= 0)
    # Inverse-CDF sampling with the tables reproduces pdf_uv (chi-square-like check).
    n = 400_000
    xi = rng.random((n, 2))
    rows = np.searchsorted(t.marginal_cdf, xi[:, 1], side="right") - 1
    cols = np.array(
        [
            np.searchsorted(t.conditional_cdf[r], x, side="right") - 1
            for r, x in zip(rows[:2000], xi[:2000, 0], strict=True)
        ]
    )
    counts = np.zeros(16)
    np.add.at(counts, rows, 1)
    expected = t.pdf_uv.sum(axis=1) / t.pdf_uv.sum() * n
    assert counts[3:5].sum() == 0
    ok = expected > 50
    assert np.max(np.abs(counts[ok] - expected[ok]) / np.sqrt(expected[ok])) < 5
    assert np.all(cols >= 0) and np.all(cols < 32)
    luminance = img @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(t.pdf_uv[luminance == 0] == 0)


def test_sun_carries_the_requested_irradiance() -> None:
    width = 2048
    with_sun = envs.sky(width, sun_irradiance=3.0).radiance.astype(np.float64)
    without = envs.sky(width, sun_irradiance=0.0).radiance.astype(np.float64)
    h = width // 2
    theta = (np.arange(h) + 0.5) / h * np.pi
    d_omega = (2 * np.pi / width) * (np.pi / h) * np.sin(theta)
    sun_power = ((with_sun - without) * d_omega[:, None, None]).sum(axis=(0, 1))
    assert sun_power.max() == pytest.approx(3.0, rel=0.03)


def test_procedural_environments() -> None:
    for name in envs.ENVIRONMENT_NAMES:
        e = envs.environment_from_spec(name)
        assert e.radiance.dtype == np.float32 and e.radiance.ndim == 3
        assert np.all(np.isfinite(e.radiance)) and e.radiance.min() >= 0
    assert np.all(envs.furnace().radiance == 1.0)
    assert envs.none().is_black and not envs.studio().is_black
    assert envs.environment_from_spec("studio") is envs.environment_from_spec("studio")


@pytest.mark.parametrize("rle", [True, False])
def test_hdr_round_trip(tmp_path: Path, rle: bool) -> None:
    rng = np.random.default_rng(3)
    img = (rng.random((7, 40, 3)) * 50.0) ** 1.5
    img[2, :20] = img[2, 0]  # a long run for the run-length encoder
    img[5, 5] = 0.0
    path = tmp_path / "x.hdr"
    envs.write_hdr(path, img, rle=rle)
    back = envs.read_hdr(path)
    assert back.shape == img.shape
    peak = img.max(axis=-1, keepdims=True)
    assert np.max(np.abs(back - img) / np.maximum(peak, 1e-6)) < 1.0 / 128
    assert np.all(back[5, 5] == 0)


def test_hdr_reader_options_and_errors(tmp_path: Path) -> None:
    img = np.full((2, 3, 3), 0.5, dtype=np.float32)
    img[0] = 1.0
    path = tmp_path / "x.hdr"
    envs.write_hdr(path, img, rle=False)
    raw = path.read_bytes()
    pixels = raw.split(b"-Y 2 +X 3\n", 1)[1]
    # EXPOSURE divides the values; "+Y" stores the bottom row first.
    other = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=2\n\n+Y 2 +X 3\n" + pixels
    (tmp_path / "f.hdr").write_bytes(other)
    back = envs.read_hdr(tmp_path / "f.hdr")
    assert np.allclose(back[0], 0.25, rtol=1e-2) and np.allclose(back[1], 0.5, rtol=1e-2)
    (tmp_path / "bad.hdr").write_bytes(b"P6\n1 1\n255\n000")
    with pytest.raises(InputError, match="Radiance"):
        envs.read_hdr(tmp_path / "bad.hdr")
    (tmp_path / "short.hdr").write_bytes(raw[:-5])
    with pytest.raises(InputError, match="truncated"):
        envs.read_hdr(tmp_path / "short.hdr")
    (tmp_path / "xyz.hdr").write_bytes(raw.replace(b"32-bit_rle_rgbe", b"32-bit_rle_xyze"))
    with pytest.raises(InputError, match="format"):
        envs.read_hdr(tmp_path / "xyz.hdr")


def test_exr_round_trip_and_load(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    img = (rng.random((8, 16, 3)) * 10).astype(np.float32)
    path = tmp_path / "x.exr"
    envs.write_exr(path, img)
    assert np.array_equal(envs.read_exr(path), img)
    e = envs.load_environment(path)
    assert np.array_equal(e.radiance, img) and e.name == "x.exr"


def test_load_environment_formats_and_errors(tmp_path: Path) -> None:
    from PIL import Image

    Image.fromarray(np.full((4, 8, 3), 188, np.uint8)).save(tmp_path / "x.png")
    e = envs.load_environment(tmp_path / "x.png")
    assert np.allclose(e.radiance, ((188 / 255 + 0.055) / 1.055) ** 2.4, rtol=1e-6)
    bad = np.ones((4, 8, 3), np.float32)
    bad[1, 1, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        envs.write_exr(tmp_path / "nan.exr", bad)  # brdfedit never writes NaN …
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": bad}) as f:  # … but others may
        f.write(str(tmp_path / "nan.exr"))
    with pytest.raises(InputError, match="NaN"):
        envs.load_environment(tmp_path / "nan.exr")
    with pytest.raises(InputError, match="not found"):
        envs.load_environment(tmp_path / "missing.hdr")
    (tmp_path / "junk.jpg").write_bytes(b"not an image")
    with pytest.raises(InputError):
        envs.load_environment(tmp_path / "junk.jpg")
    big = np.ones((16, 8192 + 4, 3), np.float32)
    big[:, 1::2] = 3.0
    envs.write_exr(tmp_path / "big.exr", big)
    small = envs.load_environment(tmp_path / "big.exr")
    assert small.radiance.shape[1] <= 4096 and np.allclose(small.radiance, 2.0)


# -------------------------------------------------------------------------- tone curve


def test_tone_curves() -> None:
    x = np.linspace(0, 20, 2001)
    filmic = tonemap.tone_curve(x, "filmic")
    assert filmic[0] == 0 and np.all(np.diff(filmic) >= 0) and filmic[-1] <= 1
    assert tonemap.tone_curve(0.18, "filmic") == pytest.approx(
        0.18 * (2.51 * 0.18 + 0.03) / (0.18 * (2.43 * 0.18 + 0.59) + 0.14)
    )
    assert np.array_equal(tonemap.tone_curve([0.5, 2.0], "linear"), [0.5, 1.0])
    assert tonemap.encode_srgb(0.0031308) == pytest.approx(0.04045, abs=1e-5)
    assert tonemap.encode_srgb(0.5) == pytest.approx(0.735357, abs=1e-5)
    assert tonemap.to_display_uint8(0.25, exposure=2.0, curve="linear") == 255
    with pytest.raises(InputError):
        tonemap.tone_curve(1.0, "reinhard")


# ---------------------------------------------------------------------- BRDF table prep


def test_prepare_table_fills_holes_from_nearest_valid_neighbours() -> None:
    th, td, pd = np.meshgrid(np.arange(90.0), np.arange(90.0), np.arange(180.0), indexing="ij")
    value = th * 1e4 + td * 1e2 + pd  # every entry distinct
    rgb = np.stack([value, 2 * value, 3 * value])
    valid = np.ones(merl.SHAPE, bool)
    valid[:, :, 0:4] = False  # φd = 0..3: nearest valid is φd = 179 (wraps) or 4
    valid[50:, 80:, :] = False  # a block at grazing θd: nearest is θd = 79
    rgb[1, 30, 40, 7] = -1.0  # a negative entry in one channel invalidates the entry
    data = texture.prepare_table(rgb, valid)
    assert data.shape == (*merl.SHAPE, 4) and data.dtype == np.float32
    ok = valid.copy()
    ok[30, 40, 7] = False
    assert np.array_equal(data[..., 0][ok], value[ok].astype(np.float32))
    v = value.astype(np.float32)
    assert [data[10, 20, i, 0] for i in range(4)] == [v[10, 20, 179]] * 2 + [v[10, 20, 4]] * 2
    assert data[70, 89, 33, 0] == v[70, 79, 33]
    neighbours = [
        v[29, 40, 7],
        v[31, 40, 7],
        v[30, 39, 7],
        v[30, 41, 7],
        v[30, 40, 6],
        v[30, 40, 8],
    ]
    assert data[30, 40, 7, 0] in neighbours
    assert data[30, 40, 7, 1] == 2 * data[30, 40, 7, 0]  # all channels from the same entry
    assert np.all(np.isfinite(data)) and data.min() >= 0


def test_prepare_table_accepts_merl_brdf_and_rejects_bad_shapes() -> None:
    rgb = np.full((3, *merl.SHAPE), 0.1)
    rgb[:, 0, 0, :5] = -1.0
    brdf = merl.MerlBRDF.from_rgb(np.abs(rgb), valid=rgb[0] >= 0)
    data = texture.prepare_table(brdf)
    assert np.allclose(data[..., :3], 0.1)
    with pytest.raises(InputError):
        texture.prepare_table(np.zeros((3, 90, 90, 90)))
    with pytest.raises(InputError, match="no valid"):
        texture.prepare_table(-np.ones((3, *merl.SHAPE)))


@pytest.mark.parametrize("alpha", [0.03, 0.1, 0.3])
def test_fit_lobe_recovers_ggx_roughness(alpha: float) -> None:
    data = texture.prepare_table(ggx_table(alpha, (0.9, 0.9, 0.9), (0.05, 0.05, 0.05)))
    fit = texture.fit_lobe(data)
    assert fit.alpha == pytest.approx(alpha, rel=0.35)
    assert fit.specular_probability > 0.5
    matte = texture.fit_lobe(texture.prepare_table(np.full((3, *merl.SHAPE), 0.2)))
    assert matte.specular_probability == pytest.approx(0.1)


# ------------------------------------------------------------------------------ camera


def test_ortho_camera_contract() -> None:
    c = cam.Camera("ortho")
    m = c.view_projection(1.0)
    pts = np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1], [0, 0, -1, 1]], float)
    ndc = (m @ pts.T).T
    ndc = ndc[:, :3] / ndc[:, 3:]
    assert np.allclose(ndc[0, :2], (1, 0)) and np.allclose(ndc[1, :2], (0, 1))
    assert ndc[2, 2] < ndc[3, 2]  # +z is nearer the camera
    wide = c.view_projection(2.0)  # the smaller side (height) spans [−1, 1]
    assert np.allclose((wide @ pts[1])[1], 1.0)
    assert np.allclose((wide @ pts[0])[0], 0.5)


def test_perspective_camera_frames_the_unit_sphere() -> None:
    c = cam.Camera("perspective", azimuth=40, elevation=25, fov=30)
    eye = c.eye()
    d = np.linalg.norm(eye)
    half_angle = np.degrees(np.arcsin(1.0 / d))
    assert half_angle == pytest.approx(
        np.degrees(np.arctan(0.85 * np.tan(np.radians(15)))), rel=0.05
    )
    assert np.allclose(-eye / d, c.forward())
    v = c.view_matrix()
    assert np.allclose(v @ np.append(eye, 1.0), (0, 0, 0, 1), atol=1e-9)
    with pytest.raises(InputError):
        cam.Camera("fisheye")  # type: ignore[arg-type]


@pytest.mark.parametrize("aspect", [1.0, 16 / 9, 0.6])
def test_framed_camera_fits_the_points(aspect: float) -> None:
    pts = meshes.teapot(subdivisions=4).positions.astype(np.float64)
    c = cam.Camera("perspective", azimuth=30, elevation=20).framed(pts, aspect, fill=0.9)
    assert c.distance is not None
    clip = (c.view_projection(aspect) @ np.c_[pts, np.ones(len(pts))].T).T
    ndc = clip[:, :2] / clip[:, 3:]
    # The widest point touches 90 % of the frame on one axis, nothing is outside.
    assert np.max(np.abs(ndc)) == pytest.approx(0.9, abs=1e-6)
    assert cam.Camera("ortho").framed(pts, aspect) == cam.Camera("ortho")
