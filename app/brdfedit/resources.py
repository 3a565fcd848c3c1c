"""The package's own files: GLSL shaders and assets (teapot patches, icon).

They live at the top of the repository (``shaders/``, ``assets/``) and are mapped into
the installed package as ``brdfedit.shaders`` and ``brdfedit.assets`` by the build
backend (``pyproject.toml``), so :mod:`importlib.resources` finds them in a wheel, an
editable install and a PyInstaller bundle alike. Run straight from a source tree with
no install (``PYTHONPATH=app``), those packages are not importable; the files are then
read from the checkout's top-level folders.
"""

from __future__ import annotations

import importlib
import logging
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from .errors import BrdfEditError

__all__ = ["ASSETS_PACKAGE", "SHADERS_PACKAGE", "asset", "read_asset_text", "shader"]

SHADERS_PACKAGE = "brdfedit.shaders"
ASSETS_PACKAGE = "brdfedit.assets"
_CHECKOUT_FOLDERS = {SHADERS_PACKAGE: "shaders", ASSETS_PACKAGE: "assets"}
_log = logging.getLogger(__name__)
_roots: dict[str, Traversable] = {}


def _root(package: str) -> Traversable:
    root = _roots.get(package)
    if root is not None:
        return root
    try:
        importlib.import_module(package)
        root = resources.files(package)
    except ModuleNotFoundError:
        # A source tree run without installing: app/brdfedit → ../../<folder>.
        folder = Path(__file__).resolve().parents[2] / _CHECKOUT_FOLDERS[package]
        if not folder.is_dir():
            raise BrdfEditError(
                f"{package}: package data not found (reinstall brdfedit, or run from a checkout)"
            ) from None
        _log.info("%s not installed; reading %s from the source tree", package, folder)
        root = folder
    _roots[package] = root
    return root


def shader(name: str) -> Traversable:
    """The shader file ``name`` (e.g. ``"shade.frag"``); read it with ``read_text()``."""
    return _root(SHADERS_PACKAGE) / name


def asset(name: str) -> Traversable:
    """The asset file ``name`` (e.g. ``"icon.png"``); read it with ``read_bytes()``."""
    return _root(ASSETS_PACKAGE) / name


def read_asset_text(name: str) -> str:
    """The UTF-8 text of the asset ``name``."""
    return asset(name).read_text(encoding="utf-8")
