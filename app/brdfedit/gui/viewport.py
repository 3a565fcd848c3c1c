"""The viewport: the renderer inside the window, an orbit camera and progressive refinement.

:class:`Viewport` keeps two renderers of the edited material: a *quick* one at a
reduced resolution that shows every change at once while the user drags or orbits,
and a *full* one that takes over when the user is idle and refines the picture
progressively (Monte-Carlo samples accumulate). A third renders the original for the
A/B view. The panel always shows one *screen* texture at the full resolution, into
which the tier shown is copied (filtered) whenever its picture changed: so an edit that
arrives after the panel was laid out still reaches the frame, through one cheap pass of
the quick tier (:meth:`Viewport.refresh_shown`). Each renderer gets the newest table,
camera and view options only when it is about to draw, and the resolutions adapt to
the measured cost of a sample pass so a frame stays within its time budget — on a GPU
that is the panel's size, on a software rasteriser (llvmpipe) a fraction of it. When
no GL renderer can be made the editor falls back to a small CPU preview.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BrdfEditError
from . import backend
from .display import DisplayTable

__all__ = ["FRAME_BUDGET_MS", "IDLE_AFTER_S", "MAX_SAMPLES", "OrbitCamera", "Viewport"]

#: Time spent on sample passes per frame while idle, milliseconds.
FRAME_BUDGET_MS = 60.0
#: Time one quick pass may take while the user interacts, milliseconds.
QUICK_BUDGET_MS = 12.0
#: Seconds without a change after which the full-resolution picture takes over.
IDLE_AFTER_S = 0.35
#: Samples per pixel after which the picture counts as converged and rendering stops.
MAX_SAMPLES = 1024
#: Smallest and largest render sides, pixels.
MIN_SIDE, MAX_SIDE = 96, 1024


@dataclass
class OrbitCamera:
    """A camera orbiting the object.

    Attributes
    ----------
    yaw, pitch
        Azimuth about +y and elevation above the horizon, degrees (pitch within ±85°).
    zoom
        Distance as a multiple of the distance that frames the object (< 1: closer).
    fov
        Field of view of the smaller image side, degrees.
    """

    yaw: float = 25.0
    pitch: float = 15.0
    zoom: float = 1.0
    fov: float = 30.0

    def orbit(self, dx: float, dy: float) -> None:
        """Rotate by a mouse drag of ``(dx, dy)`` pixels (drag right turns the object right)."""
        self.yaw = (self.yaw - 0.4 * dx + 180.0) % 360.0 - 180.0
        self.pitch = float(np.clip(self.pitch + 0.4 * dy, -85.0, 85.0))

    def zoom_by(self, wheel: float) -> None:
        """Move closer (wheel > 0) or away, geometrically."""
        self.zoom = float(np.clip(self.zoom * math.pow(0.9, wheel), 0.35, 4.0))

    def render_camera(self, scene_radius: float) -> Any:
        """The renderer's :class:`~brdfedit.render.camera.Camera` for this view."""
        from ..render import Camera

        framed = Camera("perspective", fov=self.fov).eye_distance(scene_radius)
        return Camera(
            "perspective",
            azimuth=self.yaw,
            elevation=self.pitch,
            distance=framed * self.zoom,
            fov=self.fov,
        )

    def key(self) -> tuple[float, ...]:
        """A value that changes whenever the view changes."""
        return (round(self.yaw, 4), round(self.pitch, 4), round(self.zoom, 5), self.fov)


class CpuPreview:
    """Stand-in renderer: a CPU-shaded sphere under a head light, in a GL texture."""

    def __init__(self, ctx: Any, size: tuple[int, int]) -> None:
        self.ctx = ctx
        self.size = (min(size), min(size))
        self.texture = ctx.texture(self.size, 4) if ctx is not None else None
        self._rgb: NDArray[np.float32] | None = None
        self._image = np.zeros((*self.size, 4), dtype=np.uint8)
        self._done = True
        self.samples = 0

    def set_material(self, rgb: Any) -> None:
        self._rgb = rgb.planar() if isinstance(rgb, DisplayTable) else rgb
        self._done = False

    def render_samples(self, n: int) -> int:
        if self._done or self._rgb is None:
            return 0
        self._image = backend.lookup_preview(self._rgb, self.size[0])
        if self.texture is not None:
            self.texture.write(self._image.tobytes())
        self._done = True
        self.samples = 1
        return 1

    def read_display(self) -> NDArray[np.uint8]:
        return self._image.copy()

    def __getattr__(self, name: str) -> Callable[..., None]:
        # View options the preview ignores (mesh, environment, exposure, …).
        if name.startswith("set_"):
            return lambda *args, **kwargs: None
        raise AttributeError(name)


