"""Rendering tests against independent numpy evaluations (headless OpenGL).

Tolerances (measured on llvmpipe in brackets, at the sizes used here):

- Sphere under one directional light vs :func:`render_reference.trilinear_lookup`
  evaluated at each pixel centre, pixels with r < 0.97 of the disc:
  diffuse and smooth tables: median relative error < 0.5 % (≈ 0.02 %), 95th
  percentile < 1 % (≈ 0.2 %), total energy within 0.5 % (≈ 0.03 %); glossy: median
  < 1 % (≈ 0.05 %), p95 < 2 % (≈ 0.2 %), energy < 1 % (≈ 0.03 %); a mirror-like
  preset (chrome): median < 1 %, energy < 3 % (≈ 1 %).
- Furnace (radiance 1, no background) vs the directional albedo integrated in numpy:
  mean within 2 % (issue bar 4 %; ≈ 0.2 %), per-pixel median relative error < 4 %
  (≈ 1.5 % at 64 samples).
- A small bright environment patch vs the equivalent directional light: median
  relative error < 2 %; a Lambertian sphere in the sky vs numpy irradiance from the
  environment's texels: mean within 2 %, per-pixel median < 4 %.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from brdfedit import merl
from brdfedit.errors import InputError
from brdfedit.render import Camera, DirectionalLight, Renderer, lambertian_table
from brdfedit.render import environments as envs
from brdfedit.render.renderer import load_shader
from brdfedit.render.tonemap import to_display_uint8
from render_fixtures import compare_golden
from render_reference import (
    directional_albedo,
    ggx_table,
    ortho_sphere,
    probe_table,
    render_sphere_reference,
)

pytestmark = pytest.mark.gl

LIGHT = np.array([0.4, 0.5, 1.0]) / np.linalg.norm([0.4, 0.5, 1.0])


def _preset(name: str) -> npt.NDArray[np.float64]:
    from brdfedit import nbrdf

    return nbrdf.preset(name).rgb  # the datasets are required: an error is a failure


TABLES: dict[str, Any] = {
    "lambert": lambda: lambertian_table((0.7, 0.5, 0.3)),
    "probe": probe_table,
    "ggx-0.2": lambda: ggx_table(0.2, (0.9, 0.6, 0.3), (0.05, 0.05, 0.05)),
    "ggx-0.05": lambda: ggx_table(0.05, (0.9, 0.9, 0.9), (0.02, 0.02, 0.02)),
    "white-diffuse-bball": lambda: _preset("white-diffuse-bball"),
    "gold-metallic-paint": lambda: _preset("gold-metallic-paint"),
    "chrome": lambda: _preset("chrome"),
}
# (median, p95, energy) relative tolerances per kind of table.
DIFFUSE, GLOSSY, MIRROR = (0.005, 0.01, 0.005), (0.01, 0.02, 0.01), (0.01, None, 0.03)
TOLERANCE = {
    "lambert": DIFFUSE,
    "probe": DIFFUSE,
    "white-diffuse-bball": DIFFUSE,
    "ggx-0.2": GLOSSY,
    "ggx-0.05": GLOSSY,
    "gold-metallic-paint": GLOSSY,
    "chrome": MIRROR,
}


@pytest.fixture(scope="module")
def renderer(gl_ctx: Any) -> Any:
    """One small renderer shared by the module (each test sets what it needs)."""
    r = Renderer(gl_ctx, (96, 96), jitter=False)
    yield r
    r.release()


def _ortho(r: Renderer, size: int, env: Any, lights: list[DirectionalLight], **kw: Any) -> None:
    r.resize((size, size))
    r.jitter = kw.get("jitter", False)
    r.set_mesh("sphere")
    r.set_camera(Camera("ortho"))
    r.set_environment(env)
    r.set_env_rotation(kw.get("rotation", 0.0))
    r.set_lights(lights)
    r.set_background(kw.get("background", False))


def test_shader_sources_expand_includes() -> None:
    for name in ("shade.frag", "resolve.frag", "gbuffer.frag", "gbuffer.vert", "fullscreen.vert"):
        src = load_shader(name, {"N_LIGHTS": 2})
        assert src.startswith("#version 330 core\n#define N_LIGHTS 2\n")
        assert "#include" not in src
    assert "merl_eval" in load_shader("shade.frag")


@pytest.mark.parametrize("name", list(TABLES))
def test_directional_light_sphere_matches_numpy(gl: Any, renderer: Any, name: str) -> None:
    table = TABLES[name]()
    size = 96
    _ortho(renderer, size, "none", [DirectionalLight(tuple(LIGHT), 1.5)])
    renderer.set_material(table)
    renderer.render_samples(1)
    img = renderer.read_linear()
    ref, inside, radius = render_sphere_reference(table, size, LIGHT, 1.5)
    assert np.all(img[~inside] == 0)
    m = inside & (radius < 0.97) & (ref.mean(axis=-1) > 1e-4)
    rel = np.abs(img[m] - ref[m]) / np.maximum(ref[m], 1e-6)
    med_tol, p95_tol, energy_tol = TOLERANCE[name]
    assert np.median(rel) < med_tol
    if p95_tol is not None:
        assert np.percentile(rel, 95) < p95_tol
    assert abs(img[m].sum() / ref[m].sum() - 1.0) < energy_tol


@pytest.mark.parametrize(
    "name", ["lambert", "ggx-0.2", "ggx-0.05", "white-diffuse-bball", "gold-metallic-paint"]
)
def test_furnace_equals_directional_albedo(gl: Any, renderer: Any, name: str) -> None:
    table = TABLES[name]()
    size = 64
    _ortho(renderer, size, "furnace", [])
    renderer.set_material(table)
    renderer.render_samples(64)
    img = renderer.read_linear()
    normals, inside, radius = ortho_sphere(size)
    theta_o = np.arccos(np.clip(normals[..., 2], 0.0, 1.0))
    grid = np.linspace(0.0, np.radians(89.0), 24)
    albedo = directional_albedo(table, grid)
    ref = np.stack([np.interp(theta_o, grid, albedo[:, c]) for c in range(3)], axis=-1)
    m = inside & (radius < 0.95)
    assert abs(img[m].mean() / ref[m].mean() - 1.0) < 0.02
    assert np.median(np.abs(img[m] - ref[m]) / ref[m]) < 0.04
    if name == "lambert":  # a Lambertian surface in a furnace reflects its albedo
        assert np.allclose(img[m].mean(axis=0), (0.7, 0.5, 0.3), rtol=0.01)


def _patch_environment(direction: npt.NDArray[np.float64]) -> tuple[Any, float]:
    """A black 256×128 map with one 4×4-texel block of radiance 200 at ``direction``;
    returns it and the block's irradiance at normal incidence."""
    w, h = 256, 128
    u, v = envs.direction_to_uv(direction)
    x0, y0 = int(u * w) - 2, int(v * h) - 2
    img = np.zeros((h, w, 3), np.float32)
    img[y0 : y0 + 4, x0 : x0 + 4] = 200.0
    theta = (np.arange(y0, y0 + 4) + 0.5) / h * np.pi
    irradiance = 200.0 * 4 * np.sum((2 * np.pi / w) * (np.pi / h) * np.sin(theta))
    return envs.Environment(img, "patch"), float(irradiance)


