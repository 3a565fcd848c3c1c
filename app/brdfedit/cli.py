"""The ``brdfedit`` command line.

Each subcommand lives in a module of :mod:`brdfedit.commands` that exposes
``register(subparsers)``; the module sets ``func`` on its parser with
:meth:`argparse.ArgumentParser.set_defaults`. Errors caused by input print one line
on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from . import __version__, config
from .errors import BrdfEditError

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: Subcommand modules, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "brdfedit.commands.info",
    "brdfedit.commands.preset",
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


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are a single line."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the parser with every available subcommand."""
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
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            # A command whose module is not written yet is simply absent.
            if exc.name == name:
                continue
            raise
        module.register(subparsers)
    return parser


#: Options whose value may start with "-" (e.g. ``--ab -5,0``, ``--light -1,1,1``);
#: argparse would read such a value as an option, so it is joined as ``--ab=-5,0``.
_SIGNED_VALUE_OPTIONS = ("--ab", "--light")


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    argv = _join_signed_values(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    if args.datasets:
        config.set_datasets_dir(args.datasets)
    if args.cache:
        config.set_cache_dir(args.cache)
    if args.command is None:
        args = parser.parse_args(["gui", *argv]) if "gui" in _commands(parser) else args
        if args.command is None:
            parser.print_help()
            return 0
    try:
        result = args.func(args)
    except BrdfEditError as exc:
        print(f"brdfedit: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("brdfedit: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (e.g. `| head`); silence the flush at exit too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    return int(result or 0)


def _commands(parser: argparse.ArgumentParser) -> set[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    return set()


if __name__ == "__main__":
    sys.exit(main())
