"""What the renderer shows and how: camera, lights, environment, mesh, picture settings
and the progressive sample count. Pure Python (no GL); :mod:`.gpu` draws it.

Two counters tell the GPU side what to redo:

- :attr:`Scene.geometry_version` changes with whatever moves pixels on the mesh
  (mesh, camera, size), so the geometry buffer of the unjittered pass can be kept
  while only the material or the lighting changes — the editor's slider case;
- :attr:`Scene.picture_version` changes with anything the resolved picture shows
  (a pass, a reset, exposure, tone curve, background), so a picture is resolved
  again only when it would differ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from .camera import Camera
from .environments import Environment
from .meshes import Mesh
from .texture import MAX_RENDER_VALUE
from .tonemap import TONEMAPS

__all__ = ["MAX_EXPOSURE_EV", "MAX_LIGHTS", "MAX_SIZE", "DirectionalLight", "Scene", "parse_size"]

#: Most directional lights in a scene.
MAX_LIGHTS = 8
#: Largest image side, pixels.
MAX_SIZE = 8192
#: Largest exposure magnitude, EV stops.
MAX_EXPOSURE_EV = 64.0
#: Most environment sample pairs per pixel in one pass.
MAX_SAMPLES_PER_PASS = 1024
#: Golden-ratio (R2) sub-pixel jitter; pass 0 is the pixel centre.
_JITTER_A = (0.7548776662466927, 0.5698402909980532)


@dataclass(frozen=True)
class DirectionalLight:
    """A light at infinity.

    Attributes
    ----------
    direction
        World direction *towards* the light (normalised on use).
    intensity
        Irradiance at normal incidence: a scalar (white) or an RGB triple, ≥ 0.
    """

    direction: tuple[float, float, float]
    intensity: float | tuple[float, float, float] = 1.0

    def unit_direction(self) -> npt.NDArray[np.float64]:
        """The direction towards the light, unit length."""
        d = np.asarray(self.direction, dtype=np.float64)
        # Scaled by the largest component first: (1e308, 1e308, 1e308) overflowed the
        # norm (a RuntimeWarning, then "must be a non-zero vector").
        peak = float(np.max(np.abs(d))) if d.size and np.all(np.isfinite(d)) else 0.0
        d = d / peak if peak > 0 else d
        norm = float(np.linalg.norm(d)) if peak > 0 else 0.0
        if not np.isfinite(norm) or norm <= 0:
            raise InputError(f"light direction must be a non-zero vector, got {self.direction}")
        return d / norm

    def rgb(self) -> npt.NDArray[np.float64]:
        """The intensity as RGB, each in [0, :data:`~brdfedit.render.texture.MAX_RENDER_VALUE`].

        Raises
        ------
        InputError
            For a negative or non-finite intensity, or one beyond that cap (the
            picture would overflow float32).
        """
        value = np.broadcast_to(np.asarray(self.intensity, dtype=np.float64), (3,))
        if not np.all(np.isfinite(value)) or np.any(value < 0):
            raise InputError(f"light intensity must be finite and >= 0, got {self.intensity}")
        if np.any(value > MAX_RENDER_VALUE):
            raise InputError(
                f"light intensity must be <= {MAX_RENDER_VALUE:g}, got {self.intensity}"
            )
        return value.copy()


def parse_size(size: tuple[int, int] | Sequence[int]) -> tuple[int, int]:
    """(width, height) in pixels, each within 1..:data:`MAX_SIZE`."""
    w, h = (int(v) for v in size)
    if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
        raise InputError(f"image size must be within 1..{MAX_SIZE} per side, got {w}x{h}")
    return w, h


def _finite(value: float, what: str) -> float:
    out = float(value)
    if not np.isfinite(out):
        raise InputError(f"{what} must be finite, got {value}")
    return out


class Scene:
    """The renderer's scene and accumulation state (see the module docstring).

    Setters validate their input and return whether anything changed that needs the
    accumulation restarted; the caller (:class:`~brdfedit.render.renderer.Renderer`)
    then resets it. Picture settings (exposure, tone curve, background) never do.

    Parameters
    ----------
    size
        (width, height) in pixels.
    samples_per_pass
        Environment sample pairs per pixel in one pass, 1..1024.
    jitter
        Whether passes after the first move the camera by a sub-pixel offset.
    """

    def __init__(
        self,
        size: tuple[int, int] | Sequence[int] = (512, 512),
        samples_per_pass: int = 1,
        jitter: bool = True,
    ) -> None:
        if not 1 <= int(samples_per_pass) <= MAX_SAMPLES_PER_PASS:
            raise InputError(
                f"samples_per_pass must be in 1..{MAX_SAMPLES_PER_PASS}, got {samples_per_pass}"
            )
        self.samples_per_pass = int(samples_per_pass)
        self.jitter = bool(jitter)
        self.size = parse_size(size)
        self.camera = Camera()
        self.lights: tuple[DirectionalLight, ...] = ()
        self.env_rotation = 0.0
        self.exposure = 0.0
        self.tonemap = "filmic"
        self.background = True
        self.mesh: Mesh | None = None
        self.environment: Environment | None = None
        #: Passes accumulated since the last reset.
        self.passes = 0
        self.geometry_version = 0
        self.picture_version = 0
        self._framed_key: tuple[Any, ...] | None = None
        self._framed = self.camera

    # --- changes (each returns whether the accumulation must restart) -------------

    def set_jitter(self, value: bool) -> bool:
        changed = bool(value) != self.jitter
        self.jitter = bool(value)
        return changed

    def _move(self, name: str, value: Any) -> bool:
        """Set a field that moves pixels on the mesh; whether it changed."""
        if getattr(self, name) is value or getattr(self, name) == value:
            return False
        setattr(self, name, value)
        self.geometry_version += 1
        return True

    def set_size(self, size: tuple[int, int] | Sequence[int]) -> bool:
        return self._move("size", parse_size(size))

    def set_mesh(self, mesh: Mesh) -> bool:
        return self._move("mesh", mesh)

    def set_environment(self, env: Environment) -> bool:
        self.environment = env
        return True

    def set_env_rotation(self, degrees: float) -> bool:
        value = _finite(degrees, "environment rotation")
        changed = value != self.env_rotation
        self.env_rotation = value
        return changed

    def set_lights(self, lights: Sequence[DirectionalLight]) -> bool:
        lights = tuple(lights)
        if len(lights) > MAX_LIGHTS:
            raise InputError(f"at most {MAX_LIGHTS} directional lights, got {len(lights)}")
        for light in lights:
            light.unit_direction()
            light.rgb()
        self.lights = lights
        return True

    def set_camera(
        self,
        camera: Camera | None = None,
        *,
        eye: Sequence[float] | None = None,
        target: Sequence[float] | None = None,
        **fields: Any,
    ) -> bool:
        """See :meth:`brdfedit.render.renderer.Renderer.set_camera`."""
        cam = camera if camera is not None else self.camera
        changes: dict[str, Any] = dict(fields)
        if target is not None:
            changes["target"] = tuple(float(v) for v in target)
        if eye is not None:
            centre = np.asarray(changes.get("target", cam.target), dtype=np.float64)
            offset = np.asarray(eye, dtype=np.float64) - centre
            dist = float(np.linalg.norm(offset))
            if not np.isfinite(dist) or dist <= 0:
                raise InputError(f"camera eye must differ from the target, got {tuple(eye)}")
            changes["azimuth"] = float(np.degrees(np.arctan2(offset[0], offset[2])))
            changes["elevation"] = float(np.degrees(np.arcsin(np.clip(offset[1] / dist, -1, 1))))
            changes["distance"] = dist
        return self._move("camera", cam.with_(**changes) if changes else cam)

    # --- picture settings (no reset) ---------------------------------------------

    def set_exposure(self, ev: float) -> None:
        value = float(ev)
        if not np.isfinite(value) or abs(value) > MAX_EXPOSURE_EV:
            raise InputError(f"exposure must be a finite EV within ±{MAX_EXPOSURE_EV:g}, got {ev}")
        self.exposure = value
        self.picture_version += 1

    def set_tonemap(self, curve: str) -> None:
        if curve not in TONEMAPS:
            raise InputError(f"tone curve must be one of {TONEMAPS}, got {curve!r}")
        self.tonemap = curve
        self.picture_version += 1

    def set_background(self, show: bool) -> None:
        self.background = bool(show)
        self.picture_version += 1

    # --- accumulation -------------------------------------------------------------

    def reset(self) -> None:
        """Forget the accumulated passes."""
        self.passes = 0
        self.picture_version += 1

    def add_pass(self) -> None:
        """Count one more pass."""
        self.passes += 1
        self.picture_version += 1

    @property
    def sample_count(self) -> int:
        """Samples per pixel accumulated since the last reset."""
        return self.passes * self.samples_per_pass

    # --- derived ------------------------------------------------------------------

    @property
    def aspect(self) -> float:
        """Width over height."""
        w, h = self.size
        return w / h

    @property
    def scene_radius(self) -> float:
        """Radius of the mesh's bounding sphere (> 0)."""
        return max(self.mesh.radius, 1e-6) if self.mesh is not None else 1.0

    @property
    def env_on(self) -> bool:
        """Whether the environment lights the object (a black one does not)."""
        return self.environment is not None and not self.environment.is_black

    def view_camera(self) -> Camera:
        """The camera as used: a perspective camera without a distance is framed on the
        mesh (its vertices fill 90 % of the frame's smaller side)."""
        key = (self.camera, self.size, self.mesh)
        if self._framed_key != key:
            positions = self.mesh.positions if self.mesh is not None else np.zeros((1, 3))
            self._framed = self.camera.framed(positions, self.aspect)
            self._framed_key = key
        return self._framed

    def jitter_offset(self, k: int) -> tuple[float, float]:
        """Sub-pixel offset of pass ``k`` in normalised device units (0 for pass 0)."""
        if not self.jitter:
            return 0.0, 0.0
        w, h = self.size
        jx = (0.5 + k * _JITTER_A[0]) % 1.0 - 0.5
        jy = (0.5 + k * _JITTER_A[1]) % 1.0 - 0.5
        return 2 * jx / w, 2 * jy / h

    def env_matrix(self) -> npt.NDArray[np.float64]:
        """World → environment rotation (the inverse of turning the map by the angle)."""
        a = np.radians(self.env_rotation)
        c, s = np.cos(a), np.sin(a)
        turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return turn.T

    def light_arrays(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """Directions and RGB intensities of the lights, each (:data:`MAX_LIGHTS`, 3)."""
        dirs = np.zeros((MAX_LIGHTS, 3), dtype=np.float32)
        rgbs = np.zeros((MAX_LIGHTS, 3), dtype=np.float32)
        for i, light in enumerate(self.lights):
            dirs[i] = light.unit_direction()
            rgbs[i] = light.rgb()
        return dirs, rgbs
