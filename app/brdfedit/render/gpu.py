"""The renderer's GPU side: programs, textures, framebuffers, vertex arrays and the draws.

:class:`GpuResources` holds every GL object of one renderer and draws a
:class:`~brdfedit.render.scene.Scene`: a sample pass (geometry buffer, then shading
added into the accumulation) and the resolve (accumulation → picture). The geometry
buffer of the unjittered pass is kept in a buffer of its own, keyed by the scene's
geometry version, so a pass after a change of material or lighting only shades
(on a software rasteriser the geometry of a fine mesh costs as much as the shading
of a small picture). All calls must come from the thread that owns the context.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import numpy.typing as npt

from ..resources import shader
from .environments import Environment, importance_tables
from .meshes import Mesh
from .scene import Scene
from .texture import BrdfTexture
from .tonemap import TONEMAPS

__all__ = ["GpuResources", "load_shader"]

_UNIT_BRDF, _UNIT_ENV, _UNIT_PDF, _UNIT_MARG, _UNIT_COND, _UNIT_GPOS, _UNIT_GNRM, _UNIT_ACC = range(
    8
)
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.MULTILINE)
_MAX_INCLUDE_DEPTH = 8
_ENV_UNITS = (
    ("u_env", _UNIT_ENV),
    ("u_env_pdf", _UNIT_PDF),
    ("u_env_marg", _UNIT_MARG),
    ("u_env_cond", _UNIT_COND),
)


def load_shader(name: str, defines: dict[str, int] | None = None) -> str:
    """Source of a shader in the package data ``brdfedit.shaders`` (``shaders/`` in the
    repository), with ``#include "x.glsl"`` expanded and ``defines`` inserted after the
    ``#version`` line."""

    def expand(text: str, depth: int) -> str:
        if depth > _MAX_INCLUDE_DEPTH:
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


def _set(prog: Any, name: str, value: Any) -> None:
    if name in prog:
        prog[name].value = value


def _set_matrix(prog: Any, name: str, m: npt.NDArray[Any]) -> None:
    if name in prog:
        # GLSL matrices are column-major.
        prog[name].write(np.ascontiguousarray(m.T, dtype=np.float32).tobytes())


class _GBuffer:
    """World position and normal textures with a depth buffer, as one framebuffer."""

    def __init__(self, ctx: Any, size: tuple[int, int], nearest: Any) -> None:
        self.pos = ctx.texture(size, 4, dtype="f4")
        self.nrm = ctx.texture(size, 4, dtype="f4")
        self.depth = ctx.depth_renderbuffer(size)
        self.fbo = ctx.framebuffer([self.pos, self.nrm], self.depth)
        for tex in (self.pos, self.nrm):
            tex.filter = (nearest, nearest)
        #: Geometry version of the scene last drawn into it (-1: none).
        self.version = -1

    @property
    def objects(self) -> list[Any]:
        return [self.fbo, self.pos, self.nrm, self.depth]


