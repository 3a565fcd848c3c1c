"""The renderer's scene state (no GL): what restarts the accumulation, what keeps the
geometry, and the derived matrices, against their definitions."""

from __future__ import annotations

import numpy as np
import pytest

from brdfedit.errors import InputError
from brdfedit.render import Camera, DirectionalLight
from brdfedit.render.meshes import uv_sphere
from brdfedit.render.scene import MAX_LIGHTS, Scene
from brdfedit.render.texture import MAX_RENDER_VALUE


def test_geometry_version_follows_what_moves_pixels() -> None:
    scene = Scene((64, 48))
    scene.set_mesh(uv_sphere())
    version = scene.geometry_version
    # Lighting and picture settings leave the geometry as it is.
    assert scene.set_env_rotation(20.0) and scene.set_lights([DirectionalLight((0, 1, 0))])
    scene.set_exposure(1.0)
    scene.set_tonemap("linear")
    scene.set_background(False)
    assert scene.geometry_version == version
    # The same camera or size again changes nothing.
    assert not scene.set_camera(Camera()) and not scene.set_size((64, 48))
    assert not scene.set_env_rotation(20.0)
    assert scene.geometry_version == version
    for change in (
        lambda: scene.set_camera(azimuth=30.0),
        lambda: scene.set_size((32, 32)),
        lambda: scene.set_mesh(uv_sphere()),
    ):
        assert change()
        assert scene.geometry_version == version + 1
        version = scene.geometry_version


def test_picture_version_and_sample_count() -> None:
    scene = Scene((8, 8), samples_per_pass=4)
    seen = {scene.picture_version}
    for change in (scene.add_pass, scene.add_pass, lambda: scene.set_exposure(0.5)):
        change()
        assert scene.picture_version not in seen
        seen.add(scene.picture_version)
    assert scene.passes == 2 and scene.sample_count == 8
    scene.reset()
    assert scene.passes == 0 and scene.picture_version not in seen


def test_jitter_stays_within_a_pixel_and_pass_zero_is_centred() -> None:
    w, h = 40, 20
    scene = Scene((w, h))
    assert scene.jitter_offset(0) == (0.0, 0.0)
    offsets = np.array([scene.jitter_offset(k) for k in range(1, 200)])
    # Normalised device units: a pixel is 2/w wide, so |offset| ≤ half of it.
    assert np.all(np.abs(offsets[:, 0]) <= 1.0 / w) and np.all(np.abs(offsets[:, 1]) <= 1.0 / h)
    assert len({tuple(o) for o in offsets}) == len(offsets)  # no repeats
    scene.set_jitter(False)
    assert scene.jitter_offset(7) == (0.0, 0.0)


@pytest.mark.parametrize("degrees", [0.0, 90.0, -35.0])
def test_environment_turn(degrees: float) -> None:
    scene = Scene()
    scene.set_env_rotation(degrees)
    m = scene.env_matrix()
    assert np.allclose(m @ m.T, np.eye(3)) and np.linalg.det(m) == pytest.approx(1.0)
    # What the map shows at +z is seen, after the turn, in the world direction
    # (sin a, 0, cos a): by +90° at +x.
    a = np.radians(degrees)
    assert np.allclose(m @ np.array([np.sin(a), 0.0, np.cos(a)]), (0.0, 0.0, 1.0))


def test_light_arrays_and_validation() -> None:
    scene = Scene()
    scene.set_lights([DirectionalLight((0, 0, 2), (1.0, 2.0, 3.0)), DirectionalLight((3, 4, 0))])
    dirs, rgbs = scene.light_arrays()
    assert dirs.shape == rgbs.shape == (MAX_LIGHTS, 3)
    assert np.allclose(dirs[:2], [(0, 0, 1), (0.6, 0.8, 0)]) and not dirs[2:].any()
    assert np.allclose(rgbs[:2], [(1, 2, 3), (1, 1, 1)])
    with pytest.raises(InputError, match="at most"):
        scene.set_lights([DirectionalLight((0, 0, 1))] * (MAX_LIGHTS + 1))
    # A light the float32 picture cannot hold is refused here, not only by the CLI:
    # 1e300 would be Inf in light_arrays.
    assert scene.set_lights([DirectionalLight((0, 0, 1), MAX_RENDER_VALUE)])
    for huge in (1e300, (1.0, 1.0, 1e13)):
        with pytest.raises(InputError, match="intensity must be <="):
            scene.set_lights([DirectionalLight((0, 0, 1), huge)])
    with pytest.raises(InputError, match="exposure"):
        scene.set_exposure(float("inf"))
    with pytest.raises(InputError, match="rotation"):
        scene.set_env_rotation(float("nan"))
    with pytest.raises(InputError, match="size"):
        scene.set_size((0, 10))
