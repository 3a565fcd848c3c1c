"""Shared pytest configuration: the X display of the GUI tests, the fail-loudly mode,
and plugins holding fixtures and options of test groups.

``BRDFEDIT_REQUIRE_ALL=1`` (set by ``run-tests.sh`` and so by CI) turns every skip into
a failure that names what is missing (a display, Xvfb, EGL, a compute shader, the npm
glTF validator, Mitsuba, MaterialX, the datasets…), except the skips a test marks
``skip_allowed`` (documented root-only or timing cases). Without it, skips stay skips,
for people running single tests on a machine that lacks something.
"""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import time
from collections.abc import Iterator

import pytest

from brdfedit import config

# GL context, GL error check and golden images of the rendering tests.
pytest_plugins = ["render_fixtures"]

REQUIRE_ALL_ENV = "BRDFEDIT_REQUIRE_ALL"
XVFB_SCREEN = "1600x1000x24"
XVFB_START_TIMEOUT_S = 20.0


def require_all() -> bool:
    """Whether the run is the README's test command, where nothing may be skipped."""
    return os.environ.get(REQUIRE_ALL_ENV) == "1"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "skip_allowed(reason): a skip that stays a skip under BRDFEDIT_REQUIRE_ALL=1 "
        "(a root-only or timing case, documented where it is marked)",
    )


def _missing(longrepr: object) -> str:
    reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    return (
        f"{REQUIRE_ALL_ENV}=1: this would be skipped, so something it needs is missing "
        f"here: {reason.removeprefix('Skipped: ')}"
    )


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(
    collector: pytest.Collector,
) -> Iterator[None] | pytest.CollectReport:
    """A module skipped as a whole (``importorskip`` at its top) fails in the same mode."""
    report: pytest.CollectReport = yield
    if require_all() and report.skipped:
        report.outcome = "failed"
        report.longrepr = _missing(report.longrepr)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Iterator[None] | pytest.TestReport:
    report: pytest.TestReport = yield
    if (
        require_all()
        and report.skipped
        and not hasattr(report, "wasxfail")
        and item.get_closest_marker("skip_allowed") is None
    ):
        report.outcome = "failed"
        report.longrepr = _missing(report.longrepr)
    return report


def _start_xvfb() -> tuple[subprocess.Popen[bytes], str]:
    """A private Xvfb on a display number it picks itself (``-displayfd``), so two test
    processes starting at once never race for one number."""
    binary = shutil.which("Xvfb")
    if binary is None:
        pytest.skip("GUI tests need Xvfb for a display of their own (apt-get install xvfb)")
    read_end, write_end = os.pipe()
    proc = subprocess.Popen(
        [binary, "-displayfd", str(write_end), "-screen", "0", XVFB_SCREEN, "-nolisten", "tcp"],
        pass_fds=(write_end,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_end)
    number = b""
    deadline = time.monotonic() + XVFB_START_TIMEOUT_S
    try:
        while not number.endswith(b"\n"):
            left = deadline - time.monotonic()
            ready, _, _ = select.select([read_end], [], [], max(left, 0.0))
            chunk = os.read(read_end, 16) if ready else b""
            if not chunk:
                proc.kill()
                proc.wait(timeout=10)
                pytest.skip(f"Xvfb did not start within {XVFB_START_TIMEOUT_S:.0f} s")
            number += chunk
    finally:
        os.close(read_end)
    return proc, f":{number.decode().strip()}"


@pytest.fixture(scope="session")
def x_display() -> Iterator[str]:
    """The X display the GUI tests open windows on.

    Under pytest-xdist every worker gets a private Xvfb: the tests drive windows with a
    real pointer and keyboard focus, which two windows on one screen would share. A
    single process uses the current ``DISPLAY`` when there is one, else a private Xvfb.
    The display is set in ``os.environ``, so subprocesses (``brdfedit gui``) use it too.
    """
    if os.environ.get("DISPLAY") and "PYTEST_XDIST_WORKER" not in os.environ:
        yield os.environ["DISPLAY"]
        return
    previous = os.environ.get("DISPLAY")
    proc, name = _start_xvfb()
    os.environ["DISPLAY"] = name
    try:
        yield name
    finally:
        if previous is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = previous
        proc.terminate()
        proc.wait(timeout=10)


@pytest.fixture(scope="session", autouse=True)
def _empty_collection(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """No test sees the user's own collection (its points would join every edit's
    feasible set); tests of the collection point BRDFEDIT_COLLECTION at their own."""
    mp = pytest.MonkeyPatch()
    mp.setenv("BRDFEDIT_COLLECTION", str(tmp_path_factory.mktemp("no-collection")))
    yield
    mp.undo()


@pytest.fixture
def reset_overrides() -> Iterator[None]:
    """--datasets/--cache set process-wide overrides: the test ends with none (CLI tests
    that run ``cli.main`` in process use it for every test, through ``pytestmark``)."""
    yield
    config.set_datasets_dir(None)
    config.set_cache_dir(None)
