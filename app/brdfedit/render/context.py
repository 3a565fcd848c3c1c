"""The one place that creates OpenGL contexts.

- :func:`create_headless_context` — a standalone context without a window (EGL first,
  which works on a headless machine with Mesa llvmpipe or a GPU driver; then the
  platform default). Used by tests, thumbnails and ``brdfedit render``.
- :func:`attach_current_context` — wraps the context that a window toolkit (GLFW in
  the editor) has made current, so the renderer draws into the window's GL.
- :func:`made_current` — a block in which a context is current on this thread, the one
  current before it current again after it.

moderngl issues every call into whatever context is current on the thread; it never
makes its own context current. Creating a standalone context makes it current, and
moderngl's ``release()`` leaves the thread bound to the destroyed context (EGL defers
the destruction of a current context). Code that drew in another context afterwards
then drew into the wrong one or, once that one was unbound (an editor window), into
none: ``cannot create program`` and ``GL_INVALID_OPERATION`` in a long process such
as the test suite. So a headless context's ``release()`` gives the thread back to the
EGL context that was current when it was made (or to none).

Shaders target GLSL 3.30 core, so a 3.3 context suffices (macOS offers 4.1 core).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import logging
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
    "made_current",
]

_log = logging.getLogger(__name__)

#: Minimum OpenGL version (as moderngl's ``require``: 330 = 3.3 core).
GL_REQUIRE = 330


class GLUnavailableError(BrdfEditError):
    """No usable OpenGL context could be created."""


def create_headless_context(require: int = GL_REQUIRE) -> Any:
    """A standalone moderngl context (no window), current on this thread.

    Its ``release()`` makes the EGL context that was current on this thread before it
    was created current again (or none, if none was), instead of leaving the thread
    bound to the released context.

    Raises
    ------
    GLUnavailableError
        If neither EGL nor the platform default gives an OpenGL ≥ ``require`` context.
    """
    import moderngl

    previous = _current_egl()
    errors = []
    for backend in ("egl", None):
        try:
            if backend is None:
                ctx = moderngl.create_standalone_context(require=require)
            else:
                # (moderngl's stubs type **settings wrongly)
                ctx = moderngl.create_standalone_context(require=require, backend=backend)  # type: ignore[arg-type]
        except Exception as exc:  # moderngl/glcontext raise plain Exceptions
            errors.append(f"{backend or 'default'}: {exc}")
            continue
        own = _current_egl()
        if own is not None and previous is not None and own.context == previous.context:
            own = None  # not an EGL context (the platform default): nothing to hand back
        return _adopt(ctx, own, previous)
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


@functools.cache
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
    lib.eglGetError.restype = ctypes.c_int
    return lib


class _EglBinding:
    """What is current on this thread through EGL: display, draw/read surfaces, context."""

    __slots__ = ("context", "display", "draw", "read")

    def __init__(self, display: int, draw: int | None, read: int | None, context: int) -> None:
        self.display, self.draw, self.read, self.context = display, draw, read, context

    def make_current(self) -> bool:
        """Bind it again; False (logged) when EGL refuses, e.g. the context is gone."""
        lib = egl_library()
        if lib.eglMakeCurrent(self.display, self.draw, self.read, self.context):
            return True
        _log.warning(
            "could not make EGL context %#x current again (EGL error %#x)",
            self.context,
            lib.eglGetError(),
        )
        return False


def _current_egl() -> _EglBinding | None:
    """The EGL binding current on this thread; ``None`` without one (or without EGL)."""
    lib = egl_library()
    if lib is None:
        return None
    display = lib.eglGetCurrentDisplay()
    context = lib.eglGetCurrentContext()
    if not display or not context:
        return None
    return _EglBinding(
        display, lib.eglGetCurrentSurface(_EGL_DRAW), lib.eglGetCurrentSurface(_EGL_READ), context
    )


def _unbind(display: int) -> None:
    """No EGL context current on this thread (a released one is then really destroyed)."""
    lib = egl_library()
    if not lib.eglMakeCurrent(display, None, None, None):
        _log.warning("could not unbind the EGL context (EGL error %#x)", lib.eglGetError())


def _give_back(own: _EglBinding, previous: _EglBinding | None) -> None:
    """After ``own`` was released: bind ``previous`` if ``own`` is still current here."""
    lib = egl_library()
    if lib is None or lib.eglGetCurrentContext() != own.context:
        return  # another context was made current since: leave it so
    if previous is None or not previous.make_current():
        _unbind(own.display)


@functools.cache
def _headless_class() -> type:
    """moderngl.Context with a release that gives the thread back (moderngl loaded late)."""
    import moderngl

    class HeadlessContext(moderngl.Context):
        _egl_own: _EglBinding | None = None
        _egl_previous: _EglBinding | None = None

        def release(self) -> None:
            """Release the context (moderngl), then bind the one current before it.

            Released first, while still current, so that moderngl's own clean-up goes
            to this context; EGL destroys it once it is no longer current.
            """
            own, self._egl_own = self._egl_own, None
            super().release()
            if own is not None:
                _give_back(own, self._egl_previous)
            self._egl_previous = None

    return HeadlessContext


def _adopt(ctx: Any, own: _EglBinding | None, previous: _EglBinding | None) -> Any:
    """Make a context moderngl created one of :func:`_headless_class` (same object)."""
    ctx.__class__ = _headless_class()
    ctx._egl_own = own
    ctx._egl_previous = previous
    return ctx


@contextmanager
def made_current(ctx: Any) -> Iterator[Any]:
    """``ctx`` is current on this thread within the block; the previous one after it.

    Unlike ``with ctx:`` alone (which keeps one previous context per moderngl context),
    blocks of one context nest.
    """
    with current_context_kept(), ctx:
        yield ctx


@contextmanager
def current_context_kept() -> Iterator[None]:
    """The EGL context current on this thread before the block is current again after it.

    A context made current inside the block (a window's, one made and not released)
    otherwise stays current, and the caller's next GL call goes to it. If none was current
    before, none is after.
    """
    lib = egl_library()
    if lib is None:
        yield
        return
    before = _current_egl()
    try:
        yield
    finally:
        if before is not None:
            if lib.eglGetCurrentContext() != before.context:
                before.make_current()
        else:
            display = lib.eglGetCurrentDisplay()
            if display:
                _unbind(display)
