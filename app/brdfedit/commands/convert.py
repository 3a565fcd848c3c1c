"""``brdfedit convert``: write a neural BRDF (``.h5`` + ``.json``) as a MERL binary.

The pair is decoded to the MERL grid by :func:`brdfedit.nbrdf.decode`, the decoder of
the presets (its network evaluated at the bin reference angles, clamped at 0), and
written atomically with :func:`brdfedit.merl.write`. Any other material argument (a MERL
file, a preset name) is accepted too and written as MERL, so a 360-bin file comes out
folded to 180.
"""

from __future__ import annotations

import argparse
from typing import Any

from ._common import add_command, add_output

__all__ = ["register", "run"]

_EPILOG = """examples:
  brdfedit convert alum-bronze.h5 -o alum-bronze.binary
  brdfedit convert rgl/acrylic-felt-orange.h5 -o felt.binary --force"""


def register(subparsers: Any) -> None:
    """Add the ``convert`` subcommand to the CLI's subparsers."""
    parser = add_command(
        subparsers,
        "convert",
        run,
        help="write a neural BRDF (.h5 with its .json) as a MERL .binary",
        description=(
            "Decode a neural BRDF (a Keras .h5 of weights with its .json architecture "
            "beside it, as asztr/Neural-BRDF publishes the MERL, RGL-EPFL and Nielsen 2015 "
            "materials) to the MERL grid, as the presets are decoded, and write it as a "
            "MERL .binary file."
        ),
    )
    parser.epilog = _EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument(
        "input", metavar="IN", help="neural-BRDF .h5 (with its .json), MERL .binary or preset"
    )
    add_output(parser, help="MERL .binary to write", metavar="OUT.binary")


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit convert``; returns the exit status."""
    from .. import fileio, merl
    from ..material import open_source

    # The target is checked before the decode (a second or so), the input before any write.
    fileio.check_target(args.output, args.force, inputs=[args.input], option="-o")
    table, name = open_source(args.input)
    written = merl.write(args.output, table, overwrite=args.force, inputs=[args.input])
    print(f"{written}: {name}, {table.n_valid} of {merl.N_ENTRIES} entries valid")
    return 0
