"""The display table reconstructed by a compute shader against the CPU path."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from brdfedit import merl, nbrdf, space
from brdfedit.material import Material
from brdfedit.render.gpu_reconstruct import (
    GpuReconstructor,
    choose_path,
    compute_available,
)
from brdfedit.render.texture import BrdfTexture, fit_lobe

pytestmark = pytest.mark.gl

#: The agreement the issue asks of the two paths, relative on valid entries (the
#: space's entries). Both evaluate e^Δ in float32, whose error lives on the scale
#: ρ + ε/w of the log-domain mapping, so that is the denominator; where ρ ≫ ε/w it is
#: the plain relative difference, also checked.
TOLERANCE = 1e-5


@pytest.fixture(scope="module")
def edited() -> Material:
    m = Material.open("blue-metallic-paint2")
    # A small step, so that the residual rule keeps part (not all, not none) of it.
    m.edit({"glossy": m.attributes()["glossy"] - 0.1})
    assert 0.0 < m.residual_weight < 1.0  # part of the residual is dropped
    return m


@pytest.fixture()
def compute_gl(isolated_gl: Any) -> Any:
    gl = isolated_gl  # compute-shader state stays out of the session's context
    if not compute_available(gl):
        pytest.skip("the context has no compute shaders (OpenGL < 4.3)")
    return gl


def _read(texture: BrdfTexture) -> npt.NDArray[np.float32]:
    return np.frombuffer(texture.texture.read(), dtype=np.float32).reshape(*merl.SHAPE, 4)


def _assert_same_table(
    gpu: npt.NDArray[np.float32], cpu: npt.NDArray[np.float32], sp: space.Space
) -> None:
    assert np.all(gpu[..., 3] == 1.0)
    assert np.all(np.isfinite(gpu)) and gpu.min() >= 0.0
    m = sp.mask
    # Outside the space's mask both carry the source's own values (or 0) unchanged.
    assert np.array_equal(gpu[~m], cpu[~m])
    g, c = gpu[m][:, :3].astype(np.float64), cpu[m][:, :3].astype(np.float64)
    scale = (space.EPSILON / sp.weights)[:, None]
    diff = np.abs(g - c)
    assert np.max(diff / (c + scale)) <= TOLERANCE
    # Plain relative difference where the value is well above ε/w.
    big = c > 10 * scale
    assert big.mean() > 0.3
    assert np.max(diff[big] / c[big]) <= TOLERANCE


@pytest.mark.parametrize("keep_all_residual", [False, True])
def test_gpu_and_cpu_paths_give_the_same_table(
    compute_gl: Any, edited: Material, keep_all_residual: bool
) -> None:
    weight = 1.0 if keep_all_residual else edited.residual_weight
    fast = edited._fast()
    texture = BrdfTexture(compute_gl)
    recon = GpuReconstructor(compute_gl)
    try:
        recon.load(fast)
        recon.write(texture, edited.lab, weight)
        gpu = _read(texture)
        cpu = fast.table_rgba(edited.lab, weight)
        _assert_same_table(gpu, cpu, edited.space)
        # Both are the float64 reconstruction within float32 precision of Δ (a large
        # edit: Δ up to a few units, so a few 1e-6 relative).
        exact = edited.space.reconstruct(edited.lab, edited.projection, weight).rgb
        m = edited.space.mask
        bound = 2e-5 * (exact[:, m] + space.EPSILON / edited.space.weights)
        assert np.all(np.abs(np.moveaxis(gpu[..., :3], -1, 0)[:, m] - exact[:, m]) <= bound)
        # The lobe from the GPU's 90-value profile is the CPU fit of the same table.
        assert texture.lobe == pytest.approx(fit_lobe(cpu))
        assert recon.write_bytes == 15 * 4 + 4  # an edit sends 15 coefficients (+ weight)
    finally:
        recon.release()
        texture.release()


def test_gpu_plain_reconstruction_matches_cpu(compute_gl: Any, edited: Material) -> None:
    fast = edited.space.fast_reconstructor(None)
    texture = BrdfTexture(compute_gl)
    recon = GpuReconstructor(compute_gl)
    try:
        recon.load(fast)
        recon.write(texture, edited.lab)
        _assert_same_table(_read(texture), fast.table_rgba(edited.lab), edited.space)
    finally:
        recon.release()
        texture.release()


def test_unedited_source_comes_back(compute_gl: Any) -> None:
    table = nbrdf.preset("red-fabric")
    m = Material(source=table, name="red-fabric")
    texture = BrdfTexture(compute_gl)
    recon = GpuReconstructor(compute_gl)
    try:
        recon.load(m._fast())
        recon.write(texture, m.lab, 1.0)
        gpu = np.moveaxis(_read(texture)[..., :3], -1, 0)
        rgb = table.rgb
        assert np.allclose(gpu, rgb, rtol=1e-6, atol=0)  # Δ = 0: the source itself
    finally:
        recon.release()
        texture.release()


class _Wrapped:
    """A real context whose compute shaders fail to build (a driver whose compiler
    rejects them) or that reports an older OpenGL; everything else is the context's."""

    def __init__(self, ctx: Any, *, version_code: int | None = None) -> None:
        self._ctx = ctx
        self._version_code = version_code
        self.compute_attempts = 0

    @property
    def version_code(self) -> int:
        return int(self._ctx.version_code if self._version_code is None else self._version_code)

    def compute_shader(self, source: str) -> Any:
        import moderngl

        self.compute_attempts += 1
        raise moderngl.Error("GLSL Compiler failed (compute shaders broken by the test)")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ctx, name)

    def __setattr__(self, name: str, value: Any) -> None:
        # The context's settings (viewport, blend_func, …) are the real context's.
        if name.startswith("_") or name == "compute_attempts":
            object.__setattr__(self, name, value)
        else:
            setattr(self._ctx, name, value)


