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
background visibility only change the final resolve. The first pass after a reset
is unjittered and reuses its geometry buffer while the geometry (mesh, camera, size)
is unchanged, so a new material or light costs one shading pass. There is no
shadowing or interreflection (a material preview, like most BRDF viewers).

:class:`Renderer` is a facade over two parts: the scene state
(:class:`~brdfedit.render.scene.Scene`, pure Python: camera, lights, environment and
mesh choice, picture settings, sample count; it validates every setting) and the GPU
resources (:class:`~brdfedit.render.gpu.GpuResources`: programs, textures,
framebuffers, vertex arrays and the draws).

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
    r.copy_picture(fbo)                          # the picture into another size, filtered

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

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import merl
from ..errors import InputError
from .camera import Camera
from .environments import Environment, environment_from_spec
from .gpu import GpuResources, load_shader
from .meshes import Mesh, mesh_from_spec
from .scene import MAX_LIGHTS, MAX_SIZE, DirectionalLight, Scene
from .texture import LobeFit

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

#: The environment built on first use when a caller sets none.
DEFAULT_ENVIRONMENT = "studio"


def lambertian_table(albedo: float | Sequence[float] = 0.5) -> npt.NDArray[np.float64]:
    """A Lambertian BRDF (ρ = albedo/π) on the MERL grid, shape (3, 90, 90, 180)."""
    a = np.broadcast_to(np.asarray(albedo, dtype=np.float64), (3,))
    return np.broadcast_to((a / np.pi)[:, None, None, None], (3, *merl.SHAPE)).copy()


class _FromScene:
    """A read-only renderer attribute that is its scene's attribute ``name`` (default:
    the same name)."""

    def __init__(self, doc: str, name: str | None = None) -> None:
        self.__doc__ = doc
        self._name = name or ""

    def __set_name__(self, owner: type, name: str) -> None:
        self._name = self._name or name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return getattr(obj.scene, self._name)


class _ToScene:
    """A renderer method that hands its arguments to the scene's method of the same
    name (which validates them) and restarts the accumulation when that reports a
    change of what is seen."""

    def __init__(self, doc: str) -> None:
        self.__doc__ = doc
        self._name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self._name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        method = getattr(obj.scene, self._name)

        def call(*args: Any, **kwargs: Any) -> None:
            if method(*args, **kwargs):
                obj.reset()

        call.__doc__ = self.__doc__
        return call


