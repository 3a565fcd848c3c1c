"""The progressive renderer of tabulated BRDFs (moderngl, GLSL 3.30).

How a picture is made
---------------------
Each *pass* rasterises the mesh into a geometry buffer (world position, shading
normal; the camera is jittered by a sub-pixel offset per pass for anti-aliasing),
then a full-screen shading pass evaluates, for every covered pixel,

- each directional light: ``f(l, v)·E·max(0, n·l)`` (E = intensity, irradiance at
  normal incidence), and
- the environment: one sample drawn from the environment (luminance·sin θ tables)
  and one from a BRDF lobe (cosine + GGX fitted per material), combined with the
  power heuristic — unbiased multiple importance sampling,

and adds (radiance, coverage) to an RGBA32F accumulation buffer. The picture is the
mean over passes; any change to what is seen (material, mesh, environment or its
rotation, lights, camera, size) resets it, while exposure, tone curve and
background visibility only change the final resolve. There is no shadowing or
interreflection (a material preview, like most BRDF viewers).

The BRDF lookup (``shaders/brdf.glsl``) uses the MERL index math with trilinear
filtering of a float32 3D texture: samples sit at bin starts (half-texel shift), only
φd wraps, θh comes from ``atan(|n×h|, n·h)``, φd folds into [0, π), unmeasured
entries are filled from valid neighbours before upload and results clamp at 0.

API (used by the CLI, the tests and the editor)
-----------------------------------------------
::

    ctx = context.create_headless_context()      # or context.attach_current_context()
    r = Renderer(ctx, (512, 512))
    r.set_material(rgb, valid=None)              # (3, 90, 90, 180) physical, or MerlBRDF
    r.set_mesh("teapot")                         # "sphere", "teapot", a path or a Mesh
    r.set_environment("studio")                  # studio, sky, furnace, none, a path, …
    r.set_env_rotation(30.0)                     # degrees about +y
    r.set_lights([DirectionalLight((0, 0, 1), 2.0)])
    r.set_camera(Camera("perspective", azimuth=20, elevation=15))
    r.set_camera(eye=(0, 1, 3.2), fov=35)        # or change fields: eye/target, fov, ...
    r.orbit(azimuth=30)                          # same as set_camera(azimuth=30)
    r.view_camera                                # as used: distance framed on the mesh
    r.set_exposure(0.5); r.set_tonemap("filmic"); r.set_background(True)
    r.render_samples(16)                         # progressive; returns samples added
    r.sample_count                               # samples per pixel so far (alias: samples)
    r.read_linear()                              # float32 (H, W, 3), top row first, background 0
    r.read_display()                             # uint8 (H, W, 4) sRGB, top row first

In the editor: call ``render_samples(k)`` a few times per frame while
``sample_count`` is below a target, then show ``display_texture`` (alias ``texture``;
resolved on access when anything changed; ``texture_id`` is its GL name) with
``imgui.image(r.texture_id, size, uv0=(0, 1), uv1=(1, 0))`` — GL textures are stored
bottom row first — or ``draw(framebuffer, viewport)`` to resolve straight into a
framebuffer (the window's ``ctx.screen``). All calls must come from the thread that
owns the context. The renderer binds its own framebuffers and leaves depth testing,
blending and face culling disabled; it restores the framebuffer that was bound.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import merl
from ..errors import InputError
from ..resources import shader
from .camera import Camera
from .environments import Environment, environment_from_spec, importance_tables
from .meshes import Mesh, mesh_from_spec
from .texture import BrdfTexture, LobeFit
from .tonemap import TONEMAPS

__all__ = [
    "MAX_LIGHTS",
    "MAX_SIZE",
    "DirectionalLight",
    "Renderer",
    "StillResult",
    "lambertian_table",
    "load_shader",
    "render_still",
]

MAX_LIGHTS = 8
MAX_SIZE = 8192

_UNIT_BRDF, _UNIT_ENV, _UNIT_PDF, _UNIT_MARG, _UNIT_COND, _UNIT_GPOS, _UNIT_GNRM, _UNIT_ACC = range(
    8
)
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.MULTILINE)
# Golden-ratio (R2) sub-pixel jitter; pass 0 is the pixel centre.
_JITTER_A = (0.7548776662466927, 0.5698402909980532)


def load_shader(name: str, defines: dict[str, int] | None = None) -> str:
    """Source of a shader in the package data ``brdfedit.shaders`` (``shaders/`` in the
    repository), with ``#include "x.glsl"`` expanded and ``defines`` inserted after the
    ``#version`` line."""

    def expand(text: str, depth: int) -> str:
        if depth > 8:
            raise RuntimeError("shader includes nest too deep")
        return _INCLUDE.sub(
            lambda m: expand(shader(m.group(1)).read_text(encoding="utf-8"), depth + 1), text
        )

    text = expand(shader(name).read_text(encoding="utf-8"), 0)
    if defines:
        head, sep, rest = text.partition("\n")
        if not head.startswith("#version"):
            raise RuntimeError(f"{name}: first line must be #version")
        text = head + sep + "".join(f"#define {k} {v}\n" for k, v in defines.items()) + rest
    return text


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
        d = np.asarray(self.direction, dtype=np.float64)
        norm = float(np.linalg.norm(d))
        if not np.isfinite(norm) or norm <= 0:
            raise InputError(f"light direction must be a non-zero vector, got {self.direction}")
        return d / norm

    def rgb(self) -> npt.NDArray[np.float64]:
        value = np.broadcast_to(np.asarray(self.intensity, dtype=np.float64), (3,))
        if not np.all(np.isfinite(value)) or np.any(value < 0):
            raise InputError(f"light intensity must be finite and >= 0, got {self.intensity}")
        return value.copy()


