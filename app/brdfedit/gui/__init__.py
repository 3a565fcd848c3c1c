"""The desktop editor (imgui-bundle): see :mod:`brdfedit.gui.app`.

Importing this package does not import imgui; :func:`run` does.
"""

from __future__ import annotations

from typing import Any

__all__ = ["run"]


def run(*args: Any, **kwargs: Any) -> int:
    """Open the editor window (see :func:`brdfedit.gui.app.run`)."""
    from .app import run as run_app

    return run_app(*args, **kwargs)
