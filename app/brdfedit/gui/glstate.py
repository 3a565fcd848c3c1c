"""Coexistence of the window's GL context with a headless (EGL) one in one process.

With Mesa, a window context made current by GLX on a thread where an EGL context is
current fails with an X error (``BadAccess`` on ``X_GLXMakeCurrent``), which ends the
process. That happens when the editor opens after a headless renderer was used in the
same process (the test suite, a script that rendered thumbnails first).
:func:`egl_released` unbinds the EGL context for the life of the window and binds it
again afterwards, so both keep working.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from ..render.context import egl_library

__all__ = ["egl_released"]

_EGL_DRAW = 0x3059
_EGL_READ = 0x305A


_libegl = egl_library


@contextmanager
def egl_released() -> Iterator[None]:
    """Within the block no EGL context is current on this thread (restored after)."""
    lib = _libegl()
    if lib is None or "libEGL" not in _loaded_libraries():
        yield
        return
    display = lib.eglGetCurrentDisplay()
    context = lib.eglGetCurrentContext()
    if not display or not context:
        yield
        return
    draw = lib.eglGetCurrentSurface(_EGL_DRAW)
    read = lib.eglGetCurrentSurface(_EGL_READ)
    lib.eglMakeCurrent(display, None, None, None)
    try:
        yield
    finally:
        lib.eglMakeCurrent(display, draw, read, context)


def _loaded_libraries() -> str:
    """Names of the shared libraries mapped into this process (Linux)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            return maps.read()
    except OSError:
        return "libEGL"  # cannot tell: try anyway
