"""The one place that creates OpenGL contexts.

- :func:`create_headless_context` — a standalone context without a window (EGL first,
  which works on a headless machine with Mesa llvmpipe or a GPU driver; then the
  platform default). Used by tests, thumbnails and ``brdfedit render``.
- :func:`attach_current_context` — wraps the context that a window toolkit (GLFW in
  the editor) has made current, so the renderer draws into the window's GL.

Shaders target GLSL 3.30 core, so a 3.3 context suffices (macOS offers 4.1 core).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..errors import BrdfEditError

__all__ = [
    "GL_REQUIRE",
    "GLUnavailableError",
    "attach_current_context",
    "create_headless_context",
    "current_context_kept",
    "describe",
    "egl_library",
    "is_software_renderer",
]

#: Minimum OpenGL version (as moderngl's ``require``: 330 = 3.3 core).
GL_REQUIRE = 330


class GLUnavailableError(BrdfEditError):
    """No usable OpenGL context could be created."""


def create_headless_context(require: int = GL_REQUIRE) -> Any:
    """A standalone moderngl context (no window).

    Raises
    ------
    GLUnavailableError
        If neither EGL nor the platform default gives an OpenGL ≥ ``require`` context.
    """
    import moderngl

    errors = []
    for backend in ("egl", None):
        try:
            if backend is None:
                return moderngl.create_standalone_context(require=require)
            # (moderngl's stubs type **settings wrongly)
            return moderngl.create_standalone_context(require=require, backend=backend)  # type: ignore[arg-type]
        except Exception as exc:  # moderngl/glcontext raise plain Exceptions
            errors.append(f"{backend or 'default'}: {exc}")
    raise GLUnavailableError("cannot create an OpenGL context (" + "; ".join(errors) + ")")


def attach_current_context(require: int = GL_REQUIRE) -> Any:
    """Wrap the OpenGL context current on this thread (e.g. a GLFW window's).

    Raises
    ------
    GLUnavailableError
        If no context is current or its version is below ``require``.
    """
    import moderngl

    try:
        return moderngl.create_context(require=require)
    except Exception as exc:
        raise GLUnavailableError(f"cannot attach to the current OpenGL context ({exc})") from None


def describe(ctx: Any) -> str:
    """One line naming the GL renderer and version of a context."""
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} — OpenGL {info.get('GL_VERSION', '?')}"


def is_software_renderer(ctx: Any) -> bool:
    """True for Mesa's llvmpipe (the CPU rasteriser our golden images come from)."""
    return "llvmpipe" in str(ctx.info.get("GL_RENDERER", "")).lower()


_EGL_DRAW = 0x3059
_EGL_READ = 0x305A


def egl_library() -> Any:
    """libEGL through ctypes (Linux), or ``None`` where it cannot be loaded."""
    if not sys.platform.startswith("linux"):
        return None
    name = ctypes.util.find_library("EGL") or "libEGL.so.1"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        return None
    lib.eglGetCurrentDisplay.restype = ctypes.c_void_p
    lib.eglGetCurrentContext.restype = ctypes.c_void_p
    lib.eglGetCurrentSurface.restype = ctypes.c_void_p
    lib.eglGetCurrentSurface.argtypes = [ctypes.c_int]
    lib.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
    lib.eglMakeCurrent.restype = ctypes.c_uint
    return lib


@contextmanager
def current_context_kept() -> Iterator[None]:
    """The EGL context current on this thread before the block is current again after it.

    A context made (and released) inside the block, e.g. a still render's own headless
    one, otherwise leaves the thread with no current context, and the caller's next GL
    call fails.
    """
    lib = egl_library()
    if lib is None:
        yield
        return
    display = lib.eglGetCurrentDisplay()
    context = lib.eglGetCurrentContext()
    draw = lib.eglGetCurrentSurface(_EGL_DRAW)
    read = lib.eglGetCurrentSurface(_EGL_READ)
    try:
        yield
    finally:
        if display and context:
            lib.eglMakeCurrent(display, draw, read, context)
