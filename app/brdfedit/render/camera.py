"""Orbit cameras: perspective, and an orthographic technical view.

World space is y-up. With azimuth = elevation = 0 the camera sits on +z looking along
−z, +x to the right and +y up; azimuth turns it about +y towards +x, elevation raises
it. Orthographic framing: the smaller image side spans [−extent, extent] around the
target, so a unit sphere at the origin with extent 1 fills a square frame [−1, 1]².
Perspective framing: with ``distance=None`` the camera backs off until a sphere of
the scene radius fills about 85 % of the smaller field of view; :meth:`Camera.framed`
instead fits given points (a mesh's vertices) tightly into the frame.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import numpy.typing as npt

from ..errors import InputError

__all__ = ["MAX_FOV", "MIN_FOV", "PROJECTIONS", "Camera"]

PROJECTIONS: tuple[str, ...] = ("perspective", "ortho")
#: The perspective field of view is in [MIN_FOV, MAX_FOV) degrees.
MAX_FOV = 170.0
#: Narrowest perspective field of view, degrees: the eye then stands about 13,500
#: scene radii away, where float32 depth and positions still resolve the scene. A
#: narrower one (1e-300) made near == far (a division by zero) or a NaN distance.
MIN_FOV = 0.01

Matrix = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Camera:
    """An orbit camera around a target.

    Attributes
    ----------
    projection
        ``"perspective"`` or ``"ortho"``.
    azimuth, elevation
        Orbit angles in degrees (elevation is kept within ±89.9°).
    distance
        Eye–target distance in scene units; ``None`` frames the scene automatically.
    fov
        Field of view of the smaller image side, degrees (perspective), in [0.01, 170).
    extent
        Half-size of the smaller image side (orthographic), scene units.
    target
        The point looked at.
    """

    projection: Literal["perspective", "ortho"] = "perspective"
    azimuth: float = 0.0
    elevation: float = 0.0
    distance: float | None = None
    fov: float = 30.0
    extent: float = 1.0
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.projection not in PROJECTIONS:
            raise InputError(f"projection must be one of {PROJECTIONS}, got {self.projection!r}")
        if not MIN_FOV <= self.fov < MAX_FOV:
            raise InputError(
                f"field of view must be in [{MIN_FOV:g}, {MAX_FOV:g}) degrees, got {self.fov!r}"
            )
        if not self.extent > 0.0:
            raise InputError(f"orthographic extent must be > 0, got {self.extent}")
        if self.distance is not None and not self.distance > 0.0:
            raise InputError(f"camera distance must be > 0, got {self.distance}")

    def with_(self, **changes: object) -> Camera:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]

    def framed(self, points: npt.ArrayLike, aspect: float, fill: float = 0.9) -> Camera:
        """A copy whose distance makes ``points`` (n, 3) fill ``fill`` of the frame.

        Only for a perspective camera without a set distance; others are returned as
        they are. The distance never brings the eye closer than 1.2 × the points'
        largest distance from the target.
        """
        if self.projection != "perspective" or self.distance is not None:
            return self
        p = np.asarray(points, dtype=np.float64) - np.asarray(self.target, dtype=np.float64)
        f = self.forward()
        right = np.cross(f, np.array([0.0, 1.0, 0.0]))
        right /= np.linalg.norm(right)
        up = np.cross(right, f)
        hx, hy = self.half_extents(aspect)
        # A point at lateral offset x and depth (d + p·f) is inside when
        # |x| <= fill·hx·(d + p·f), hence d >= |x|/(fill·hx) − p·f.
        need = np.maximum(np.abs(p @ right) / (fill * hx), np.abs(p @ up) / (fill * hy)) - p @ f
        radius = float(np.sqrt(np.max(np.sum(p * p, axis=1)))) if len(p) else 1.0
        return self.with_(distance=max(float(np.max(need)), 1.2 * radius, 1e-3))

    def eye_distance(self, scene_radius: float = 1.0) -> float:
        """Distance from the target to the eye."""
        if self.distance is not None:
            return float(self.distance)
        if self.projection == "ortho":
            return 2.0 * scene_radius + 1.0
        return scene_radius / 0.85 / np.sin(np.radians(self.fov) / 2.0)

    def forward(self) -> npt.NDArray[np.float64]:
        """Unit viewing direction (from the eye towards the target)."""
        az = np.radians(self.azimuth)
        el = np.radians(np.clip(self.elevation, -89.9, 89.9))
        back = np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
        return -back

    def eye(self, scene_radius: float = 1.0) -> npt.NDArray[np.float64]:
        """Eye position."""
        return np.asarray(self.target, dtype=np.float64) - self.forward() * self.eye_distance(
            scene_radius
        )

    def view_matrix(self, scene_radius: float = 1.0) -> Matrix:
        """World → camera (right-handed, camera looks along its −z)."""
        f = self.forward()
        right = np.cross(f, np.array([0.0, 1.0, 0.0]))
        right /= np.linalg.norm(right)
        up = np.cross(right, f)
        eye = self.eye(scene_radius)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = right, up, -f
        m[:3, 3] = -m[:3, :3] @ eye
        return m

    def half_extents(self, aspect: float, scene_radius: float = 1.0) -> tuple[float, float]:
        """Half width and half height of the view at unit distance (perspective) or in
        scene units (orthographic), for width/height ``aspect``."""
        base = (
            self.extent if self.projection == "ortho" else float(np.tan(np.radians(self.fov) / 2))
        )
        if aspect >= 1.0:
            return base * aspect, base
        return base, base / aspect

    def projection_matrix(
        self, aspect: float, scene_radius: float = 1.0, jitter_ndc: tuple[float, float] = (0, 0)
    ) -> Matrix:
        """Camera → clip space (OpenGL conventions), with an optional NDC offset."""
        d = self.eye_distance(scene_radius)
        near = max(d - 1.5 * scene_radius, 1e-3 * d)
        far = d + 1.5 * scene_radius
        hx, hy = self.half_extents(aspect, scene_radius)
        p = np.zeros((4, 4))
        if self.projection == "ortho":
            p[0, 0], p[1, 1] = 1.0 / hx, 1.0 / hy
            p[2, 2] = -2.0 / (far - near)
            p[2, 3] = -(far + near) / (far - near)
            p[3, 3] = 1.0
        else:
            p[0, 0], p[1, 1] = 1.0 / hx, 1.0 / hy
            p[2, 2] = -(far + near) / (far - near)
            p[2, 3] = -2.0 * far * near / (far - near)
            p[3, 2] = -1.0
        shift = np.eye(4)
        shift[0, 3], shift[1, 3] = jitter_ndc
        return shift @ p

    def view_projection(
        self, aspect: float, scene_radius: float = 1.0, jitter_ndc: tuple[float, float] = (0, 0)
    ) -> Matrix:
        """World → clip space."""
        return self.projection_matrix(aspect, scene_radius, jitter_ndc) @ self.view_matrix(
            scene_radius
        )