def test_choice_follows_the_measured_times(
    compute_gl: Any,
    edited: Material,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    # Each path in turn is made slower than the other by far more than both take: the
    # choice must follow (a rule fixed to one path, or to the wrong sign, fails once).
    import time

    fast, lab, weight = edited._fast(), edited.lab, edited.residual_weight
    with caplog.at_level(logging.INFO, logger="brdfedit.render.gpu_reconstruct"):
        plain = choose_path(compute_gl, fast, lab, weight, 1)
    assert plain.cpu_ms > 0 and plain.gpu_ms > 0
    assert any("display reconstruction on the" in r.getMessage() for r in caplog.records)
    delay_s = 3.0 * (plain.cpu_ms + plain.gpu_ms) / 1000.0 + 0.2

    real_write = GpuReconstructor.write

    def slow_write(self: GpuReconstructor, *args: Any, **kwargs: Any) -> Any:
        time.sleep(delay_s)
        return real_write(self, *args, **kwargs)

    with monkeypatch.context() as patch:
        patch.setattr(GpuReconstructor, "write", slow_write)
        slow_gpu = choose_path(compute_gl, fast, lab, weight, 2)
    assert not slow_gpu.gpu and slow_gpu.gpu_ms >= delay_s * 1000.0 > slow_gpu.cpu_ms

    class SlowCpu:  # the material's reconstructor, its CPU table made slow
        def __getattr__(self, name: str) -> Any:
            return getattr(fast, name)

        def table_rgba(self, *args: Any, **kwargs: Any) -> Any:
            time.sleep(delay_s)
            return fast.table_rgba(*args, **kwargs)

    slow_cpu = choose_path(compute_gl, SlowCpu(), lab, weight, 2)
    assert slow_cpu.gpu and slow_cpu.cpu_ms >= delay_s * 1000.0 > slow_cpu.gpu_ms


def test_gpu_reconstructor_refuses_a_context_without_compute(edited: Material) -> None:
    class OldContext:  # an OpenGL 3.3 driver: the constructor must not even try compute
        version_code = 330

        def __getattr__(self, name: str) -> Any:
            raise AssertionError(f"{name} used on a context without compute")

    assert not compute_available(OldContext())
    with pytest.raises(Exception, match="compute shaders"):
        GpuReconstructor(OldContext())


def test_display_falls_back_to_cpu_when_compute_shaders_fail(
    compute_gl: Any,
    edited: Material,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    # The editor's start-up choice on a driver whose compute shaders do not build: it
    # tries them, says why it stays on the CPU, and the viewport then shows the
    # material from the CPU's table, the same picture as the GPU path gives.
    from brdfedit.gui import display
    from brdfedit.gui.display import DisplayMode, DisplayTable
    from brdfedit.gui.viewport import Viewport

    monkeypatch.delenv(display.RECONSTRUCT_ENV, raising=False)
    broken = _Wrapped(compute_gl)
    assert compute_available(broken)  # the driver claims OpenGL >= 4.3
    mode = DisplayMode()
    fast, lab, weight = edited._fast(), edited.lab, edited.residual_weight
    first = DisplayTable(fast=fast, lab=lab, weight=weight, rgba=None)
    with caplog.at_level(logging.INFO):
        display.choose(broken, first, mode)
    assert broken.compute_attempts >= 1  # it did try
    assert mode.chosen and not mode.gpu and "compute failed" in mode.reason
    assert any("GPU reconstruction unavailable" in r.getMessage() for r in caplog.records)
    # An older driver: compute is never tried, the CPU is chosen and the reason given.
    old = _Wrapped(compute_gl, version_code=330)
    old_mode = DisplayMode()
    display.choose(old, first, old_mode)
    assert old.compute_attempts == 0 and not old_mode.gpu
    assert "no compute shaders" in old_mode.reason

    table = display.display_table(edited, mode)  # what the worker publishes then
    assert table.rgba is not None  # the texture data, reconstructed on the CPU
    np.testing.assert_array_equal(table.rgba, fast.table_rgba(lab, weight))
    pictures = []
    for ctx, shown in ((broken, table), (compute_gl, first)):
        viewport = Viewport(ctx, (96, 96))
        viewport.set_material(shown, 1)
        viewport.update(ab=False)
        assert viewport.displayed_version == 1
        viewport.renderer.reset()
        viewport.renderer.render_samples(2)
        pictures.append(viewport.read_display().astype(np.int16))
    assert broken.compute_attempts == 1  # the viewport did not try again
    fallback, gpu_picture = pictures
    assert fallback.std() > 1.0  # a lit object, not a blank frame
    assert np.abs(fallback - gpu_picture).max() <= 1


def test_viewport_shows_the_same_picture_on_both_paths(compute_gl: Any, edited: Material) -> None:
    # The editor's viewport given the coordinates only (GPU) or the texture data (CPU).
    from brdfedit.gui.display import DisplayTable
    from brdfedit.gui.viewport import Viewport

    fast = edited._fast()
    lab, weight = edited.lab, edited.residual_weight
    pictures = []
    for rgba in (None, fast.table_rgba(lab, weight)):
        viewport = Viewport(compute_gl, (96, 96))
        viewport.set_material(DisplayTable(fast=fast, lab=lab, weight=weight, rgba=rgba), 1)
        viewport.update(ab=False)
        assert viewport.displayed_version == 1
        # The frame's time budget decides how many passes it made: compare equal ones.
        renderer = viewport.renderer
        renderer.reset()
        renderer.render_samples(2)
        pictures.append(viewport.read_display().astype(np.int16))
    gpu_picture, cpu_picture = pictures
    assert gpu_picture.std() > 1.0  # a lit object, not a blank frame
    assert np.abs(gpu_picture - cpu_picture).max() <= 1  # same table, same samples
