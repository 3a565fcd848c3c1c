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
    from pathlib import Path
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

        def _print_message(self, message: str, file: Any = None) -> None:
            # argparse swallows a failed write: --help or --version into a full disk
            # would exit 0 having written nothing. The OSError reaches main() instead.
            if message:
                stream = file if file is not None else sys.stderr
                stream.write(message)
                stream.flush()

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
#: Exit status after Ctrl-C (128 + 2).
_SIGINT_STATUS = 130


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so that cleanup (temporary files) runs."""


#: The first SIGINT/SIGTERM received during the current :func:`main` (None: none yet).
#: Whatever exception follows it is its consequence: a signal landing inside a C
#: extension's import (OpenEXR in a writer) comes out as an ImportError chained to it.
_received: int | None = None


def _on_signal(signum: int, frame: FrameType | None) -> None:
    global _received
    if _received is None:
        _received = signum
    fileio = sys.modules.get(f"{__package__}.fileio")
    # Renames into place finish first: then the outputs are all there or none is.
    if fileio is not None and fileio.defer_while_held(lambda: _raise_for(signum)):
        return
    _raise_for(signum)


def _raise_for(signum: int) -> None:
    import signal

    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


def _install_handlers() -> list[tuple[int, Any]]:
    """SIGINT raises KeyboardInterrupt, SIGTERM raises :class:`Terminated`."""
    import signal

    installed: list[tuple[int, Any]] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        try:
            installed.append((signum, signal.signal(signum, _on_signal)))
        except ValueError:
            break  # not the main thread (e.g. main() called from a worker): leave them
    return installed


def _restore_handlers(previous: list[tuple[int, Any]]) -> None:
    import signal

    for signum, handler in previous:
        signal.signal(signum, handler)


def _ignore_signals(installed: list[tuple[int, Any]]) -> None:
    """Ignore SIGINT/SIGTERM from now on (only where :func:`_install_handlers` could
    install handlers): the outcome is decided, a late signal must not change it."""
    import signal

    for signum, _ in installed:
        signal.signal(signum, signal.SIG_IGN)


def _named_outputs(args: argparse.Namespace | None) -> tuple[list[str], list[str]]:
    """The files and folders the command's options name as its outputs."""
    if args is None:
        return [], []
    files = [getattr(args, name, None) for name in ("output", "linear_out", "screenshot")]
    folders = [getattr(args, name, None) for name in ("save_dir", "plots")]
    return (
        [f for f in files if isinstance(f, str) and f],
        [f for f in folders if isinstance(f, str) and f],
    )


def _outputs_in_place(args: argparse.Namespace | None, placed: Sequence[Path]) -> bool:
    """Whether every output the command names is among the files this run put in
    place (``placed``, from :func:`brdfedit.fileio.placed_files`); a folder output
    counts when a file was placed in it."""
    files, folders = _named_outputs(args)
    if not files and not folders:
        return False  # a command with no output of its own (info, similar...) was cut short

    def key(path: str | Path) -> tuple[int, int]:
        st = os.stat(path)
        return st.st_dev, st.st_ino

    try:
        done = {key(p) for p in placed}
        parents = {key(p.parent) for p in placed}
        return all(key(f) in done for f in files) and all(key(d) in parents for d in folders)
    except (OSError, ValueError):
        return False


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
    pipe) is reported in one line. A signal that arrives once every output the
    command names is in place changes nothing: the command succeeded (status 0).
    Run as the program (``argv`` None), the signals are ignored once the outcome is
    decided, so that the exit status is the one reported; called with ``argv``, the
    caller's handlers are put back.
    """
    global _received
    _received = None
    installed: list[tuple[int, Any]] = []
    state: dict[str, Any] = {}
    first_placed = 0
    try:
        installed = _install_handlers()
        from . import fileio

        first_placed = len(fileio.placed_files())
        _tolerant_output()
        status = _run(argv, state)
        sys.stdout.flush()
        return status
    except SystemExit:
        raise  # argparse: --help, --version, usage errors
    except BaseException as exc:
        _ignore_signals(installed)
        return _failure(exc, state.get("args"), _placed_since(first_placed))
    finally:
        if argv is None:
            _ignore_signals(installed)
        else:
            _restore_handlers(installed)


def _failure(exc: BaseException, args: argparse.Namespace | None, placed: Sequence[Path]) -> int:
    """Report ``exc`` (what ended the command) in one line; return the exit status."""
    import logging

    signalled = _received is not None or isinstance(exc, KeyboardInterrupt | Terminated)
    if signalled:
        if _outputs_in_place(args, placed):
            logging.getLogger(__name__).info(
                "a signal arrived once the outputs were in place: the command succeeded"
            )
            return 0
        if isinstance(exc, Terminated) or (_received is not None and _received != _sigint()):
            _say("terminated")
            return _SIGTERM_STATUS
        _say("interrupted")
        return _SIGINT_STATUS
    if isinstance(exc, BrokenPipeError):
        # The reader went away (e.g. `| head`); silence the flush at exit too.
        _silence_stdout()
        return 0
    if isinstance(exc, BrdfEditError):
        _say(f"error: {exc}")
        return 2
    if isinstance(exc, OSError):
        # Whatever the OS refused that no command anticipated: one line, not a traceback.
        name = f"{exc.filename}: " if exc.filename else "standard output: "
        if exc.filename is None:  # standard output failed
            _silence_stdout()
        _say(f"error: {name}{exc.strerror or exc}")
        return 2
    raise exc


def _placed_since(first: int) -> list[Path]:
    from . import fileio

    return fileio.placed_files()[first:]


def _sigint() -> int:
    import signal

    return int(signal.SIGINT)


def _run(argv: Sequence[str] | None, state: dict[str, Any]) -> int:
    import logging

    from . import config

    parser = build_parser()
    argv = _join_signed_values(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    state["args"] = args
    _refuse_empty_values(parser, args)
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
        state["args"] = args
        if args.command is None:
            parser.print_help()
            return 0
    return int(args.func(args) or 0)


def _refuse_empty_values(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse an empty value ("") of any option or argument of the chosen command.

    No option means anything by an empty value; several read it as "not given" (``edit
    --ab ""`` made no shift, ``similar --by ""`` compared on every attribute) and file
    arguments as the current folder (``info ""`` spoke of ".").
    """
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = getattr(args, action.dest, None) if action.dest else None
            if isinstance(chosen, str) and chosen in action.choices:
                _refuse_empty_values(action.choices[chosen], args)
            continue
        value = getattr(args, action.dest, None)
        values = value if isinstance(value, list) else [value]
        if any(isinstance(item, str) and item == "" for item in values):
            name = "/".join(action.option_strings) or str(action.metavar or action.dest)
            raise BrdfEditError(f"{name}: empty value")


def _commands(parser: argparse.ArgumentParser) -> set[str]:
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    return set()


if __name__ == "__main__":
    sys.exit(main())
