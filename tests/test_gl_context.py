"""The thread's current GL context across headless contexts, in-process renders and windows.

moderngl draws in whatever context is current on the thread. These tests repeat, in one
process, what made every draw of the renderer's tests fail when they ran after other
modules: an in-process ``brdfedit render`` (a headless context of its own, released)
followed by an editor window (:func:`~brdfedit.gui.glstate.egl_released`) had left the
thread bound to a destroyed context, then to none, so the session's context drew nowhere
(``cannot create program``, ``GL_INVALID_OPERATION``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import cli, merl
from brdfedit.gui.glstate import egl_released
from brdfedit.render import lambertian_table
from brdfedit.render.context import (
    create_headless_context,
    current_context_kept,
    egl_library,
    made_current,
)

pytestmark = pytest.mark.gl

#: The colour the test triangle writes, as 8-bit RGBA.
RED = (255, 0, 0, 255)
#: Side of the test framebuffer, pixels.
SIZE = 4

_VERTEX = "#version 330\nin vec2 p;\nvoid main() { gl_Position = vec4(p, 0.0, 1.0); }\n"
_FRAGMENT = "#version 330\nout vec4 c;\nvoid main() { c = vec4(1.0, 0.0, 0.0, 1.0); }\n"


def _current() -> int:
    lib = egl_library()
    return int(lib.eglGetCurrentContext() or 0)


def _handle(ctx: Any) -> int:
    """The EGL context behind a moderngl context (made current for a moment)."""
    with made_current(ctx):
        return _current()


@pytest.fixture()
def egl() -> Iterator[None]:
    """Skip without EGL; the thread's current context is the same after the test."""
    if egl_library() is None:
        pytest.skip("needs libEGL (Linux)")
    with current_context_kept():
        yield


@pytest.fixture()
def own_ctx(egl: None) -> Iterator[Any]:
    """A headless EGL context of the test's own (the caller's "session" context)."""
    with current_context_kept():
        ctx = create_headless_context()
    if not _handle(ctx):
        ctx.release()
        pytest.skip("the headless context is not an EGL one")
    yield ctx
    ctx.release()


class _Scene:
    """A full-screen red triangle into a small framebuffer, made in one context."""

    def __init__(self, ctx: Any) -> None:
        self.ctx = ctx
        self.prog = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        vbo = ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes())
        self.vao = ctx.vertex_array(self.prog, [(vbo, "2f", "p")])
        self.fbo = ctx.simple_framebuffer((SIZE, SIZE))

    def draw(self) -> np.ndarray:
        self.fbo.use()
        self.fbo.clear(0.0, 0.0, 0.0, 0.0)
        self.vao.render()
        return np.frombuffer(self.fbo.read(components=4), np.uint8).reshape(SIZE, SIZE, 4)


def _render_in_process(tmp_path: Path) -> None:
    """What ``tests/test_render_cli.py`` does: ``brdfedit render`` in this process."""
    src = tmp_path / "lambert.binary"
    merl.write(src, merl.MerlBRDF.from_rgb(lambertian_table(0.5)))
    args = ["render", str(src), "-o", str(tmp_path / "r.png"), "--size", "8", "--spp", "1"]
    assert cli.main([*args, "--env", "none", "--light", "0,0,1", "--quiet"]) == 0


def _headless_made_and_released(tmp_path: Path) -> None:
    create_headless_context().release()


@pytest.mark.parametrize(
    "other", [_render_in_process, _headless_made_and_released], ids=["cli-render", "headless"]
)
def test_draws_after_another_context_was_released_and_a_window_opened(
    own_ctx: Any, tmp_path: Path, other: Callable[[Path], None]
) -> None:
    """The poisoning sequence; the caller's context is not made current again by hand."""
    with made_current(own_ctx):
        scene = _Scene(own_ctx)  # like a module-scoped renderer, made before
        assert np.all(scene.draw() == RED)
        mine = _current()
        other(tmp_path)
        with egl_released():  # what each editor-window test does around its window
            assert _current() == 0
        assert own_ctx.error == "GL_NO_ERROR"
        assert np.all(scene.draw() == RED)
        assert np.all(_Scene(own_ctx).draw() == RED)  # new programs can be made too
        assert own_ctx.error == "GL_NO_ERROR"
        assert _current() == mine, "the thread is not given back to the caller's context"


def test_made_current_takes_the_draws_from_a_live_context_and_gives_it_back(
    own_ctx: Any,
) -> None:
    """Another context left current (not released) does not receive our draws."""
    with made_current(own_ctx):
        scene = _Scene(own_ctx)
    with current_context_kept():
        stray = create_headless_context()
        try:
            stray_scene = _Scene(stray)  # distinct object names in the stray context
            _Scene(stray)
            stray_handle = _current()
            with made_current(own_ctx):
                assert np.all(scene.draw() == RED)
                assert own_ctx.error == "GL_NO_ERROR"
            assert _current() == stray_handle
            assert np.all(stray_scene.draw() == RED)
        finally:
            stray.release()


def test_made_current_blocks_nest_and_release_of_another_context_keeps_the_current(
    own_ctx: Any,
) -> None:
    mine = _handle(own_ctx)
    with current_context_kept():
        other = create_headless_context()
        theirs = _current()
        assert theirs not in (0, mine)
        with made_current(own_ctx):
            with made_current(own_ctx):
                assert _current() == mine
            assert _current() == mine
            other.release()  # not current here: the current one stays
            assert _current() == mine
        # ``other`` was current before the outer block but is gone: binding it fails
        # (logged) and the block leaves the thread with our context or none, never a
        # destroyed one.
        assert _current() in (0, mine)
    with made_current(own_ctx):
        assert own_ctx.error == "GL_NO_ERROR"
        assert np.all(_Scene(own_ctx).draw() == RED)


def test_release_without_a_previous_context_leaves_none_current(egl: None) -> None:
    lib = egl_library()
    display = lib.eglGetCurrentDisplay()
    if display:
        lib.eglMakeCurrent(display, None, None, None)  # restored by ``egl``
    assert _current() == 0
    ctx = create_headless_context()
    assert _current() != 0
    ctx.release()
    assert _current() == 0
