"""Shared pytest configuration: plugins holding fixtures and options of test groups."""

from __future__ import annotations

# GL context, GL error check and golden images of the rendering tests.
pytest_plugins = ["render_fixtures"]