@pytest.mark.parametrize("rotation", [0.0, 90.0])
def test_environment_patch_acts_like_a_directional_light(
    gl: Any, renderer: Any, rotation: float
) -> None:
    size = 64
    renderer.set_material(lambertian_table(0.6))
    d_map = np.array([0.3, 0.6, 0.74])
    d_map /= np.linalg.norm(d_map)
    env, irradiance = _patch_environment(d_map)
    # Turning the map by +90° about +y moves what it shows at +z towards +x.
    a = np.radians(rotation)
    turn = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    d_world = turn @ d_map
    _ortho(renderer, size, env, [], rotation=rotation)
    renderer.render_samples(32)
    img = renderer.read_linear()
    ref, inside, radius = render_sphere_reference(lambertian_table(0.6), size, d_world, irradiance)
    m = inside & (radius < 0.95) & (ref.mean(axis=-1) > 0.2 * ref.max())
    assert m.sum() > 200
    rel = np.abs(img[m] - ref[m]) / ref[m]
    assert np.median(rel) < 0.02


def test_lambertian_sphere_in_the_sky_matches_numpy_irradiance(gl: Any, renderer: Any) -> None:
    size = 48
    env = envs.sky(256)
    _ortho(renderer, size, env, [])
    renderer.set_material(lambertian_table(0.5))
    renderer.render_samples(96)
    img = renderer.read_linear()
    h, w = env.radiance.shape[:2]
    uu, vv = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    dirs = envs.uv_to_direction(uu, vv).reshape(-1, 3)
    d_omega = ((2 * np.pi / w) * (np.pi / h) * np.sin(vv * np.pi)).reshape(-1)
    radiance = env.radiance.reshape(-1, 3).astype(np.float64)
    normals, inside, radius = ortho_sphere(size)
    m = inside & (radius < 0.95)
    cos = np.clip(normals[m] @ dirs.T, 0.0, None)
    ref = 0.5 / np.pi * ((cos * d_omega) @ radiance)
    assert abs(img[m].mean() / ref.mean() - 1.0) < 0.02
    assert np.median(np.abs(img[m] - ref) / ref) < 0.04


