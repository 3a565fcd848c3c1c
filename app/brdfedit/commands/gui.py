"""``brdfedit gui``: the desktop editor."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any

from .. import fileio
from ..errors import InputError

__all__ = [
    "DEFAULT_FRAMES",
    "DEFAULT_TIMEOUT_S",
    "MAX_FRAMES",
    "MAX_TIMEOUT_S",
    "MIN_TIMEOUT_S",
    "TIMEOUT_STATUS",
    "register",
    "run",
]

#: Frames rendered after the material is shown, before ``--screenshot`` writes.
DEFAULT_FRAMES = 30
#: Most frames ``--frames`` takes: a few minutes of frames on a software renderer
#: (llvmpipe draws one in 100-200 ms), far more than the picture needs to settle.
MAX_FRAMES = 1000
#: Default of ``--timeout``, seconds (a first start builds the control space).
DEFAULT_TIMEOUT_S = 600.0
#: Shortest ``--timeout``, seconds: a start (the window, the control space read from
#: the cache) takes seconds, so a shorter one is a mistake, not a deadline.
MIN_TIMEOUT_S = 1.0
#: Longest ``--timeout``, seconds (one day).
MAX_TIMEOUT_S = 86400.0
#: Exit status when the material did not finish loading within ``--timeout``: not the
#: input's fault (that is 2), the machine was too slow.
TIMEOUT_STATUS = 1
_SCREENSHOT_SUFFIX = ".png"


def register(subparsers: Any) -> None:
    """Add the ``gui`` subcommand."""
    parser = subparsers.add_parser(
        "gui",
        help="open the editor window",
        description="Open the editor on a MERL file or preset (default: the last one). "
        "With --screenshot: exit status 0 once the PNG is written, 2 for bad input "
        "(options, a material that cannot be opened, an output that may not be "
        f"written), {TIMEOUT_STATUS} when the material did not finish loading "
        "within --timeout or the window was closed first; no PNG is written unless the "
        "status is 0.",
    )
    parser.add_argument("source", nargs="?", metavar="FILE|PRESET", help="material to open")
    parser.add_argument(
        "--screenshot",
        metavar="OUT.png",
        help="render, write a PNG of the whole window and exit (for docs and checks); "
        "the folder must exist, an existing file is replaced only with --force",
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        metavar="N",
        help=f"with --screenshot: frames rendered after the material is shown "
        f"(1..{MAX_FRAMES}, default {DEFAULT_FRAMES})",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help=f"with --screenshot: give up (exit status {TIMEOUT_STATUS}, no PNG) when the "
        f"material is not shown after S seconds ({MIN_TIMEOUT_S:g}..{MAX_TIMEOUT_S:g}, "
        f"default {DEFAULT_TIMEOUT_S:g})",
    )
    parser.add_argument(
        "--force", action="store_true", help="with --screenshot: overwrite an existing OUT.png"
    )
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="ignore the saved layout, preferences and autosave",
    )
    parser.set_defaults(func=run)


def _frames(args: argparse.Namespace) -> int:
    frames = getattr(args, "frames", None)
    if frames is None:
        return DEFAULT_FRAMES
    if not 1 <= frames <= MAX_FRAMES:
        raise InputError(f"--frames must be within 1..{MAX_FRAMES}, found {frames}")
    return int(frames)


def _timeout(args: argparse.Namespace) -> float:
    timeout = getattr(args, "timeout", None)
    if timeout is None:
        return DEFAULT_TIMEOUT_S
    if not math.isfinite(timeout) or not MIN_TIMEOUT_S <= timeout <= MAX_TIMEOUT_S:
        raise InputError(
            f"--timeout must be a number of seconds within {MIN_TIMEOUT_S:g}..{MAX_TIMEOUT_S:g}, "
            f"found {timeout:g}"
        )
    return float(timeout)


def _material_file(source: str | None, fresh: bool) -> str | None:
    """The file the window will open (None for a preset): ``source``, or without one
    the most recent file or preset (:func:`brdfedit.gui.actions.recent_source`, as the
    window picks it)."""
    if source is not None:
        return source if os.path.exists(source) else None
    if fresh:
        return None  # the default preset
    from ..gui.actions import recent_source
    from ..gui.settings import Settings

    item = recent_source(Settings.load().recent)
    return item if item is not None and os.path.isfile(item) else None


def _screenshot_target(screenshot: str, force: bool, material: str | None) -> tuple[Path, str]:
    """The checked ``--screenshot`` file (absolute) and the input it must not replace.

    Checked before the window opens, with the overwrite rule every command follows
    (:func:`brdfedit.fileio.check_target`); the PNG itself is written at the end
    through :func:`brdfedit.fileio.write_file`, which checks again.
    """
    if not screenshot.lower().endswith(_SCREENSHOT_SUFFIX):
        raise InputError(f"--screenshot {screenshot}: must name a .png file")
    inputs = [material] if material is not None else []
    target = fileio.check_target(screenshot, force, inputs=inputs, option="--screenshot")
    # Absolute: the window may change the working folder before the PNG is written.
    absolute_input = os.path.abspath(inputs[0]) if inputs else ""
    return Path(os.path.abspath(target)), absolute_input


def run(args: argparse.Namespace) -> int:
    """Open the window; returns the exit status."""
    source = getattr(args, "source", None)
    screenshot = getattr(args, "screenshot", None)
    force = bool(getattr(args, "force", False))
    if screenshot is None:
        # These only steer --screenshot: accepting them silently would hide a mistake.
        given = [
            option
            for option, value in (
                ("--frames", getattr(args, "frames", None)),
                ("--timeout", getattr(args, "timeout", None)),
                ("--force", force or None),
            )
            if value is not None
        ]
        if given:
            raise InputError(f"{', '.join(given)}: only used with --screenshot OUT.png")
    frames = _frames(args)
    timeout_s = _timeout(args)
    if source is not None and not os.path.exists(source):
        from ..gui import backend

        if source not in backend.presets():
            raise InputError(f"{source}: no such file or preset")
    target: Path | None = None
    material_input = ""
    if screenshot is not None:
        material = _material_file(source, bool(getattr(args, "fresh", False)))
        target, material_input = _screenshot_target(str(screenshot), force, material)
    if (
        not os.environ.get("DISPLAY")
        and not os.environ.get("WAYLAND_DISPLAY")
        and os.name == "posix"
        and sys.platform.startswith("linux")
    ):
        raise InputError("no display (set DISPLAY, or run under xvfb-run)")
    from ..gui.app import ScreenshotTimeoutError
    from ..gui.app import run as run_app

    try:
        return run_app(
            source,
            screenshot=target,
            frames=frames,
            timeout_s=timeout_s,
            remember=not getattr(args, "fresh", False),
            force=force,
            inputs=(material_input,) if material_input else (),
        )
    except ScreenshotTimeoutError as exc:
        # Not an input error (status 2): the material was fine, the machine too slow.
        print(f"brdfedit: error: {exc}", file=sys.stderr)
        return TIMEOUT_STATUS
