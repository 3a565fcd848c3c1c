"""Reconstruction of the display table on the GPU (OpenGL 4.3 compute shaders).

:class:`GpuReconstructor` keeps the arrays of a
:class:`~brdfedit.space.FastReconstructor` (the basis and the source's values,
offsets and residual, float32 on the whole MERL grid) in GPU storage buffers, uploaded
once per material. An edit then uploads only the 15 coefficients and the residual
share, and ``shaders/reconstruct.comp`` writes the table into a GPU buffer laid out as
the renderer's RGBA32F 3-D texture, which is then copied into the texture on the GPU:
no CPU reconstruction and no upload from the CPU per edit. A second small shader
(``lobe_profile.comp``) reduces the table to the 90-value profile the sampling lobe is
fitted to, so only 360 bytes come back.

The CPU path stays for saving (float64, :meth:`~brdfedit.space.Space.reconstruct`)
and for drivers without compute shaders (:func:`compute_available`);
:func:`choose_path` times both once and says which is faster.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import merl
from ..errors import BrdfEditError
from ..space import FastReconstructor
from .gpu import load_shader
from .texture import BrdfTexture, LobeFit, fit_lobe_profile

__all__ = [
    "COMPUTE_VERSION",
    "GpuReconstructor",
    "PathChoice",
    "choose_path",
    "compute_available",
]

#: OpenGL version (× 100) with compute shaders and shader storage buffers.
COMPUTE_VERSION = 430
_GROUP = 256
_BIND_BASIS, _BIND_SCALE, _BIND_BASE, _BIND_RESIDUAL, _BIND_PROFILE, _BIND_TABLE = range(6)
_log = logging.getLogger(__name__)


def compute_available(ctx: Any) -> bool:
    """Whether ``ctx`` runs compute shaders (OpenGL ≥ 4.3)."""
    return int(getattr(ctx, "version_code", 0)) >= COMPUTE_VERSION


class GpuReconstructor:
    """The display table of one material, reconstructed by a compute shader.

    Parameters
    ----------
    ctx
        A moderngl context of OpenGL ≥ 4.3.

    Raises
    ------
    BrdfEditError
        If the context has no compute shaders.
    """

    def __init__(self, ctx: Any) -> None:
        if not compute_available(ctx):
            raise BrdfEditError(
                f"GPU reconstruction needs OpenGL {COMPUTE_VERSION / 100:.1f} compute shaders, "
                f"the context has {getattr(ctx, 'version_code', 0) / 100:.1f}"
            )
        self.ctx = ctx
        self._programs = {
            plain: ctx.compute_shader(load_shader("reconstruct.comp", {"PLAIN": int(plain)}))
            for plain in (False, True)
        }
        self._profile_prog = ctx.compute_shader(load_shader("lobe_profile.comp"))
        self._profile = ctx.buffer(reserve=4 * merl.N_THETA_H)
        self._table = ctx.buffer(reserve=4 * 4 * merl.N_ENTRIES)
        self._basis: Any = None
        self._basis_key = -1
        self._arrays: list[Any] = []
        self.fast: FastReconstructor | None = None
        #: Bytes uploaded by the last :meth:`load` (per material) and per :meth:`write`.
        self.load_bytes = 0
        self.write_bytes = 0

    def load(self, fast: FastReconstructor) -> None:
        """Upload a material's arrays (the basis only when the space changed)."""
        self.load_bytes = 0
        if self._basis is None or self._basis_key != id(fast.basis_t):
            if self._basis is not None:
                self._basis.release()
            self._basis = self.ctx.buffer(np.ascontiguousarray(fast.basis_t).tobytes())
            self._basis_key = id(fast.basis_t)
            self.load_bytes += fast.basis_t.nbytes
        for buf in self._arrays:
            buf.release()
        if fast.source is None:
            arrays = [fast.scale_a, fast.scale_b, fast.mean]
        else:
            arrays = [fast.scale_c, fast.rho_src, fast.residual]
        self._arrays = [self.ctx.buffer(np.ascontiguousarray(a).tobytes()) for a in arrays]
        self.load_bytes += sum(int(a.nbytes) for a in arrays)
        self.fast = fast

    def write(self, texture: BrdfTexture, lab: npt.ArrayLike, residual_weight: float = 1.0) -> None:
        """Reconstruct the loaded material at ``lab`` into ``texture`` and refit its lobe.

        Parameters
        ----------
        texture
            The renderer's BRDF texture (written in place).
        lab
            (L, a, b) per component, shape (5, 3).
        residual_weight
            Share of the source's residual kept, in [0, 1].
        """
        fast = self.fast
        if fast is None:
            raise BrdfEditError("no material loaded for GPU reconstruction")
        coef = fast._coefficients(lab)
        plain = fast.source is None
        prog = self._programs[plain]
        prog["u_coef"].write(np.ascontiguousarray(coef, dtype=np.float32).tobytes())
        if not plain:
            prog["u_drop"].value = float(1.0 - residual_weight)
        self.write_bytes = coef.nbytes + 4
        self._basis.bind_to_storage_buffer(_BIND_BASIS)
        bindings = (_BIND_SCALE, _BIND_BASE, _BIND_RESIDUAL)
        for binding, buf in zip(bindings, self._arrays, strict=True):
            buf.bind_to_storage_buffer(binding)
        self._table.bind_to_storage_buffer(_BIND_TABLE)
        prog.run(group_x=(merl.N_ENTRIES + _GROUP - 1) // _GROUP)
        self.ctx.memory_barrier()
        texture.texture.write(self._table)  # buffer → texture, on the GPU
        texture.lobe = self.lobe()

    def lobe(self) -> LobeFit:
        """The sampling lobe of the last table written (a 90-value reduction on the GPU)."""
        self._table.bind_to_storage_buffer(_BIND_TABLE)
        self._profile.bind_to_storage_buffer(_BIND_PROFILE)
        self._profile_prog.run(group_x=merl.N_THETA_H)
        self.ctx.memory_barrier()
        profile = np.frombuffer(self._profile.read(), dtype=np.float32)
        return fit_lobe_profile(profile)

    def release(self) -> None:
        """Free the GPU buffers."""
        for buf in [*self._arrays, self._basis, self._profile, self._table]:
            if buf is not None:
                buf.release()
        self._arrays = []
        self._basis = None


@dataclass(frozen=True)
class PathChoice:
    """Which display reconstruction is faster here, as measured by :func:`choose_path`."""

    #: True to reconstruct on the GPU.
    gpu: bool
    #: Best time of an edit on the CPU path (reconstruction + texture upload), ms;
    #: ``nan`` when unavailable.
    cpu_ms: float
    #: Best time of an edit on the GPU path (the compute shader, to completion), ms;
    #: ``nan`` when unavailable.
    gpu_ms: float
    #: One line for the log.
    reason: str


def choose_path(
    ctx: Any, fast: FastReconstructor, lab: npt.ArrayLike, weight: float, repeat: int = 3
) -> PathChoice:
    """Time an edit on both paths once (at start-up) and pick the faster; logs the choice.

    Both write into a scratch texture, so the renderer's own is untouched.
    """
    texture = BrdfTexture(ctx)
    try:
        cpu = []
        for _ in range(repeat):
            start = time.perf_counter()
            texture.update_prepared(fast.table_rgba(lab, weight))
            ctx.finish()
            cpu.append((time.perf_counter() - start) * 1000.0)
        cpu_ms = min(cpu)
        if not compute_available(ctx):
            choice = PathChoice(False, cpu_ms, float("nan"), "no compute shaders (OpenGL < 4.3)")
        else:
            try:
                recon = GpuReconstructor(ctx)
            except Exception as exc:  # shader compile or link failure on this driver
                _log.warning("GPU reconstruction unavailable: %s", exc)
                choice = PathChoice(False, cpu_ms, float("nan"), f"compute failed: {exc}")
            else:
                recon.load(fast)
                gpu = []
                for _ in range(repeat):
                    start = time.perf_counter()
                    recon.write(texture, lab, weight)
                    ctx.finish()
                    gpu.append((time.perf_counter() - start) * 1000.0)
                recon.release()
                gpu_ms = min(gpu)
                faster = gpu_ms < cpu_ms
                choice = PathChoice(
                    faster,
                    cpu_ms,
                    gpu_ms,
                    f"GPU {gpu_ms:.1f} ms vs CPU {cpu_ms:.1f} ms per edit",
                )
    finally:
        texture.release()
    _log.info("display reconstruction on the %s: %s", "GPU" if choice.gpu else "CPU", choice.reason)
    return choice
