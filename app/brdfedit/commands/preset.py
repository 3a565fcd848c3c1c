"""``brdfedit preset``: list the 100 MERL materials, or write one as a MERL binary.

The material's neural BRDF is evaluated at the bin reference angles of the MERL grid
(:func:`brdfedit.nbrdf.preset`) and written atomically with :func:`brdfedit.merl.write`.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .. import fileio, merl, nbrdf
from ..errors import InputError

__all__ = ["register", "run"]

_EPILOG = """examples:
  brdfedit preset --list
  brdfedit preset blue-metallic-paint2 -o blue.binary
  brdfedit preset gold-paint -o gold.binary --force"""


def register(subparsers: Any) -> None:
    """Add the ``preset`` subcommand to the CLI's subparsers."""
    parser = subparsers.add_parser(
        "preset",
        help="list the MERL materials or write one as a MERL .binary",
        description=(
            "List the 100 MERL materials, or evaluate one (its neural BRDF, at the bin "
            "reference angles) and write it as a MERL .binary file."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("name", nargs="?", metavar="NAME", help="material name (see --list)")
    parser.add_argument(
        "--list", action="store_true", help="print the material names, one per line"
    )
    parser.add_argument(
        "-o",
        "--output",
        metavar="OUT.binary",
        help="file to write (default: NAME.binary in the current folder)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit preset``; returns the exit status."""
    if args.list:
        if args.name is not None or args.output is not None:
            raise InputError("preset: --list takes no NAME or --output")
        names = nbrdf.list_materials()
        try:
            sys.stdout.write("".join(f"{name}\n" for name in names))
            sys.stdout.flush()
        except BrokenPipeError:
            # The reader (e.g. `head`) left early: not an error; silence the exit flush.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    if args.name is None:
        raise InputError("preset: give a material NAME (or --list to see them)")
    out = Path(args.output) if args.output is not None else Path(f"{args.name}.binary")
    args.output = str(out)  # the CLI's signal handling asks which output is the command's
    target = fileio.check_target(args.output or out, args.force, option="-o")
    # The work takes seconds: a folder that cannot be written is named before it.
    fileio.check_folder_writable(target, "-o", named=args.output)
    # Loading first makes an unknown name fail before any work or output.
    nbrdf.load(args.name)

    show = not args.quiet and sys.stderr.isatty()
    with tqdm(
        total=100,
        desc=f"evaluating {args.name}",
        unit="%",
        file=sys.stderr,
        disable=not show,
        leave=False,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}",
    ) as bar:

        def progress(fraction: float) -> None:
            bar.update(max(0.0, min(1.0, fraction)) * 100 - bar.n)

        table = nbrdf.preset(args.name, progress=progress)
        bar.set_description_str(f"writing {out.name}")
        merl.write(out, table, overwrite=args.force)
    print(f"{out}: {args.name}, {table.n_valid} of {merl.N_ENTRIES} entries valid")
    return 0