def test_accumulation_resets_on_scene_changes_only(gl: Any, renderer: Any) -> None:
    _ortho(renderer, 32, "furnace", [])
    renderer.set_material(lambertian_table(0.5))
    assert renderer.render_samples(3) == 3 and renderer.sample_count == 3
    for change in (
        lambda: renderer.set_exposure(1.0),
        lambda: renderer.set_tonemap("linear"),
        lambda: renderer.set_background(True),
    ):
        change()
        assert renderer.sample_count == 3
    for change in (
        lambda: renderer.set_material(lambertian_table(0.4)),
        lambda: renderer.set_mesh("teapot"),
        lambda: renderer.set_environment("none"),
        lambda: renderer.set_env_rotation(10.0),
        lambda: renderer.set_lights([DirectionalLight((0, 1, 0))]),
        lambda: renderer.set_camera(azimuth=30.0),
        lambda: renderer.resize((40, 32)),
    ):
        renderer.reset()
        renderer.render_samples(2)
        assert renderer.sample_count == 2
        change()
        assert renderer.sample_count == 0
    renderer.set_exposure(0.0)
    renderer.set_tonemap("filmic")


def test_set_camera_from_eye_position(gl: Any, renderer: Any) -> None:
    renderer.set_camera(Camera())
    renderer.set_camera(eye=(0.0, 3.0, 3.0), fov=40.0)
    c = renderer.camera
    assert c.elevation == pytest.approx(45.0) and c.azimuth == pytest.approx(0.0)
    assert c.distance == pytest.approx(np.sqrt(18.0)) and c.fov == 40.0
    assert np.allclose(c.eye(), (0.0, 3.0, 3.0))
    with pytest.raises(InputError):
        renderer.set_camera(eye=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("curve", ["linear", "filmic"])
@pytest.mark.parametrize("exposure", [-1.0, 1.5])
def test_display_equals_numpy_tone_mapping(
    gl: Any, renderer: Any, curve: str, exposure: float
) -> None:
    _ortho(renderer, 48, "none", [DirectionalLight((0.3, 0.2, 1.0), 3.0)])
    renderer.set_material(ggx_table(0.2, (0.9, 0.6, 0.3), (0.2, 0.2, 0.2)))
    renderer.set_exposure(exposure)
    renderer.set_tonemap(curve)
    renderer.render_samples(1)
    linear, alpha, shown = renderer.read_linear(), renderer.read_alpha(), renderer.read_display()
    full = alpha > 0.999
    expected = to_display_uint8(linear[full], exposure, curve)
    assert np.max(np.abs(shown[full][:, :3].astype(int) - expected)) <= 1
    assert np.all(shown[full][:, 3] == 255)
    assert np.all(shown[alpha == 0][:, 3] == 0)
    renderer.set_exposure(0.0)
    renderer.set_tonemap("filmic")


def test_background_shown_or_transparent(gl: Any, renderer: Any) -> None:
    img = np.full((32, 64, 3), 0.2, np.float32)
    img[12:20, 28:36] = (0.9, 0.1, 0.05)  # what lies behind the object: −z
    env = envs.Environment(img, "marked")
    _ortho(renderer, 48, env, [], jitter=True, background=True)
    renderer.set_material(lambertian_table(0.5))
    renderer.render_samples(8)
    shown = renderer.read_display()
    assert np.all(shown[..., 3] == 255)
    corner = renderer.read_linear(background=True)[0, 0]
    assert np.allclose(corner, (0.9, 0.1, 0.05), rtol=1e-5)
    assert np.all(renderer.read_linear()[0, 0] == 0)  # background 0 without the option
    renderer.set_background(False)
    transparent = renderer.read_display()
    alpha = renderer.read_alpha()
    _, _, radius = ortho_sphere(48)
    assert np.all(transparent[radius > 1.05][:, 3] == 0)
    assert np.all(transparent[radius < 0.95][:, 3] == 255)
    edge = (radius > 0.99) & (radius < 1.01)
    assert np.any((alpha[edge] > 0.05) & (alpha[edge] < 0.95))  # anti-aliased silhouette


def test_invalid_entries_are_filled_before_upload(gl: Any, renderer: Any) -> None:
    table = ggx_table(0.2, (0.9, 0.6, 0.3), (0.1, 0.1, 0.1))
    valid = merl.geometric_mask()
    holed = np.where(valid[None], table, -1.0)
    _ortho(renderer, 48, "studio", [DirectionalLight(tuple(LIGHT))])
    renderer.set_material(holed, valid)
    renderer.render_samples(4)
    a = renderer.read_linear()
    renderer.set_material(merl.MerlBRDF.from_rgb(np.abs(holed), valid=valid))
    renderer.render_samples(4)
    b = renderer.read_linear()
    assert np.all(np.isfinite(a)) and a.min() >= 0
    assert np.array_equal(a, b)


def test_teapot_has_no_holes_or_nans(gl: Any, renderer: Any) -> None:
    renderer.resize((96, 72))
    renderer.jitter = False
    renderer.set_mesh("teapot")
    renderer.set_camera(Camera(azimuth=30, elevation=35))
    renderer.set_environment("furnace")
    renderer.set_lights([])
    renderer.set_material(lambertian_table(0.5))
    renderer.render_samples(16)
    img, alpha = renderer.read_linear(), renderer.read_alpha()
    assert np.all(np.isfinite(img))
    covered = alpha > 0.5
    assert covered.mean() > 0.1
    # Lambertian in a furnace: radiance = albedo wherever the surface is seen, from
    # either side (the inside of the opening included); a wrong normal would be dark.
    assert img[covered].min() > 0.3
    assert img[covered].mean() == pytest.approx(0.5, rel=0.02)


def test_user_mesh_renders_like_the_sphere(gl: Any, renderer: Any, tmp_path: Any) -> None:
    import trimesh

    path = tmp_path / "ico.obj"
    trimesh.creation.icosphere(subdivisions=4).export(path)
    _ortho(renderer, 64, "none", [DirectionalLight(tuple(LIGHT))])
    renderer.set_mesh(str(path))
    renderer.set_material(lambertian_table(0.8))
    renderer.render_samples(1)
    img = renderer.read_linear()
    ref, inside, radius = render_sphere_reference(lambertian_table(0.8), 64, LIGHT)
    m = inside & (radius < 0.9) & (ref.mean(axis=-1) > 0.05)
    assert np.median(np.abs(img[m] - ref[m]) / ref[m]) < 0.02


def test_draw_into_a_framebuffer_matches_read_display(gl: Any, renderer: Any) -> None:
    _ortho(renderer, 40, "studio", [], background=True)
    renderer.set_material(lambertian_table(0.5))
    renderer.render_samples(2)
    target = gl.simple_framebuffer((40, 40), components=4)
    renderer.draw(target)
    drawn = np.frombuffer(target.read(components=4), np.uint8).reshape(40, 40, 4)[::-1]
    assert np.array_equal(drawn, renderer.read_display())
    assert renderer.display_texture.size == (40, 40) and renderer.texture_id > 0
    target.release()


def test_setter_validation(gl: Any, renderer: Any) -> None:
    with pytest.raises(InputError):
        renderer.set_material(np.zeros((3, 90, 90)))
    with pytest.raises(InputError):
        renderer.set_lights([DirectionalLight((0, 0, 0))])
    with pytest.raises(InputError):
        renderer.set_lights([DirectionalLight((0, 0, 1))] * 9)
    with pytest.raises(InputError):
        renderer.set_tonemap("reinhard")
    with pytest.raises(InputError):
        renderer.resize((0, 10))
    with pytest.raises(InputError):
        renderer.set_exposure(float("nan"))


@pytest.mark.parametrize(
    ("name", "mesh", "env", "table"),
    [
        ("teapot-studio-gold", "teapot", "studio", "ggx-0.2"),
        ("sphere-sky-probe", "sphere", "sky", "probe"),
    ],
)
def test_golden_images(
    gl: Any, renderer: Any, regen_golden: bool, name: str, mesh: str, env: str, table: str
) -> None:
    renderer.resize((128, 128))
    renderer.jitter = True
    renderer.set_mesh(mesh)
    renderer.set_environment(env)
    renderer.set_env_rotation(0.0)
    renderer.set_lights([])
    renderer.set_camera(Camera(azimuth=25, elevation=20))
    renderer.set_background(True)
    renderer.set_material(TABLES[table]())
    renderer.render_samples(16)
    compare_golden(gl, name, renderer.read_display(), regen_golden)


def test_render_still_for_thumbnails(gl: Any) -> None:
    from brdfedit.render import render_still

    result = render_still(
        lambertian_table(0.5), environment="furnace", size=(24, 20), spp=4, ctx=gl,
        camera=Camera("ortho"), background=False,
    )  # fmt: skip
    assert result.display.shape == (20, 24, 4) and result.linear.shape == (20, 24, 3)
    assert result.samples == 4
    inside = result.alpha > 0.999
    assert result.linear[inside].mean() == pytest.approx(0.5, rel=0.05)


@pytest.mark.parametrize("rotation", [0.0, 40.0])
def test_perspective_background_directions(gl: Any, renderer: Any, rotation: float) -> None:
    # An environment whose bilinear lookup returns (u, v, ½) exactly: it reveals the
    # direction each background pixel looks in.
    w, h = 128, 64
    uu, vv = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    img = np.stack([uu, vv, np.full_like(uu, 0.5)], axis=-1).astype(np.float32)
    width, height = 64, 48
    renderer.resize((width, height))
    renderer.jitter = False
    renderer.set_mesh("sphere")
    renderer.set_environment(envs.Environment(img, "uv"))
    renderer.set_env_rotation(rotation)
    renderer.set_lights([])
    renderer.set_camera(Camera("perspective", azimuth=-60.0, elevation=10.0, fov=50.0))
    renderer.set_material(lambertian_table(0.5))
    renderer.render_samples(1)
    shown = renderer.read_linear(background=True)
    alpha = renderer.read_alpha()
    cam = renderer.view_camera
    f = cam.forward()
    right = np.cross(f, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    hx, hy = cam.half_extents(width / height)
    a = np.radians(rotation)
    to_map = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]).T
    checked = 0
    for row, col in [(0, 0), (0, width - 1), (height - 1, 0), (height - 1, width - 1), (5, 30)]:
        if alpha[row, col] > 0:
            continue
        x = ((col + 0.5) / width * 2 - 1) * hx
        y = (1 - (row + 0.5) / height * 2) * hy
        d = to_map @ (f + x * right + y * up)
        u, v = envs.direction_to_uv(d)
        if not (1 / w < u < 1 - 1 / w and 1 / h < v < 1 - 1 / h):
            continue  # bilinear wrap or clamp region
        assert np.allclose(shown[row, col], (u, v, 0.5), atol=2e-3)
        checked += 1
    assert checked >= 3