def lambertian_table(albedo: float | Sequence[float] = 0.5) -> npt.NDArray[np.float64]:
    """A Lambertian BRDF (ρ = albedo/π) on the MERL grid, shape (3, 90, 90, 180)."""
    a = np.broadcast_to(np.asarray(albedo, dtype=np.float64), (3,))
    return np.broadcast_to((a / np.pi)[:, None, None, None], (3, *merl.SHAPE)).copy()


def _parse_size(size: tuple[int, int] | Sequence[int]) -> tuple[int, int]:
    w, h = (int(v) for v in size)
    if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
        raise InputError(f"image size must be within 1..{MAX_SIZE} per side, got {w}x{h}")
    return w, h


class Renderer:
    """Progressive renderer of a tabulated BRDF on a mesh (see the module docstring).

    Parameters
    ----------
    ctx
        A moderngl context (from :mod:`brdfedit.render.context`).
    size
        (width, height) in pixels.
    samples_per_pass
        Environment sample pairs (environment + lobe) per pixel in one pass; more per
        pass means fewer, heavier passes (and less anti-aliasing per sample).
    jitter
        Move the camera by a sub-pixel offset each pass (anti-aliasing). Without it
        every pixel is shaded at its centre.
    """

    def __init__(
        self,
        ctx: Any,
        size: tuple[int, int] | Sequence[int] = (512, 512),
        *,
        samples_per_pass: int = 1,
        jitter: bool = True,
    ) -> None:
        import moderngl

        self._mgl = moderngl
        self.ctx = ctx
        if not 1 <= int(samples_per_pass) <= 1024:
            raise InputError(f"samples_per_pass must be in 1..1024, got {samples_per_pass}")
        self.samples_per_pass = int(samples_per_pass)
        self._jitter = bool(jitter)
        self._gbuffer_prog = ctx.program(
            vertex_shader=load_shader("gbuffer.vert"), fragment_shader=load_shader("gbuffer.frag")
        )
        self._shade_programs: dict[tuple[int, int], tuple[Any, Any]] = {}
        self._resolve_prog = ctx.program(
            vertex_shader=load_shader("fullscreen.vert"),
            fragment_shader=load_shader("resolve.frag"),
        )
        self._resolve_vao = ctx.vertex_array(self._resolve_prog, [])
        self._brdf = BrdfTexture(ctx)
        self._mesh_objects: list[Any] = []
        self._mesh_vao: Any = None
        self._env_textures: list[Any] = []
        self._targets: list[Any] = []
        self._passes = 0
        self._exposure = 0.0
        self._curve = "filmic"
        self._background = True
        self._env_rotation = 0.0
        self._lights: tuple[DirectionalLight, ...] = ()
        self._camera = Camera()
        self._framed_key: tuple[Any, ...] | None = None
        self._framed = self._camera
        self._display_dirty = True
        self.mesh: Mesh
        self._environment: Environment | None = None
        self.size = _parse_size(size)
        self._make_targets()
        self.set_material(lambertian_table(0.5))
        self.set_mesh("sphere")
        # The default environment is built on first use (a caller usually sets one).
        self._env_pending: str | None = "studio"

    # --- scene -------------------------------------------------------------------

    @property
    def jitter(self) -> bool:
        """Whether passes are jittered by a sub-pixel offset (anti-aliasing)."""
        return self._jitter

    @jitter.setter
    def jitter(self, value: bool) -> None:
        if bool(value) != self._jitter:
            self._jitter = bool(value)
            self.reset()

    @property
    def lobe(self) -> LobeFit:
        """The sampling lobe fitted to the current material."""
        return self._brdf.lobe

    def set_material(
        self, rgb: npt.ArrayLike | merl.MerlBRDF, valid: npt.ArrayLike | None = None
    ) -> None:
        """Upload a BRDF table (3, 90, 90, 180) of physical values, or a MerlBRDF.

        ``valid`` (90, 90, 180) marks measured entries (a MerlBRDF brings its own);
        entries that are invalid, negative or not finite are filled from their nearest
        valid neighbour. Resets the accumulation.
        """
        self._brdf.update(rgb, valid)
        self.reset()

    def set_material_prepared(self, data: npt.NDArray[np.float32]) -> None:
        """Upload texture data that is already prepared, (90, 90, 180, 4) float32,
        finite and ≥ 0 (e.g. ``FastReconstructor.table_rgba``). Resets the accumulation."""
        self._brdf.update_prepared(data)
        self.reset()

    def set_material_gpu(self, recon: Any, lab: npt.ArrayLike, residual_weight: float) -> None:
        """Have a loaded :class:`~brdfedit.render.gpu_reconstruct.GpuReconstructor`
        write this renderer's BRDF texture at ``lab``. Resets the accumulation."""
        recon.write(self._brdf, lab, residual_weight)
        self.reset()

    def set_mesh(self, mesh: Mesh | str) -> None:
        """Show ``"sphere"``, ``"teapot"``, a mesh file (via trimesh) or a :class:`Mesh`."""
        m = mesh_from_spec(mesh)
        for obj in self._mesh_objects:
            obj.release()
        data = np.hstack([m.positions, m.normals]).astype(np.float32)
        vbo = self.ctx.buffer(data.tobytes())
        ibo = self.ctx.buffer(np.ascontiguousarray(m.triangles, dtype=np.uint32).tobytes())
        self._mesh_vao = self.ctx.vertex_array(
            self._gbuffer_prog,
            [(vbo, "3f 3f", "in_position", "in_normal")],
            index_buffer=ibo,
            index_element_size=4,
        )
        self._mesh_objects = [self._mesh_vao, vbo, ibo]
        self.mesh = m
        self._scene_radius = max(m.radius, 1e-6)
        self.reset()

    def set_environment(self, env: Environment | str | None) -> None:
        """Light with an environment: a name (studio, sky, furnace, none), an image
        path (.hdr, .exr, …) or an :class:`Environment`; ``None`` means none."""
        e = environment_from_spec(env)
        self._env_pending = None
        tables = importance_tables(e.radiance)
        for tex in self._env_textures:
            tex.release()
        w, h = e.size
        mgl = self._mgl
        radiance = self.ctx.texture((w, h), 3, np.ascontiguousarray(e.radiance), dtype="f4")
        radiance.filter = (mgl.LINEAR, mgl.LINEAR)
        radiance.repeat_x, radiance.repeat_y = True, False
        pdf = self.ctx.texture((w, h), 1, tables.pdf_uv, dtype="f4")
        marg = self.ctx.texture((h + 1, 1), 1, tables.marginal_cdf, dtype="f4")
        cond = self.ctx.texture((w + 1, h), 1, tables.conditional_cdf, dtype="f4")
        for tex in (pdf, marg, cond):
            tex.filter = (mgl.NEAREST, mgl.NEAREST)
        self._env_textures = [radiance, pdf, marg, cond]
        self._environment = e
        self._env_on = not e.is_black
        self.reset()

    @property
    def environment(self) -> Environment:
        """The current environment."""
        self._ensure_environment()
        if self._environment is None:  # cannot happen: _ensure_environment sets it
            raise RuntimeError("renderer has no environment")
        return self._environment

    def set_env_rotation(self, degrees: float) -> None:
        """Turn the environment about +y by ``degrees``: what the map shows at +z
        moves towards +x (a right-handed turn about +y)."""
        value = float(degrees)
        if not np.isfinite(value):
            raise InputError(f"environment rotation must be finite, got {degrees}")
        if value != self._env_rotation:
            self._env_rotation = value
            self.reset()

    @property
    def env_rotation(self) -> float:
        """Environment rotation in degrees."""
        return self._env_rotation

    def set_lights(self, lights: Sequence[DirectionalLight]) -> None:
        """Replace the directional lights (at most :data:`MAX_LIGHTS`)."""
        lights = tuple(lights)
        if len(lights) > MAX_LIGHTS:
            raise InputError(f"at most {MAX_LIGHTS} directional lights, got {len(lights)}")
        for light in lights:
            light.unit_direction()
            light.rgb()
        self._lights = lights
        self.reset()

    @property
    def lights(self) -> tuple[DirectionalLight, ...]:
        return self._lights

    def set_camera(
        self,
        camera: Camera | None = None,
        *,
        eye: Sequence[float] | None = None,
        target: Sequence[float] | None = None,
        **fields: Any,
    ) -> None:
        """Use a :class:`~brdfedit.render.camera.Camera`, or change the current one.

        ``eye`` (with ``target``, default the origin) places an orbit camera looking
        at the target; other keywords are Camera fields (``fov``, ``projection``,
        ``azimuth``, ``elevation``, ``distance``, ``extent``). Resets the accumulation
        when the view changes.
        """
        cam = camera if camera is not None else self._camera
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
        if changes:
            cam = cam.with_(**changes)
        if cam != self._camera:
            self._camera = cam
            self.reset()

    def orbit(self, **changes: Any) -> Camera:
        """Change some camera fields (azimuth, elevation, distance, fov, projection, …)."""
        self.set_camera(self._camera.with_(**changes))
        return self._camera

    @property
    def camera(self) -> Camera:
        """The camera as set."""
        return self._camera

    @property
    def view_camera(self) -> Camera:
        """The camera as used: a perspective camera without a distance is framed on the
        mesh (its vertices fill 90 % of the frame's smaller side)."""
        return self._view_camera()

    def resize(self, size: tuple[int, int] | Sequence[int]) -> None:
        """Change the image size in pixels (resets the accumulation)."""
        new = _parse_size(size)
        if new != self.size:
            self.size = new
            self._make_targets()
            self.reset()

    # --- picture settings (no reset) --------------------------------------------

    def set_exposure(self, ev: float) -> None:
        """Exposure in EV stops (radiance × 2^ev before the tone curve)."""
        value = float(ev)
        if not np.isfinite(value) or abs(value) > 64:
            raise InputError(f"exposure must be a finite EV within ±64, got {ev}")
        self._exposure = value
        self._display_dirty = True

    def set_tonemap(self, curve: str) -> None:
        """Tone curve: ``"linear"`` or ``"filmic"``."""
        if curve not in TONEMAPS:
            raise InputError(f"tone curve must be one of {TONEMAPS}, got {curve!r}")
        self._curve = curve
        self._display_dirty = True

    def set_background(self, show: bool) -> None:
        """Show the environment behind the object, or make it transparent."""
        self._background = bool(show)
        self._display_dirty = True

    @property
    def exposure(self) -> float:
        return self._exposure

    @property
    def tonemap(self) -> str:
        return self._curve

    @property
    def background(self) -> bool:
        return self._background

    # --- accumulation ------------------------------------------------------------

    @property
    def sample_count(self) -> int:
        """Samples per pixel accumulated since the last reset."""
        return self._passes * self.samples_per_pass

    @property
    def samples(self) -> int:
        """Same as :attr:`sample_count`."""
        return self.sample_count

    @property
    def passes(self) -> int:
        """Passes accumulated since the last reset."""
        return self._passes

    def reset(self) -> None:
        """Start the accumulation again (called by every change to the scene)."""
        self._passes = 0
        self._display_dirty = True
        if self._targets:
            self._accum_fbo.clear(0.0, 0.0, 0.0, 0.0)

    def render_samples(self, n: int = 1, progress: Callable[[int], None] | None = None) -> int:
        """Accumulate ``n`` more samples per pixel (rounded up to whole passes).

        Parameters
        ----------
        n
            Samples per pixel to add (≥ 0).
        progress
            Called with the number of samples added after each pass.

        Returns
        -------
        int
            Samples per pixel added (:attr:`sample_count` holds the total).
        """
        if n < 0:
            raise InputError(f"number of samples must be >= 0, got {n}")
        passes = -(-int(n) // self.samples_per_pass)
        if passes:
            self._display_dirty = True
        previous = self.ctx.fbo
        try:
            for _ in range(passes):
                self._one_pass()
                if progress is not None:
                    progress(self.samples_per_pass)
        finally:
            self.ctx.disable(self._mgl.BLEND | self._mgl.DEPTH_TEST | self._mgl.CULL_FACE)
            self._restore(previous)
        return passes * self.samples_per_pass

    # --- output --------------------------------------------------------------------

    def read_linear(self, background: bool = False) -> npt.NDArray[np.float32]:
        """Mean linear radiance, float32 (H, W, 3), first row at the top.

        Outside the object it is 0 unless ``background`` is True (then the
        environment seen through each pixel centre). Edge pixels hold coverage ×
        radiance (premultiplied).
        """
        return self._resolve_read(linear=True, background=background)[..., :3]

    def read_alpha(self) -> npt.NDArray[np.float32]:
        """Coverage of each pixel by the object in [0, 1], float32 (H, W), top row first."""
        return self._resolve_read(linear=True, background=False)[..., 3]

    def read_display(self) -> npt.NDArray[np.uint8]:
        """The picture (exposure, tone curve, sRGB), uint8 (H, W, 4), top row first.

        Alpha is 255 with the background shown, else the coverage (straight alpha).
        """
        self.resolve()
        w, h = self.size
        data = self._display_fbo.read(components=4, dtype="f1")
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 4)[::-1].copy()

    def resolve(self) -> None:
        """Update :attr:`display_texture` from the accumulation."""
        self._draw_resolve(self._display_fbo, (0, 0, *self.size), linear=False)
        self._display_dirty = False

    def draw(self, framebuffer: Any, viewport: tuple[int, int, int, int] | None = None) -> None:
        """Resolve the picture into another framebuffer (e.g. ``ctx.screen``).

        ``viewport`` = (x, y, width, height) in that framebuffer's pixels, default all.
        """
        vp = viewport if viewport is not None else (0, 0, *framebuffer.size)
        self._draw_resolve(framebuffer, vp, linear=False)

    @property
    def display_texture(self) -> Any:
        """RGBA8 texture of the picture (bottom row first), resolved on access when
        samples or picture settings changed since the last :meth:`resolve`."""
        if self._display_dirty:
            self.resolve()
        return self._display_tex

    @property
    def texture(self) -> Any:
        """Same as :attr:`display_texture`."""
        return self.display_texture

    @property
    def texture_id(self) -> int:
        """OpenGL name of :attr:`display_texture` (for ``imgui.image``)."""
        return int(self.display_texture.glo)

    def release(self) -> None:
        """Free all GL objects."""
        self._unbind_own()
        for obj in [*self._mesh_objects, *self._env_textures, *self._targets]:
            obj.release()
        self._brdf.release()
        for vao, prog in self._shade_programs.values():
            vao.release()
            prog.release()
        self._shade_programs = {}
        self._resolve_vao.release()
        for prog in (self._gbuffer_prog, self._resolve_prog):
            prog.release()
        self._mesh_objects, self._env_textures, self._targets = [], [], []

    # --- internals -----------------------------------------------------------------

    def _unbind_own(self) -> None:
        """Bind framebuffer 0 if one of ours is bound: moderngl re-binds the bound
        framebuffer after creating another, which fails once ours is released."""
        if any(self.ctx.fbo is own for own in self._targets):
            self.ctx.detect_framebuffer(0).use()

    def _make_targets(self) -> None:
        self._unbind_own()
        for obj in self._targets:
            obj.release()
        ctx, mgl = self.ctx, self._mgl
        w, h = self.size
        self._gpos = ctx.texture((w, h), 4, dtype="f4")
        self._gnrm = ctx.texture((w, h), 4, dtype="f4")
        self._depth = ctx.depth_renderbuffer((w, h))
        self._gbuffer_fbo = ctx.framebuffer([self._gpos, self._gnrm], self._depth)
        self._accum = ctx.texture((w, h), 4, dtype="f4")
        self._accum_fbo = ctx.framebuffer([self._accum])
        self._display_tex = ctx.texture((w, h), 4, dtype="f1")
        self._display_fbo = ctx.framebuffer([self._display_tex])
        self._linear_tex = ctx.texture((w, h), 4, dtype="f4")
        self._linear_fbo = ctx.framebuffer([self._linear_tex])
        for tex in (self._gpos, self._gnrm, self._accum, self._linear_tex):
            tex.filter = (mgl.NEAREST, mgl.NEAREST)
        self._display_tex.filter = (mgl.LINEAR, mgl.LINEAR)
        self._targets = [
            self._gbuffer_fbo,
            self._accum_fbo,
            self._display_fbo,
            self._linear_fbo,
            self._gpos,
            self._gnrm,
            self._depth,
            self._accum,
            self._display_tex,
            self._linear_tex,
        ]
        self._accum_fbo.clear(0.0, 0.0, 0.0, 0.0)

    def _restore(self, fbo: Any) -> None:
        """Bind again a framebuffer the caller had bound (not one of ours, not released)."""
        if fbo is None or any(fbo is own for own in self._targets):
            return
        if type(getattr(fbo, "mglo", None)).__name__ == "InvalidObject":
            return
        fbo.use()

    def _shade_program(self) -> tuple[Any, Any]:
        """The shading program (and its vertex array) for the current scene kind."""
        key = (len(self._lights), 1 if self._env_on else 0)
        if key not in self._shade_programs:
            prog = self.ctx.program(
                vertex_shader=load_shader("fullscreen.vert"),
                fragment_shader=load_shader("shade.frag", {"N_LIGHTS": key[0], "ENV_ON": key[1]}),
            )
            self._shade_programs[key] = (self.ctx.vertex_array(prog, []), prog)
        return self._shade_programs[key]

    @staticmethod
    def _set(prog: Any, name: str, value: Any) -> None:
        if name in prog:
            prog[name].value = value

    @staticmethod
    def _set_matrix(prog: Any, name: str, m: npt.NDArray[Any]) -> None:
        if name in prog:
            # GLSL matrices are column-major.
            prog[name].write(np.ascontiguousarray(m.T, dtype=np.float32).tobytes())

    def _env_matrix(self) -> npt.NDArray[np.float64]:
        """World → environment rotation (the inverse of turning the map by the angle)."""
        a = np.radians(self._env_rotation)
        c, s = np.cos(a), np.sin(a)
        turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return turn.T

    def _view_camera(self) -> Camera:
        key = (self._camera, self.size, self.mesh)
        if self._framed_key != key:
            self._framed = self._camera.framed(self.mesh.positions, self._aspect())
            self._framed_key = key
        return self._framed

    def _aspect(self) -> float:
        w, h = self.size
        return w / h

    def _ensure_environment(self) -> None:
        if self._env_pending is not None:
            self.set_environment(self._env_pending)

    def _bind_environment(self, prog: Any) -> None:
        self._ensure_environment()
        radiance, pdf, marg, cond = self._env_textures
        radiance.use(location=_UNIT_ENV)
        pdf.use(location=_UNIT_PDF)
        marg.use(location=_UNIT_MARG)
        cond.use(location=_UNIT_COND)
        for name, unit in (
            ("u_env", _UNIT_ENV),
            ("u_env_pdf", _UNIT_PDF),
            ("u_env_marg", _UNIT_MARG),
            ("u_env_cond", _UNIT_COND),
        ):
            self._set(prog, name, unit)
        self._set(prog, "u_env_size", self.environment.size)
        self._set_matrix(prog, "u_env_rot", self._env_matrix())

    def _one_pass(self) -> None:
        self._ensure_environment()
        ctx, mgl = self.ctx, self._mgl
        w, h = self.size
        cam = self._view_camera()
        k = self._passes
        if self._jitter:
            jx = (0.5 + k * _JITTER_A[0]) % 1.0 - 0.5
            jy = (0.5 + k * _JITTER_A[1]) % 1.0 - 0.5
        else:
            jx = jy = 0.0
        vp = cam.view_projection(self._aspect(), self._scene_radius, (2 * jx / w, 2 * jy / h))
        eye = cam.eye(self._scene_radius)
        forward = cam.forward()
        ortho = 1 if cam.projection == "ortho" else 0

        # Geometry pass.
        g = self._gbuffer_prog
        self._set_matrix(g, "u_view_proj", vp)
        self._set(g, "u_eye", tuple(eye))
        self._set(g, "u_forward", tuple(forward))
        self._set(g, "u_ortho", ortho)
        self._gbuffer_fbo.use()
        ctx.viewport = (0, 0, w, h)
        self._gbuffer_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.disable(mgl.BLEND | mgl.CULL_FACE)
        ctx.enable(mgl.DEPTH_TEST)
        self._mesh_vao.render(mgl.TRIANGLES)

        # Shading pass, added into the accumulation buffer.
        shade_vao, s = self._shade_program()
        self._brdf.use(_UNIT_BRDF)
        self._gpos.use(location=_UNIT_GPOS)
        self._gnrm.use(location=_UNIT_GNRM)
        self._set(s, "u_brdf", _UNIT_BRDF)
        self._set(s, "u_gpos", _UNIT_GPOS)
        self._set(s, "u_gnrm", _UNIT_GNRM)
        self._bind_environment(s)
        self._set(s, "u_eye", tuple(eye))
        self._set(s, "u_forward", tuple(forward))
        self._set(s, "u_ortho", ortho)
        self._set(s, "u_lobe_alpha", self._brdf.lobe.alpha)
        self._set(s, "u_lobe_spec", self._brdf.lobe.specular_probability)
        self._set(s, "u_sample_base", (k * self.samples_per_pass) & 0xFFFFFFFF)
        self._set(s, "u_spp", self.samples_per_pass)
        if self._lights:
            dirs = np.zeros((MAX_LIGHTS, 3), dtype=np.float32)
            rgbs = np.zeros((MAX_LIGHTS, 3), dtype=np.float32)
            for i, light in enumerate(self._lights):
                dirs[i] = light.unit_direction()
                rgbs[i] = light.rgb()
            for name, arr in (("u_light_dir", dirs), ("u_light_rgb", rgbs)):
                if name in s:
                    s[name].write(arr[: s[name].array_length].tobytes())
        self._accum_fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.disable(mgl.DEPTH_TEST | mgl.CULL_FACE)
        ctx.enable(mgl.BLEND)
        ctx.blend_func = mgl.ONE, mgl.ONE
        ctx.blend_equation = mgl.FUNC_ADD
        shade_vao.render(mgl.TRIANGLES, vertices=3)
        ctx.disable(mgl.BLEND)
        self._passes += 1

    def _draw_resolve(
        self,
        fbo: Any,
        viewport: tuple[int, int, int, int],
        *,
        linear: bool,
        background: bool | None = None,
    ) -> None:
        ctx, mgl = self.ctx, self._mgl
        r = self._resolve_prog
        show_bg = self._background if background is None else background
        self._accum.use(location=_UNIT_ACC)
        self._set(r, "u_accum", _UNIT_ACC)
        self._bind_environment(r)
        self._set(r, "u_inv_passes", 1.0 / max(self._passes, 1))
        self._set(r, "u_background", 1 if show_bg else 0)
        self._set(r, "u_linear", 1 if linear else 0)
        self._set(r, "u_exposure_scale", float(2.0**self._exposure))
        self._set(r, "u_curve", TONEMAPS.index(self._curve))
        vp = self._view_camera().view_projection(self._aspect(), self._scene_radius)
        self._set_matrix(r, "u_inv_view_proj", np.linalg.inv(vp))
        previous = ctx.fbo
        fbo.use()
        ctx.viewport = viewport
        ctx.disable(mgl.BLEND | mgl.DEPTH_TEST | mgl.CULL_FACE)
        self._resolve_vao.render(mgl.TRIANGLES, vertices=3)
        if previous is not fbo:
            self._restore(previous)

    def _resolve_read(self, *, linear: bool, background: bool) -> npt.NDArray[np.float32]:
        w, h = self.size
        self._draw_resolve(self._linear_fbo, (0, 0, w, h), linear=linear, background=background)
        data = self._linear_fbo.read(components=4, dtype="f4")
        return np.frombuffer(data, dtype=np.float32).reshape(h, w, 4)[::-1].copy()


