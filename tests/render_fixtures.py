"""Pytest plugin of the rendering tests: the GL context, a GL error check, golden images.

Registered from ``tests/conftest.py`` (``pytest_plugins``). Options:

``--regen-golden``
    Rewrite the golden images under ``tests/golden/`` from the current renderer
    (only on Mesa llvmpipe, where they are compared) instead of comparing. Each
    rewritten image's test fails, so the run exits non-zero.

Without a usable OpenGL 3.3 context the GL tests are skipped, unless the environment
variable ``BRDFEDIT_REQUIRE_GL=1`` asks for them to fail instead (``BRDFEDIT_REQUIRE_ALL=1``,
in ``conftest.py``, turns every skip into a failure).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

__all__ = [
    "ARTIFACTS",
    "GOLDEN",
    "compare_golden",
    "gl",
    "gl_ctx",
    "gl_session_ctx",
    "isolated_gl",
    "isolated_gl_ctx",
    "regen_golden",
]

TESTS = Path(__file__).resolve().parent
GOLDEN = TESTS / "golden"
ARTIFACTS = TESTS / "_artifacts"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--regen-golden",
        action="store_true",
        default=False,
        help="rewrite tests/golden/*.png from the current renderer (llvmpipe only); "
        "each rewritten image's test fails",
    )


def _create_or_skip() -> Any:
    """A headless context, or the test skipped (failed with ``BRDFEDIT_REQUIRE_GL=1``)."""
    from brdfedit.render.context import GLUnavailableError, create_headless_context

    try:
        return create_headless_context()
    except GLUnavailableError as exc:
        if os.environ.get("BRDFEDIT_REQUIRE_GL") == "1":
            raise
        pytest.skip(f"no OpenGL context: {exc}")


@pytest.fixture(scope="session")
def gl_session_ctx() -> Iterator[Any]:
    """One headless moderngl context for the session, not left current by itself.

    moderngl draws in whatever context is current on the thread, and the code an
    earlier test ran may have made another one current (a still render, an in-process
    ``brdfedit render``, an editor window): :func:`gl_ctx` and :func:`gl` make this one
    current where it is used.
    """
    from brdfedit.render.context import current_context_kept

    with current_context_kept():
        ctx = _create_or_skip()
    yield ctx
    ctx.release()


@pytest.fixture(scope="module")
def gl_ctx(gl_session_ctx: Any) -> Iterator[Any]:
    """The session's context, current on this thread for the test module (its
    module-scoped fixtures, e.g. a renderer, are made in it); the previous one after."""
    from brdfedit.render.context import made_current

    with made_current(gl_session_ctx):
        yield gl_session_ctx


@pytest.fixture(scope="module")
def isolated_gl_ctx() -> Iterator[Any]:
    """A headless context of the test module's own (for tests that leave compute-shader
    state behind); the thread's previous context is current again after the module."""
    from brdfedit.render.context import current_context_kept

    with current_context_kept():
        ctx = _create_or_skip()
    try:
        yield ctx
    finally:
        ctx.release()


def _checked(ctx: Any) -> Iterator[Any]:
    """``ctx`` current for one test and checked for pending GL errors before and after."""
    from brdfedit.render.context import made_current

    with made_current(ctx):
        before = ctx.error
        assert before == "GL_NO_ERROR", f"GL error left by an earlier test: {before}"
        yield ctx
        after = ctx.error
        assert after == "GL_NO_ERROR", f"GL error raised during the test: {after}"


@pytest.fixture()
def isolated_gl(isolated_gl_ctx: Any) -> Iterator[Any]:
    """:func:`isolated_gl_ctx`, current and checked for GL errors like :func:`gl`."""
    yield from _checked(isolated_gl_ctx)


@pytest.fixture()
def gl(gl_ctx: Any) -> Iterator[Any]:
    """The session's GL context, current for the test (whatever earlier tests left
    current) and checked for pending GL errors before and after it."""
    yield from _checked(gl_ctx)


@pytest.fixture()
def regen_golden(request: pytest.FixtureRequest) -> bool:
    """Whether ``--regen-golden`` was given."""
    return bool(request.config.getoption("--regen-golden"))


def compare_golden(
    ctx: Any,
    name: str,
    image: npt.NDArray[np.uint8],
    regen: bool,
    *,
    mean_tol: float = 1.5,
    outlier_level: int = 24,
    outlier_fraction: float = 0.01,
) -> None:
    """Compare an RGBA uint8 image with ``tests/golden/<name>.png``.

    Only on llvmpipe (other rasterisers differ in the last bits and in sampling);
    elsewhere the test is skipped. With ``regen`` the golden file is rewritten and the
    test fails (nothing was compared). On a
    mismatch the image, the golden one and an amplified difference are written to
    ``tests/_artifacts/``.

    The tolerance: mean absolute difference ≤ ``mean_tol`` levels (of 255) and at
    most ``outlier_fraction`` of the pixels off by more than ``outlier_level``.
    """
    from PIL import Image

    from brdfedit.render.context import is_software_renderer

    if not is_software_renderer(ctx):
        pytest.skip("golden images are compared on Mesa llvmpipe only")
    path = GOLDEN / f"{name}.png"
    if regen:
        GOLDEN.mkdir(exist_ok=True)
        Image.fromarray(image).save(path)
        # Not a pass: nothing was compared. A failure, so that a run that rewrote images
        # never ends green; the next run without the option compares them.
        pytest.fail(
            f"golden image {path.name} rewritten (--regen-golden), not compared: "
            "review it, then run again without --regen-golden"
        )
    if not path.exists():
        pytest.fail(f"golden image {path} missing (run pytest with --regen-golden)")
    with Image.open(path) as im:
        golden = np.asarray(im.convert("RGBA"))
    assert golden.shape == image.shape, f"{name}: size {image.shape} vs golden {golden.shape}"
    diff = np.abs(image.astype(np.int16) - golden.astype(np.int16))
    mean = float(diff.mean())
    outliers = float(np.mean(diff.max(axis=-1) > outlier_level))
    if mean > mean_tol or outliers > outlier_fraction:
        ARTIFACTS.mkdir(exist_ok=True)
        Image.fromarray(image).save(ARTIFACTS / f"{name}.png")
        Image.fromarray(golden).save(ARTIFACTS / f"{name}.golden.png")
        amplified = np.clip(diff[..., :3].astype(np.int32) * 8, 0, 255).astype(np.uint8)
        Image.fromarray(amplified).save(ARTIFACTS / f"{name}.diff.png")
        pytest.fail(
            f"{name}: differs from the golden image (mean {mean:.2f} levels, "
            f"{outliers:.2%} pixels off by > {outlier_level}); see {ARTIFACTS}"
        )