def test_kept_geometry_gives_the_picture_of_a_fresh_renderer(gl: Any) -> None:
    # The unjittered pass reuses its geometry while only the material changes; any
    # change of camera, mesh or size must draw it again.
    kept = Renderer(gl, (48, 40))
    try:
        kept.set_environment("studio")
        kept.set_material(lambertian_table(0.3))
        kept.render_samples(3)
        steps: list[Any] = [
            lambda r: r.set_material(ggx_table(0.2, (0.9, 0.6, 0.3), (0.05, 0.05, 0.05))),
            lambda r: r.set_camera(azimuth=40.0, elevation=25.0),
            lambda r: r.set_mesh("teapot"),
            lambda r: r.resize((40, 48)),
        ]
        for i, step in enumerate(steps):
            step(kept)
            kept.render_samples(2)
            fresh = Renderer(gl, (48, 40))
            try:
                fresh.set_environment("studio")
                for s in steps[: i + 1]:
                    s(fresh)
                fresh.render_samples(2)
                assert np.allclose(kept.read_linear(), fresh.read_linear(), rtol=1e-6, atol=1e-7)
            finally:
                fresh.release()
    finally:
        kept.release()


def test_copy_picture_into_the_same_and_a_larger_size(gl: Any, renderer: Any) -> None:
    _ortho(renderer, 32, "studio", [DirectionalLight(tuple(LIGHT), 1.5)])
    renderer.set_material(ggx_table(0.2, (0.9, 0.6, 0.3), (0.05, 0.05, 0.05)))
    renderer.render_samples(2)
    picture = renderer.read_display().astype(np.int16)
    for scale in (1, 2):
        side = 32 * scale
        tex = gl.texture((side, side), 4)
        fbo = gl.framebuffer([tex])
        try:
            renderer.copy_picture(fbo)
            data = np.frombuffer(fbo.read(components=4), dtype=np.uint8)
            copy = data.reshape(side, side, 4)[::-1].astype(np.int16)
        finally:
            fbo.release()
            tex.release()
        if scale == 1:
            assert np.array_equal(copy, picture)  # a copy, not a second resolve
        else:
            assert np.abs(copy - _bilinear_2x(picture)).max() <= 2