class Renderer:
    """Progressive renderer of a tabulated BRDF on a mesh (see the module docstring).

    A facade over the scene state (:attr:`scene`, a :class:`~brdfedit.render.scene.Scene`:
    camera, lights, environment and mesh choice, picture settings, sample count; no GL)
    and the GPU resources (:attr:`gpu`, a :class:`~brdfedit.render.gpu.GpuResources`:
    programs, textures, framebuffers; the draws).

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
        self.ctx = ctx
        self.scene = Scene(size, samples_per_pass, jitter)
        self.gpu = GpuResources(ctx, self.scene.size)
        self.set_material(lambertian_table(0.5))
        self.set_mesh("sphere")
        # The default environment is built on first use (a caller usually sets one).
        self._env_pending: str | None = DEFAULT_ENVIRONMENT

    # --- scene -------------------------------------------------------------------

    size = _FromScene("(width, height) in pixels.")
    samples_per_pass = _FromScene("Environment sample pairs per pixel in one pass.")
    lights = _FromScene("The directional lights.")
    env_rotation = _FromScene("Environment rotation in degrees.")
    camera = _FromScene("The camera as set.")
    exposure = _FromScene("Exposure in EV stops.")
    tonemap = _FromScene("The tone curve's name.")
    background = _FromScene("Whether the environment is shown behind the object.")
    sample_count = _FromScene("Samples per pixel accumulated since the last reset.")
    samples = _FromScene("Same as :attr:`sample_count`.", "sample_count")
    passes = _FromScene("Passes accumulated since the last reset.")
    picture_version = _FromScene("A number that changes whenever the resolved picture would.")

    set_env_rotation = _ToScene(
        """Turn the environment about +y by ``degrees``: what the map shows at +z
        moves towards +x (a right-handed turn about +y)."""
    )
    set_lights = _ToScene("Replace the directional lights (at most :data:`MAX_LIGHTS`).")
    set_camera = _ToScene(
        """``set_camera(camera=None, *, eye=None, target=None, **fields)``: use a
        :class:`~brdfedit.render.camera.Camera`, or change the current one.

        ``eye`` (with ``target``, default the origin) places an orbit camera looking
        at the target; other keywords are Camera fields (``fov``, ``projection``,
        ``azimuth``, ``elevation``, ``distance``, ``extent``). Resets the accumulation
        when the view changes."""
    )
    # Picture settings: the resolve only, no reset.
    set_exposure = _ToScene("Exposure in EV stops (radiance × 2^ev before the tone curve).")
    set_tonemap = _ToScene('Tone curve: ``"linear"`` or ``"filmic"``.')
    set_background = _ToScene("Show the environment behind the object, or make it transparent.")

    @property
    def jitter(self) -> bool:
        """Whether passes are jittered by a sub-pixel offset (anti-aliasing)."""
        return self.scene.jitter

    @jitter.setter
    def jitter(self, value: bool) -> None:
        if self.scene.set_jitter(value):
            self.reset()

    @property
    def lobe(self) -> LobeFit:
        """The sampling lobe fitted to the current material."""
        return self.gpu.brdf.lobe

    def set_material(
        self, rgb: npt.ArrayLike | merl.MerlBRDF, valid: npt.ArrayLike | None = None
    ) -> None:
        """Upload a BRDF table (3, 90, 90, 180) of physical values, or a MerlBRDF.

        ``valid`` (90, 90, 180) marks measured entries (a MerlBRDF brings its own);
        entries that are invalid, negative or not finite are filled from their nearest
        valid neighbour. Resets the accumulation.
        """
        self.gpu.brdf.update(rgb, valid)
        self.reset()

    def set_material_prepared(self, data: npt.NDArray[np.float32]) -> None:
        """Upload texture data that is already prepared, (90, 90, 180, 4) float32,
        finite and ≥ 0 (e.g. ``FastReconstructor.table_rgba``). Resets the accumulation."""
        self.gpu.brdf.update_prepared(data)
        self.reset()

    def set_material_gpu(self, recon: Any, lab: npt.ArrayLike, residual_weight: float) -> None:
        """Have a loaded :class:`~brdfedit.render.gpu_reconstruct.GpuReconstructor`
        write this renderer's BRDF texture at ``lab``. Resets the accumulation."""
        recon.write(self.gpu.brdf, lab, residual_weight)
        self.reset()

    @property
    def mesh(self) -> Mesh:
        """The mesh shown."""
        if self.scene.mesh is None:  # cannot happen: the constructor sets one
            raise RuntimeError("renderer has no mesh")
        return self.scene.mesh

    def set_mesh(self, mesh: Mesh | str) -> None:
        """Show ``"sphere"``, ``"teapot"``, a mesh file (via trimesh) or a :class:`Mesh`."""
        m = mesh_from_spec(mesh)
        self.gpu.upload_mesh(m)
        self.scene.set_mesh(m)
        self.reset()

    def set_environment(self, env: Environment | str | None) -> None:
        """Light with an environment: a name (studio, sky, furnace, none), an image
        path (.hdr, .exr, …) or an :class:`Environment`; ``None`` means none."""
        e = environment_from_spec(env)
        self._env_pending = None
        self.gpu.upload_environment(e)
        self.scene.set_environment(e)
        self.reset()

    @property
    def environment(self) -> Environment:
        """The current environment."""
        self._ensure_environment()
        if self.scene.environment is None:  # cannot happen: _ensure_environment sets it
            raise RuntimeError("renderer has no environment")
        return self.scene.environment

    def orbit(self, **changes: Any) -> Camera:
        """Change some camera fields (azimuth, elevation, distance, fov, projection, …)."""
        self.set_camera(self.scene.camera.with_(**changes))
        return self.scene.camera

    @property
    def view_camera(self) -> Camera:
        """The camera as used: a perspective camera without a distance is framed on the
        mesh (its vertices fill 90 % of the frame's smaller side)."""
        return self.scene.view_camera()

    def resize(self, size: tuple[int, int] | Sequence[int]) -> None:
        """Change the image size in pixels (resets the accumulation)."""
        if self.scene.set_size(size):
            self.gpu.make_targets(self.scene.size)
            self.reset()

    # --- accumulation ------------------------------------------------------------

    def reset(self) -> None:
        """Start the accumulation again (called by every change to the scene)."""
        self.scene.reset()
        self.gpu.clear_accumulation()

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
        spp = self.scene.samples_per_pass
        passes = -(-int(n) // spp)
        if passes:
            self._ensure_environment()
        previous = self.ctx.fbo
        try:
            for _ in range(passes):
                self.gpu.sample_pass(self.scene)
                self.scene.add_pass()
                if progress is not None:
                    progress(spp)
        finally:
            self.gpu.finish_passes()
            self.gpu.restore(previous)
        return passes * spp

    # --- output --------------------------------------------------------------------

    def read_linear(self, background: bool = False) -> npt.NDArray[np.float32]:
        """Mean linear radiance, float32 (H, W, 3), first row at the top.

        Outside the object it is 0 unless ``background`` is True (then the
        environment seen through each pixel centre). Edge pixels hold coverage ×
        radiance (premultiplied).
        """
        self._ensure_environment()
        return self.gpu.read_resolved(self.scene, linear=True, background=background)[..., :3]

    def read_alpha(self) -> npt.NDArray[np.float32]:
        """Coverage of each pixel by the object in [0, 1], float32 (H, W), top row first."""
        self._ensure_environment()
        return self.gpu.read_resolved(self.scene, linear=True, background=False)[..., 3]

    def read_display(self) -> npt.NDArray[np.uint8]:
        """The picture (exposure, tone curve, sRGB), uint8 (H, W, 4), top row first.

        Alpha is 255 with the background shown, else the coverage (straight alpha).
        """
        self.resolve()
        return self.gpu.read_display()

    def resolve(self) -> None:
        """Update :attr:`display_texture` from the accumulation."""
        self._ensure_environment()
        self.gpu.resolve_display(self.scene)

    def draw(self, framebuffer: Any, viewport: tuple[int, int, int, int] | None = None) -> None:
        """Resolve the picture into another framebuffer (e.g. ``ctx.screen``), filtered
        when its size differs.

        ``viewport`` = (x, y, width, height) in that framebuffer's pixels, default all.
        """
        self._ensure_environment()
        if viewport is None:
            width, height = framebuffer.size
            viewport = (0, 0, int(width), int(height))
        self.gpu.resolve(self.scene, framebuffer, viewport, linear=False)

    def copy_picture(self, framebuffer: Any) -> None:
        """Copy the picture (:attr:`display_texture`) over all of ``framebuffer``,
        bilinearly filtered when its size differs (cheaper than :meth:`draw` there)."""
        if self.gpu.resolved_version != self.scene.picture_version:
            self.resolve()
        self.gpu.copy_display(framebuffer)

    @property
    def display_texture(self) -> Any:
        """RGBA8 texture of the picture (bottom row first), resolved on access when
        samples or picture settings changed since the last :meth:`resolve`."""
        if self.gpu.resolved_version != self.scene.picture_version:
            self.resolve()
        return self.gpu.display_texture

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
        self.gpu.release()

    def _ensure_environment(self) -> None:
        if self._env_pending is not None:
            self.set_environment(self._env_pending)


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
