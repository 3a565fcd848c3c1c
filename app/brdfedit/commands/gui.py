"""``brdfedit gui``: the desktop editor."""

from __future__ import annotations

import argparse
import os
from typing import Any

from ..errors import InputError

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``gui`` subcommand."""
    parser = subparsers.add_parser(
        "gui",
        help="open the editor window",
        description="Open the editor on a MERL file or preset (default: the last one).",
    )
    parser.add_argument("source", nargs="?", metavar="FILE|PRESET", help="material to open")
    parser.add_argument(
        "--screenshot",
        metavar="OUT.png",
        help="render, write a PNG of the whole window and exit (for docs and checks)",
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=30,
        metavar="N",
        help="with --screenshot: frames rendered after the material is shown (default 30)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=600.0,
        metavar="S",
        help="with --screenshot: give up waiting for the material after S seconds",
    )
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="ignore the saved layout, preferences and autosave",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Open the window; returns the exit status."""
    source = getattr(args, "source", None)
    if source is not None and not os.path.exists(source):
        from ..gui import backend

        if source not in backend.presets():
            raise InputError(f"{source}: no such file or preset")
    frames = int(getattr(args, "frames", 30))
    if frames < 1:
        raise InputError(f"--frames must be at least 1, found {frames}")
    screenshot = getattr(args, "screenshot", None)
    if screenshot is not None and not str(screenshot).lower().endswith(".png"):
        raise InputError(f"--screenshot must name a .png file, found {screenshot}")
    if (
        not os.environ.get("DISPLAY")
        and not os.environ.get("WAYLAND_DISPLAY")
        and os.name == "posix"
    ):
        import sys

        if sys.platform.startswith("linux"):
            raise InputError("no display (set DISPLAY, or run under xvfb-run)")
    from ..gui.app import run as run_app

    return run_app(
        source,
        screenshot=screenshot,
        frames=frames,
        timeout_s=float(getattr(args, "timeout", 600.0)),
        remember=not getattr(args, "fresh", False),
    )