class _Tier:
    """One renderer and what it has been given (so updates are sent only when needed)."""

    def __init__(self, renderer: Any, name: str) -> None:
        self.renderer = renderer
        self.name = name
        self.mesh_spec: Any = None
        self.env_spec: Any = None
        self.material_version = -1
        self.view_key: tuple[Any, ...] = ()
        self.pass_ms = float("nan")
        self.passes = 0

    @property
    def samples(self) -> int:
        value = getattr(self.renderer, "samples", 0)
        return int(value() if callable(value) else value)

    @property
    def size(self) -> tuple[int, int]:
        width, height = getattr(self.renderer, "size", (0, 0))
        return int(width), int(height)


class Viewport:
    """The renderers of the viewport panel and their state (see the module docstring).

    Parameters
    ----------
    ctx
        The window's moderngl context.
    size
        Initial full render resolution (width, height) in pixels.
    """

    def __init__(self, ctx: Any, size: tuple[int, int] = (512, 512)) -> None:
        self.ctx = ctx
        self.camera = OrbitCamera()
        self.error: str | None = None
        self.target_side = int(size[0])
        full = self._make(size)
        self.is_preview = isinstance(full, CpuPreview)
        self.full = _Tier(full, "full")
        self.quick = self.full if self.is_preview else _Tier(self._make((128, 128)), "quick")
        self.original: _Tier | None = None
        self.shown = self.quick
        self.material_version = 0
        self.displayed_version = 0
        self.last_change = 0.0
        self.last_render_ms = 0.0
        self.upload_ms = 0.0
        self.px_cost_ms = float("nan")  # per pixel and pass, measured
        self._rgb: Any = None
        self._original_rgb: Any = None
        self._original_version = 0
        self._options: dict[str, Any] = {}
        self._gpu: Any = None  # the GpuReconstructor, made on the first GPU table
        self._screen: Any = None  # (texture, framebuffer) the panel shows
        self._screen_key: tuple[Any, ...] | None = None

    def _make(self, size: tuple[int, int]) -> Any:
        try:
            return backend.create_renderer(self.ctx, size)
        except Exception as exc:  # no GL 3.3, shader compile error, renderer missing
            self.error = f"GL renderer unavailable ({exc}); showing a CPU preview"
            return CpuPreview(self.ctx, size)

    @property
    def renderer(self) -> Any:
        """The renderer whose picture is shown."""
        return self.shown.renderer

    @property
    def size(self) -> tuple[int, int]:
        """Resolution of the picture shown."""
        return self.shown.size

    @property
    def samples(self) -> int:
        """Samples per pixel of the picture shown."""
        return self.shown.samples

    # ------------------------------------------------------------------ inputs

    def set_material(self, rgb: Any, version: int) -> None:
        """A new table (UI thread): planar (3, 90, 90, 180) or a
        :class:`~brdfedit.gui.display.DisplayTable`; ``version`` identifies it for
        latency checks."""
        self._rgb = rgb
        self.material_version = version
        self.last_change = time.perf_counter()

    def set_original(self, rgb: Any) -> None:
        """The unedited table for the A/B view."""
        self._original_rgb = rgb
        self._original_version += 1

    def set_options(self, **options: Any) -> None:
        """Mesh, environment, rotation, exposure, tone curve, background."""
        self._options.update(options)
        self.last_change = time.perf_counter()

    def touch(self) -> None:
        """Say the user is interacting (orbit, zoom): show the quick picture."""
        self.last_change = time.perf_counter()

    def resize(self, side: int) -> None:
        """The panel's side in pixels (the full resolution follows within the budget)."""
        self.target_side = int(side)

    # ---------------------------------------------------------------- per frame

    def _view_key(self) -> tuple[Any, ...]:
        return (self.camera.key(), tuple(sorted(self._options.items(), key=lambda kv: kv[0])))

    def _apply_view(self, tier: _Tier) -> None:
        o, renderer = self._options, tier.renderer
        # Meshes and environments are loaded only when their choice changed; a bad
        # file is reported and the last good one stays.
        for key, attr, setter in (
            ("mesh", "mesh_spec", renderer.set_mesh),
            ("environment", "env_spec", renderer.set_environment),
        ):
            if key in o and o[key] != getattr(tier, attr):
                try:
                    setter(o[key])
                except BrdfEditError as exc:
                    self.error = str(exc)
                setattr(tier, attr, o[key])
        mesh = getattr(renderer, "mesh", None)
        radius = float(getattr(mesh, "radius", 1.0)) if mesh is not None else 1.0
        renderer.set_camera(self.camera.render_camera(radius))
        if "env_rotation" in o:
            renderer.set_env_rotation(o["env_rotation"])
        if "exposure" in o:
            renderer.set_exposure(o["exposure"])
        if "tonemap" in o:
            renderer.set_tonemap(o["tonemap"])
        if "background" in o and hasattr(renderer, "set_background"):
            renderer.set_background(o["background"])

    def _send_material(self, renderer: Any, rgb: Any) -> None:
        """Give a renderer a table: planar, prepared texture data, or GPU coordinates."""
        if not isinstance(rgb, DisplayTable) or self.is_preview:
            renderer.set_material(rgb)
        elif rgb.rgba is not None:
            renderer.set_material_prepared(rgb.rgba)
        else:
            if self._gpu is None:
                from ..render.gpu_reconstruct import GpuReconstructor

                self._gpu = GpuReconstructor(self.ctx)
            if self._gpu.fast is not rgb.fast:
                self._gpu.load(rgb.fast)  # once per material
            renderer.set_material_gpu(self._gpu, rgb.lab, rgb.weight)

    def _bring_up_to_date(self, tier: _Tier, rgb: Any, version: int) -> None:
        if rgb is not None and tier.material_version != version:
            start = time.perf_counter()
            self._send_material(tier.renderer, rgb)
            self.upload_ms = (time.perf_counter() - start) * 1000.0
            tier.material_version = version
        key = self._view_key()
        if tier.view_key != key:
            self._apply_view(tier)
            tier.view_key = key

    def _side_for(self, budget_ms: float) -> int:
        """The largest square side whose pass fits ``budget_ms`` at the measured cost."""
        if not np.isfinite(self.px_cost_ms) or self.px_cost_ms <= 0:
            return MIN_SIDE
        side = int(math.sqrt(budget_ms / self.px_cost_ms))
        return int(np.clip(side // 16 * 16, MIN_SIDE, MAX_SIDE))

    def _fit_size(self, tier: _Tier, budget_ms: float) -> None:
        if self.is_preview:
            return
        want = min(self.target_side, self._side_for(budget_ms))
        want = max(MIN_SIDE, want // 16 * 16)
        current = tier.size[0]
        # Resize only on a clear change (each resize restarts the accumulation).
        if current and abs(want - current) < max(32, current // 4):
            return
        tier.renderer.resize((want, want))
        tier.view_key = ()

    def _passes(self, tier: _Tier, budget_ms: float, at_least_one: bool) -> bool:
        start = time.perf_counter()
        done = False
        while tier.samples < MAX_SAMPLES:
            if done and (time.perf_counter() - start) * 1000.0 > budget_ms:
                break
            if not done and not at_least_one and np.isfinite(tier.pass_ms):
                if tier.pass_ms > budget_ms * 2.0:
                    break
            t0 = time.perf_counter()
            if not tier.renderer.render_samples(1):
                break
            if hasattr(self.ctx, "finish") and not self.is_preview:
                self.ctx.finish()  # time the pass itself, not the queueing
            ms = (time.perf_counter() - t0) * 1000.0
            tier.pass_ms = ms
            tier.passes += 1
            w, h = tier.size
            # The first passes of a renderer include shader compilation: not a cost sample.
            if w * h > 0 and not self.is_preview and tier.passes > 2:
                cost = ms / (w * h)
                self.px_cost_ms = (
                    cost if not np.isfinite(self.px_cost_ms) else 0.7 * self.px_cost_ms + 0.3 * cost
                )
            done = True
            if (time.perf_counter() - start) * 1000.0 > budget_ms:
                break
        return done

    def update(self, ab: bool, budget_ms: float = FRAME_BUDGET_MS) -> bool:
        """Render what the frame can afford; returns whether the shown pixels changed."""
        start = time.perf_counter()
        idle = time.perf_counter() - self.last_change > IDLE_AFTER_S
        rgb, version = self._rgb, self.material_version
        changed = False
        if self._view_key() != self.quick.view_key or self.quick.material_version != version:
            if self.quick is not self.full:
                idle = False  # something changed: show it quickly first
        if not idle:
            tier = self.quick
            self._fit_size(tier, QUICK_BUDGET_MS)
            self._bring_up_to_date(tier, rgb, version)
            if tier.samples < 4:
                changed = self._passes(tier, QUICK_BUDGET_MS, at_least_one=True)
            self.shown = tier
        else:
            tier = self.full
            self._fit_size(tier, budget_ms * 0.8)
            self._bring_up_to_date(tier, rgb, version)
            moved = self._passes(tier, budget_ms, at_least_one=tier.samples == 0)
            if tier.samples > 0 and (moved or self.shown is not tier):
                changed = True
                self.shown = tier
        if ab and self._original_rgb is not None and not self.is_preview:
            self._update_original(idle, budget_ms)
        if changed:
            self.displayed_version = self.shown.material_version
        self.last_render_ms = (time.perf_counter() - start) * 1000.0
        return changed

    def refresh_shown(self) -> bool:
        """Bring the picture already placed in this frame up to date: one pass of the
        quick tier, copied into the screen texture the panel recorded.

        Returns whether its pixels changed.
        """
        tier = self.quick
        if tier.material_version == self.material_version and tier.view_key == self._view_key():
            return False
        if not self.is_preview and self._screen is None:
            return False  # no screen recorded yet: the next frame shows it
        self._bring_up_to_date(tier, self._rgb, self.material_version)
        changed = self._passes(tier, 0.0, at_least_one=True)  # exactly one pass
        if changed:
            self.shown = tier
            self._present()
            self.displayed_version = tier.material_version
            self.last_change = time.perf_counter()
        return changed

    def _update_original(self, idle: bool, budget_ms: float) -> None:
        if self.original is None:
            try:
                self.original = _Tier(
                    backend.create_renderer(self.ctx, self.shown.size), "original"
                )
            except Exception as exc:
                self.error = f"A/B view unavailable: {exc}"
                self._original_rgb = None
                return
        tier = self.original
        if tier.size != self.full.size:
            tier.renderer.resize(self.full.size)
            tier.view_key = ()
        self._bring_up_to_date(tier, self._original_rgb, self._original_version)
        if tier.samples < 2 or idle:
            self._passes(tier, budget_ms * 0.5, at_least_one=tier.samples == 0)

    def texture_id(self, original: bool = False) -> int:
        """The GL name of the displayed texture (the screen, or the original's picture)."""
        if original and self.original is not None:
            return int(self.original.renderer.texture.glo)
        if self.is_preview:
            return int(self.shown.renderer.texture.glo)
        self._make_screen()
        self._present()
        return int(self._screen[0].glo)

    def _make_screen(self) -> None:
        """The screen texture at the full tier's size (made again when that changes)."""
        size = self.full.size
        if self._screen is not None and tuple(self._screen[0].size) == size:
            return
        if self._screen is not None:
            for obj in reversed(self._screen):
                obj.release()
        import moderngl

        texture = self.ctx.texture(size, 4)
        texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._screen = (texture, self.ctx.framebuffer([texture]))
        self._screen_key = None

    def _present(self) -> None:
        """Copy the shown tier's picture into the screen texture if it changed."""
        if self._screen is None or self.is_preview:
            return
        tier = self.shown
        renderer = tier.renderer
        key = (tier.name, tier.size, renderer.picture_version, self._screen[0].size)
        if key == self._screen_key:
            return
        renderer.copy_picture(self._screen[1])
        if hasattr(self.ctx, "finish"):
            # Measured on llvmpipe: a copy still queued when ImGui draws the screen
            # texture stalls ImGui's render by ~40 ms; finished here it costs ~3 ms.
            self.ctx.finish()
        self._screen_key = key

    def read_display(self) -> NDArray[np.uint8]:
        """The displayed sRGB image ``(h, w, 4)`` uint8, first row at the top."""
        if self.is_preview or self._screen is None:
            return np.asarray(self.shown.renderer.read_display())
        self._present()
        w, h = self._screen[0].size
        data = self._screen[1].read(components=4)
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 4)[::-1].copy()

    def read_linear(self) -> NDArray[np.float32] | None:
        """The linear HDR image ``(h, w, 3)`` float32 of the full picture, if available."""
        reader = getattr(self.full.renderer, "read_linear", None)
        if reader is None:
            return None
        return np.asarray(reader(), dtype=np.float32)