def _bilinear_2x(a: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """Twice the size by bilinear filtering between texel centres, edges clamped."""
    n = a.shape[0]
    x = np.clip((np.arange(2 * n) + 0.5) / 2 - 0.5, 0.0, n - 1.0)
    lo = np.floor(x).astype(int)
    hi = np.minimum(lo + 1, n - 1)
    f = (x - lo)[:, None, None]
    rows = a[lo] * (1 - f) + a[hi] * f
    f = f.reshape(1, -1, 1)
    return np.rint(rows[:, lo] * (1 - f) + rows[:, hi] * f)


def test_an_edit_reaches_the_recorded_screen_in_one_quick_pass(gl: Any) -> None:
    # The editor records the viewport's texture before a late edit arrives; the edit
    # must reach that very texture, through one pass of the quick tier.
    from brdfedit.gui.viewport import Viewport

    viewport = Viewport(gl, (96, 96))
    viewport.set_options(mesh="sphere", environment="studio")
    viewport.set_material(lambertian_table(0.1), 1)
    viewport.update(ab=False)
    name = viewport.texture_id()
    before = viewport.read_display().astype(np.int16)
    viewport.set_material(lambertian_table(0.8), 2)
    assert viewport.refresh_shown()
    quick = viewport.quick.renderer
    assert viewport.displayed_version == 2 and quick.passes == 1
    assert viewport.texture_id() == name
    after = viewport.read_display().astype(np.int16)
    assert after[..., :3].mean() > before[..., :3].mean() + 5.0  # the brighter table
    if quick.size == viewport.full.size:
        assert np.array_equal(after, quick.read_display().astype(np.int16))
    assert not viewport.refresh_shown()  # nothing newer: no pass
