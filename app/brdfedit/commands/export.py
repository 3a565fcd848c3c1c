"""``brdfedit export IN --to mitsuba|gltf|mtlx -o OUT``: a material for other renderers.

The export is a fit of IN to the format's own BRDF (:mod:`brdfedit.consumer_fit`: glTF's
metallic-roughness, MaterialX's standard_surface, Mitsuba's roughconductor or
roughplastic, whichever fits better); :mod:`brdfedit.export` writes it.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .. import export, export_files
from .. import fit as fit_module
from ..errors import InputError
from ..material import open_source
from ._common import (
    add_command,
    add_json,
    add_materials,
    add_output,
    print_json,
)

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``export`` subcommand."""
    parser = add_command(
        subparsers,
        "export",
        run,
        help="export a material (a fit of the format's own model) to Mitsuba 3, glTF 2.0 or "
        "MaterialX",
        description="Fit IN (a MERL file or a preset name) to the target format's own BRDF "
        "and write it as a Mitsuba 3 scene (.xml: the material on a sphere under a "
        "directional light), a glTF 2.0 sphere (.glb or .gltf) with a pbrMetallicRoughness "
        "material, or a MaterialX standard_surface (.mtlx).",
    )
    add_materials(parser, "IN")
    parser.add_argument("--to", choices=export.FORMATS, required=True, help="target format")
    add_output(parser, "output file")
    parser.add_argument(
        "--model", choices=fit_module.MODELS, default="ggx", help="analytic model (ggx)"
    )
    parser.add_argument(
        "--table",
        action="store_true",
        help="Mitsuba only: render the MERL table itself through the merl plugin "
        "(import brdfedit.mitsuba before loading); the table is written beside OUT as "
        "OUT's name with .binary, the fit only steers the plugin's sampling",
    )
    add_json(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit export``."""
    if args.table and args.to != "mitsuba":  # named by the option, before the path checks
        raise InputError(f"--table: only Mitsuba scenes can render the table (not --to {args.to})")
    out = export_files.check_output(
        args.output, args.to, args.force, with_table=args.table, inputs=[args.input]
    )
    table, name = open_source(args.input)
    written = export_files.write_export(
        table,
        out,
        args.to,
        args.model,
        with_table=args.table,
        overwrite=args.force,
        source=name,
        table_file=args.input if args.table and Path(args.input).is_file() else None,
        inputs=[args.input],
    )
    result = written.fit
    report: dict[str, Any] = {
        "input": str(args.input),
        "output": str(out),
        "format": args.to,
        "fit": result.to_dict(),
    }
    if args.table:
        report["table"] = str(export_files.table_path_for(out))
    if args.to == "gltf":
        report["gltf_material"] = export.gltf_material(result)
    if args.json:
        print_json(report)
    else:
        print(
            f"{name}: {result.plugin} fit (relative error {result.relative_error:.4f}) "
            f"written as {args.to} to {out}"
        )
        if result.at_bound:
            print(f"  at a bound: {result.bound_note()}")
    return 0
