"""Shared pytest configuration: plugins holding fixtures and options of test groups."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from brdfedit import config

# GL context, GL error check and golden images of the rendering tests.
pytest_plugins = ["render_fixtures"]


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
