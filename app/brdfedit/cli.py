"""The ``brdfedit`` command line.

Each subcommand lives in a module of :mod:`brdfedit.commands` that exposes
``register(subparsers)``; the module sets ``func`` on its parser with
:meth:`argparse.ArgumentParser.set_defaults`. Errors caused by input print one line
on stderr and exit with status 2.
"""

from __future__ import annotations

# Only light modules at import time: the console script imports this module before
# main() can catch Ctrl-C, so everything heavy is imported inside main().
import os
import sys

from . import __version__
from .errors import BrdfEditError

TYPE_CHECKING = False  # not `typing.TYPE_CHECKING`: importing typing costs startup time
if TYPE_CHECKING:
    import argparse
    from collections.abc import Sequence
    from types import FrameType
    from typing import Any

__all__ = ["COMMAND_MODULES", "Terminated", "build_parser", "main"]

#: Subcommand modules, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "brdfedit.commands.info",
    "brdfedit.commands.preset",
    "brdfedit.commands.convert",
    "brdfedit.commands.collection",
    "brdfedit.commands.batch",
    "brdfedit.commands.space",
    "brdfedit.commands.functionals",
    "brdfedit.commands.edit",
    "brdfedit.commands.gamut",
    "brdfedit.commands.fit",
    "brdfedit.commands.export",
    "brdfedit.commands.render",
    "brdfedit.commands.compare",
    "brdfedit.commands.similar",
    "brdfedit.commands.sweep",
    "brdfedit.commands.interpolate",
    "brdfedit.commands.analysis",
    "brdfedit.commands.gui",
    "brdfedit.commands.datasets",
)


def _parser_class() -> type[argparse.ArgumentParser]:
    import argparse
    from typing import NoReturn

    class _Parser(argparse.ArgumentParser):
        """An argument parser whose errors are a single line."""

        def error(self, message: str) -> NoReturn:
            self.exit(2, f"{self.prog}: error: {message}\n")

    return _Parser


def build_parser() -> argparse.ArgumentParser:
    """Build the parser with every available subcommand."""
    import importlib

    _Parser = _parser_class()
    parser = _Parser(prog="brdfedit", description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--version", action="version", version=f"brdfedit {__version__}")
    parser.add_argument(
        "--datasets",
        metavar="DIR",
        help="datasets folder (default: $BRDFEDIT_DATASETS, the user data folder, "
        "or ../shared/datasets beside a checkout)",
    )
    parser.add_argument("--cache", metavar="DIR", help="cache folder (default: user cache)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log what the program decides on stderr"
    )
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


#: Options whose value may start with "-" (e.g. ``--ab -5,0``, ``--light -1,1,1``);
#: argparse would read such a value as an option, so it is joined as ``--ab=-5,0``.
_SIGNED_VALUE_OPTIONS = ("--ab", "--light", "--size")


def _join_signed_values(argv: Sequence[str]) -> list[str]:
    out: list[str] = []
    items = list(argv)
    i = 0
    while i < len(items):
        item = items[i]
        if item in _SIGNED_VALUE_OPTIONS and i + 1 < len(items) and items[i + 1][:1] == "-":
            value = items[i + 1]
            if len(value) > 1 and (value[1].isdigit() or value[1] == "."):
                out.append(f"{item}={value}")
                i += 2
                continue
        out.append(item)
        i += 1
    return out


#: Exit status after SIGTERM (128 + 15, as a shell reports a process killed by it).
_SIGTERM_STATUS = 143


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so that cleanup (temporary files) runs."""


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise Terminated(signum)


def _install_handlers() -> list[tuple[int, Any]]:
    """SIGINT raises KeyboardInterrupt, SIGTERM raises :class:`Terminated`."""
    import signal

    installed: list[tuple[int, Any]] = []
    for signum, handler in (
        (signal.SIGINT, signal.default_int_handler),
        (signal.SIGTERM, _on_sigterm),
    ):
        try:
            installed.append((signum, signal.signal(signum, handler)))
        except ValueError:
            break  # not the main thread (e.g. main() called from a worker): leave them
    return installed


def _restore_handlers(previous: list[tuple[int, Any]]) -> None:
    import signal

    for signum, handler in previous:
        signal.signal(signum, handler)


def _silence_stdout() -> None:
    """Point stdout at the null device, so the flush at exit cannot fail again."""
    import contextlib
    import io

    with contextlib.suppress(OSError, ValueError, io.UnsupportedOperation):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _tolerant_output() -> None:
    # A file name the terminal's encoding cannot show is escaped, not a traceback.
    import contextlib
    import io

    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            with contextlib.suppress(ValueError, io.UnsupportedOperation):
                reconfigure(errors="backslashreplace")


def _say(message: str) -> None:
    try:
        print(f"brdfedit: {message}", file=sys.stderr)
    except (OSError, ValueError):
        pass  # stderr itself is gone: nothing left to tell


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Input errors print one line and give 2; Ctrl-C gives 130 and SIGTERM 143, after
    any temporary file was removed; a failing standard output (full disk, closed
    pipe) is reported in one line.
    """
    previous: list[tuple[int, Any]] = []
    try:
        previous = _install_handlers()
        _tolerant_output()
        status = _run(argv)
        sys.stdout.flush()
        return status
    except KeyboardInterrupt:
        _say("interrupted")
        return 130
    except Terminated:
        _say("terminated")
        return _SIGTERM_STATUS
    except BrokenPipeError:
        # The reader went away (e.g. `| head`); silence the flush at exit too.
        _silence_stdout()
        return 0
    except BrdfEditError as exc:
        _say(f"error: {exc}")
        return 2
    except OSError as exc:
        # Whatever the OS refused that no command anticipated: one line, not a traceback.
        name = f"{exc.filename}: " if exc.filename else ""
        stdout_failed = exc.filename is None
        if stdout_failed:
            _silence_stdout()
        _say(f"error: {name}{exc.strerror or exc}")
        return 2
    finally:
        _restore_handlers(previous)


def _run(argv: Sequence[str] | None) -> int:
    import logging

    from . import config

    parser = build_parser()
    argv = _join_signed_values(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="brdfedit: %(name)s: %(message)s")
    if args.datasets:
        config.set_datasets_dir(args.datasets)
    if args.cache:
        config.set_cache_dir(args.cache)
        # Checked now, not when first needed: in a process that already holds the space
        # (tests, scripts calling main twice) a bad cache folder would go unnoticed.
        config.cache_dir()
    if args.command is None:
        args = parser.parse_args(["gui", *argv]) if "gui" in _commands(parser) else args
        if args.command is None:
            parser.print_help()
            return 0
    return int(args.func(args) or 0)


def _commands(parser: argparse.ArgumentParser) -> set[str]:
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    return set()


if __name__ == "__main__":
    sys.exit(main())
