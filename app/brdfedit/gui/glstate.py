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

from ..render.context import current_context_kept, egl_library

__all__ = ["egl_released"]

_libegl = egl_library


@contextmanager
def egl_released() -> Iterator[None]:
    """Within the block no EGL context is current on this thread (restored after).

    Restoring goes through :func:`~brdfedit.render.context.current_context_kept`, which
    logs (instead of ignoring) an EGL context that cannot be bound again.
    """
    lib = _libegl()
    if lib is None or "libEGL" not in _loaded_libraries():
        yield
        return
    with current_context_kept():
        display = lib.eglGetCurrentDisplay()
        if display and lib.eglGetCurrentContext():
            lib.eglMakeCurrent(display, None, None, None)
        yield


def _loaded_libraries() -> str:
    """Names of the shared libraries mapped into this process (Linux)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            return maps.read()
    except OSError:
        return "libEGL"  # cannot tell: try anyway