class GpuResources:
    """The GL objects of one renderer (see the module docstring).

    Parameters
    ----------
    ctx
        A moderngl context.
    size
        (width, height) of the targets in pixels.
    """

    def __init__(self, ctx: Any, size: tuple[int, int]) -> None:
        import moderngl

        self._mgl = moderngl
        self.ctx = ctx
        self._gbuffer_prog = ctx.program(
            vertex_shader=load_shader("gbuffer.vert"), fragment_shader=load_shader("gbuffer.frag")
        )
        self._shade_programs: dict[tuple[int, int], tuple[Any, Any]] = {}
        self._resolve_prog = ctx.program(
            vertex_shader=load_shader("fullscreen.vert"),
            fragment_shader=load_shader("resolve.frag"),
        )
        self._resolve_vao = ctx.vertex_array(self._resolve_prog, [])
        self.brdf = BrdfTexture(ctx)
        self._mesh_objects: list[Any] = []
        self._mesh_vao: Any = None
        self._env_textures: list[Any] = []
        self._env_size = (1, 1)
        self._targets: list[Any] = []
        #: Picture version of the scene last resolved into :attr:`display_texture`.
        self.resolved_version = -1
        self.make_targets(size)

    # --- uploads ------------------------------------------------------------------

    def upload_mesh(self, mesh: Mesh) -> None:
        """Vertex and index buffers of ``mesh`` (the previous ones are freed)."""
        for obj in self._mesh_objects:
            obj.release()
        data = np.hstack([mesh.positions, mesh.normals]).astype(np.float32)
        vbo = self.ctx.buffer(data.tobytes())
        ibo = self.ctx.buffer(np.ascontiguousarray(mesh.triangles, dtype=np.uint32).tobytes())
        self._mesh_vao = self.ctx.vertex_array(
            self._gbuffer_prog,
            [(vbo, "3f 3f", "in_position", "in_normal")],
            index_buffer=ibo,
            index_element_size=4,
        )
        self._mesh_objects = [self._mesh_vao, vbo, ibo]

    def upload_environment(self, env: Environment) -> None:
        """Radiance and importance-sampling textures of ``env``."""
        tables = importance_tables(env.radiance)
        for tex in self._env_textures:
            tex.release()
        w, h = env.size
        mgl, ctx = self._mgl, self.ctx
        radiance = ctx.texture((w, h), 3, np.ascontiguousarray(env.radiance), dtype="f4")
        radiance.filter = (mgl.LINEAR, mgl.LINEAR)
        radiance.repeat_x, radiance.repeat_y = True, False
        pdf = ctx.texture((w, h), 1, tables.pdf_uv, dtype="f4")
        marg = ctx.texture((h + 1, 1), 1, tables.marginal_cdf, dtype="f4")
        cond = ctx.texture((w + 1, h), 1, tables.conditional_cdf, dtype="f4")
        for tex in (pdf, marg, cond):
            tex.filter = (mgl.NEAREST, mgl.NEAREST)
        self._env_textures = [radiance, pdf, marg, cond]
        self._env_size = (w, h)

    def make_targets(self, size: tuple[int, int]) -> None:
        """(Re)create the framebuffers at ``size``; the accumulation starts empty."""
        self._unbind_own()
        for obj in self._targets:
            obj.release()
        ctx, mgl = self.ctx, self._mgl
        self._jittered = _GBuffer(ctx, size, mgl.NEAREST)
        self._centre = _GBuffer(ctx, size, mgl.NEAREST)
        self._accum = ctx.texture(size, 4, dtype="f4")
        self._accum_fbo = ctx.framebuffer([self._accum])
        self.display_texture = ctx.texture(size, 4, dtype="f1")
        self.display_texture.filter = (mgl.LINEAR, mgl.LINEAR)
        # Filtered copies must not blend the far edge in (the default wrap repeats).
        self.display_texture.repeat_x = self.display_texture.repeat_y = False
        self.display_fbo = ctx.framebuffer([self.display_texture])
        self._linear_tex = ctx.texture(size, 4, dtype="f4")
        self._linear_tex.filter = (mgl.NEAREST, mgl.NEAREST)
        self._linear_fbo = ctx.framebuffer([self._linear_tex])
        self._targets = [
            *self._jittered.objects,
            *self._centre.objects,
            self._accum_fbo,
            self._accum,
            self.display_fbo,
            self.display_texture,
            self._linear_fbo,
            self._linear_tex,
        ]
        self._size = size
        self.resolved_version = -1
        self.clear_accumulation()

    def clear_accumulation(self) -> None:
        """Empty the accumulation buffer."""
        self._accum_fbo.clear(0.0, 0.0, 0.0, 0.0)

    # --- draws --------------------------------------------------------------------

    def sample_pass(self, scene: Scene) -> None:
        """Add pass number ``scene.passes`` of ``scene`` to the accumulation.

        Leaves blending, depth testing and face culling disabled; the caller restores
        the framebuffer it had bound (:meth:`restore`).
        """
        ctx, mgl = self.ctx, self._mgl
        w, h = scene.size
        cam = scene.view_camera()
        k = scene.passes
        radius = scene.scene_radius
        offset = scene.jitter_offset(k)
        eye = tuple(cam.eye(radius))
        forward = tuple(cam.forward())
        ortho = 1 if cam.projection == "ortho" else 0
        gbuf = self._centre if offset == (0.0, 0.0) else self._jittered
        if gbuf is self._jittered or gbuf.version != scene.geometry_version:
            g = self._gbuffer_prog
            _set_matrix(g, "u_view_proj", cam.view_projection(scene.aspect, radius, offset))
            _set(g, "u_eye", eye)
            _set(g, "u_forward", forward)
            _set(g, "u_ortho", ortho)
            gbuf.fbo.use()
            ctx.viewport = (0, 0, w, h)
            gbuf.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            ctx.disable(mgl.BLEND | mgl.CULL_FACE)
            ctx.enable(mgl.DEPTH_TEST)
            self._mesh_vao.render(mgl.TRIANGLES)
            gbuf.version = scene.geometry_version if gbuf is self._centre else -1

        # Shading, added into the accumulation buffer.
        shade_vao, s = self._shade_program(len(scene.lights), scene.env_on)
        self.brdf.use(_UNIT_BRDF)
        gbuf.pos.use(location=_UNIT_GPOS)
        gbuf.nrm.use(location=_UNIT_GNRM)
        _set(s, "u_brdf", _UNIT_BRDF)
        _set(s, "u_gpos", _UNIT_GPOS)
        _set(s, "u_gnrm", _UNIT_GNRM)
        self._bind_environment(s, scene)
        _set(s, "u_eye", eye)
        _set(s, "u_forward", forward)
        _set(s, "u_ortho", ortho)
        _set(s, "u_lobe_alpha", self.brdf.lobe.alpha)
        _set(s, "u_lobe_spec", self.brdf.lobe.specular_probability)
        _set(s, "u_sample_base", (k * scene.samples_per_pass) & 0xFFFFFFFF)
        _set(s, "u_spp", scene.samples_per_pass)
        if scene.lights:
            for name, arr in zip(("u_light_dir", "u_light_rgb"), scene.light_arrays(), strict=True):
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

    def finish_passes(self) -> None:
        """Leave blending, depth testing and face culling disabled."""
        self.ctx.disable(self._mgl.BLEND | self._mgl.DEPTH_TEST | self._mgl.CULL_FACE)

    def resolve(
        self,
        scene: Scene,
        fbo: Any,
        viewport: tuple[int, int, int, int],
        *,
        linear: bool,
        background: bool | None = None,
    ) -> None:
        """Draw the mean of the passes into ``fbo`` (display or linear, see
        ``shaders/resolve.frag``); the framebuffer bound before is bound again."""
        ctx, mgl = self.ctx, self._mgl
        r = self._resolve_prog
        show_bg = scene.background if background is None else background
        # At the same size each fragment reads its own texel (nearest: exact, no blend
        # with a neighbour by rounding); into another size the picture is filtered.
        filt = mgl.NEAREST if tuple(viewport[2:]) == self._size else mgl.LINEAR
        self._accum.filter = (filt, filt)
        self._accum.use(location=_UNIT_ACC)
        _set(r, "u_accum", _UNIT_ACC)
        self._bind_environment(r, scene)
        _set(r, "u_inv_passes", 1.0 / max(scene.passes, 1))
        _set(r, "u_background", 1 if show_bg else 0)
        _set(r, "u_linear", 1 if linear else 0)
        _set(r, "u_exposure_scale", float(2.0**scene.exposure))
        _set(r, "u_curve", TONEMAPS.index(scene.tonemap))
        vp = scene.view_camera().view_projection(scene.aspect, scene.scene_radius)
        _set_matrix(r, "u_inv_view_proj", np.linalg.inv(vp))
        previous = ctx.fbo
        fbo.use()
        ctx.viewport = viewport
        ctx.disable(mgl.BLEND | mgl.DEPTH_TEST | mgl.CULL_FACE)
        self._resolve_vao.render(mgl.TRIANGLES, vertices=3)
        if previous is not fbo:
            self.restore(previous)

    def copy_display(self, fbo: Any) -> None:
        """Cover all of ``fbo`` with :attr:`display_texture`, filtered (bilinear) when
        the sizes differ; the framebuffer bound before is bound again.

        The resolve program in linear mode without background, reading the display
        texture as its accumulation with one pass, outputs its samples unchanged: a
        filtered copy, far cheaper than a resolve at the larger size.
        """
        ctx, mgl = self.ctx, self._mgl
        r = self._resolve_prog
        self.display_texture.use(location=_UNIT_ACC)
        _set(r, "u_accum", _UNIT_ACC)
        _set(r, "u_inv_passes", 1.0)
        _set(r, "u_background", 0)
        _set(r, "u_linear", 1)
        previous = ctx.fbo
        fbo.use()
        ctx.viewport = (0, 0, *fbo.size)
        ctx.disable(mgl.BLEND | mgl.DEPTH_TEST | mgl.CULL_FACE)
        self._resolve_vao.render(mgl.TRIANGLES, vertices=3)
        if previous is not fbo:
            self.restore(previous)

    def resolve_display(self, scene: Scene) -> None:
        """Update :attr:`display_texture` from the accumulation."""
        self.resolve(scene, self.display_fbo, (0, 0, *self._size), linear=False)
        self.resolved_version = scene.picture_version

    def read_display(self) -> npt.NDArray[np.uint8]:
        """:attr:`display_texture` as uint8 (H, W, 4), top row first."""
        w, h = self._size
        data = self.display_fbo.read(components=4, dtype="f1")
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 4)[::-1].copy()

    def read_resolved(
        self, scene: Scene, *, linear: bool, background: bool
    ) -> npt.NDArray[np.float32]:
        """The resolved picture as float32 (H, W, 4), top row first."""
        w, h = self._size
        self.resolve(scene, self._linear_fbo, (0, 0, w, h), linear=linear, background=background)
        data = self._linear_fbo.read(components=4, dtype="f4")
        return np.frombuffer(data, dtype=np.float32).reshape(h, w, 4)[::-1].copy()

    # --- housekeeping ---------------------------------------------------------------

    def owns(self, fbo: Any) -> bool:
        """Whether ``fbo`` is one of this renderer's framebuffers."""
        return any(fbo is own for own in self._targets)

    def restore(self, fbo: Any) -> None:
        """Bind again a framebuffer the caller had bound; framebuffer 0 instead when it
        was one of ours, none or released (so no framebuffer the caller may release is
        left bound: moderngl re-binds the bound one when it creates another)."""
        if (
            fbo is None
            or self.owns(fbo)
            or type(getattr(fbo, "mglo", None)).__name__ == ("InvalidObject")
        ):
            self.ctx.detect_framebuffer(0).use()
            return
        fbo.use()

    def release(self) -> None:
        """Free all GL objects."""
        self._unbind_own()
        for obj in [*self._mesh_objects, *self._env_textures, *self._targets]:
            obj.release()
        self.brdf.release()
        for vao, prog in self._shade_programs.values():
            vao.release()
            prog.release()
        self._shade_programs = {}
        self._resolve_vao.release()
        for prog in (self._gbuffer_prog, self._resolve_prog):
            prog.release()
        self._mesh_objects, self._env_textures, self._targets = [], [], []

    def _unbind_own(self) -> None:
        """Bind framebuffer 0 if one of ours is bound: moderngl re-binds the bound
        framebuffer after creating another, which fails once ours is released."""
        if self.owns(self.ctx.fbo):
            self.ctx.detect_framebuffer(0).use()

    def _shade_program(self, n_lights: int, env_on: bool) -> tuple[Any, Any]:
        """The shading program (and its vertex array) for a scene kind."""
        key = (n_lights, 1 if env_on else 0)
        if key not in self._shade_programs:
            prog = self.ctx.program(
                vertex_shader=load_shader("fullscreen.vert"),
                fragment_shader=load_shader("shade.frag", {"N_LIGHTS": key[0], "ENV_ON": key[1]}),
            )
            self._shade_programs[key] = (self.ctx.vertex_array(prog, []), prog)
        return self._shade_programs[key]

    def _bind_environment(self, prog: Any, scene: Scene) -> None:
        for tex, (name, unit) in zip(self._env_textures, _ENV_UNITS, strict=True):
            tex.use(location=unit)
            _set(prog, name, unit)
        _set(prog, "u_env_size", self._env_size)
        _set_matrix(prog, "u_env_rot", scene.env_matrix())