@dataclass(frozen=True, eq=False)
class StillResult:
    """A finished picture.

    Attributes
    ----------
    display
        uint8 (H, W, 4) sRGB picture, top row first.
    linear
        float32 (H, W, 3) linear radiance of the object (background 0), top row first.
    alpha
        float32 (H, W) coverage.
    samples
        Samples per pixel.
    """

    display: npt.NDArray[np.uint8]
    linear: npt.NDArray[np.float32]
    alpha: npt.NDArray[np.float32]
    samples: int


def render_still(
    rgb: npt.ArrayLike | merl.MerlBRDF,
    *,
    valid: npt.ArrayLike | None = None,
    mesh: Mesh | str = "sphere",
    environment: Environment | str | None = "studio",
    env_rotation: float = 0.0,
    lights: Sequence[DirectionalLight] = (),
    camera: Camera | None = None,
    size: tuple[int, int] = (512, 512),
    spp: int = 64,
    exposure: float = 0.0,
    tonemap: str = "filmic",
    background: bool = True,
    ctx: Any = None,
    progress: Callable[[int], None] | None = None,
    samples_per_pass: int = 1,
) -> StillResult:
    """Render one picture (headless unless ``ctx`` is given), e.g. for thumbnails.

    Parameters are those of the :class:`Renderer` setters; ``spp`` samples per pixel.
    """
    from .context import create_headless_context, current_context_kept

    if ctx is None:
        # A context of its own; the caller's current one (if any) is current again after.
        with current_context_kept():
            own = create_headless_context()
            try:
                return render_still(
                    rgb, valid=valid, size=size, spp=spp, mesh=mesh, environment=environment,
                    env_rotation=env_rotation, lights=lights, camera=camera,
                    exposure=exposure, tonemap=tonemap, background=background, ctx=own,
                    progress=progress, samples_per_pass=samples_per_pass,
                )  # fmt: skip
            finally:
                own.release()
    context = ctx
    renderer = Renderer(context, size, samples_per_pass=samples_per_pass)
    try:
        renderer.set_material(rgb, valid)
        renderer.set_mesh(mesh)
        renderer.set_environment(environment)
        renderer.set_env_rotation(env_rotation)
        renderer.set_lights(lights)
        renderer.set_camera(camera if camera is not None else Camera())
        renderer.set_exposure(exposure)
        renderer.set_tonemap(tonemap)
        renderer.set_background(background)
        renderer.render_samples(spp, progress)
        return StillResult(
            display=renderer.read_display(),
            linear=renderer.read_linear(),
            alpha=renderer.read_alpha(),
            samples=renderer.sample_count,
        )
    finally:
        renderer.release()
