"""``brdfedit export IN --to mitsuba|gltf|mtlx -o OUT``: a material for other renderers.

The export is made from the analytic fit of IN (``brdfedit fit``); see
:mod:`brdfedit.export` for how each format represents it.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import export, export_files, fileio
from .. import fit as fit_module
from ..errors import InputError
from ..material import open_source
from ._common import add_command, add_json, add_materials, add_output, print_json

__all__ = ["SUFFIXES", "register", "run"]

#: Accepted output suffixes per format.
SUFFIXES: dict[str, tuple[str, ...]] = {
    "mitsuba": (".xml",),
    "gltf": (".glb", ".gltf"),
    "mtlx": (".mtlx",),
}


def register(subparsers: Any) -> None:
    """Add the ``export`` subcommand."""
    parser = add_command(
        subparsers,
        "export",
        run,
        help="export a material (its analytic fit) to Mitsuba 3, glTF 2.0 or MaterialX",
        description="Fit IN (a MERL file or a preset name) to Lambert + a microfacet lobe "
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


def _check_output(path: Path, fmt: str, force: bool) -> None:
    suffixes = SUFFIXES[fmt]
    if path.suffix.lower() not in suffixes:
        raise InputError(f"{path}: --to {fmt} writes {' or '.join(suffixes)} files")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{path}: folder {folder} does not exist")
    fileio.check_target(path, force, option="-o")


def _content(fmt: str, result: fit_module.FitResult, path: Path) -> bytes:
    if fmt == "mitsuba":
        return export.mitsuba_scene_xml(result).encode("utf-8")
    if fmt == "gltf":
        return export.gltf_bytes(result, binary=path.suffix.lower() == ".glb")
    return export.mtlx_document(result).encode("utf-8")


def _writer(data: bytes) -> Callable[[Path], None]:
    def write(tmp: Path) -> None:
        tmp.write_bytes(data)
        # The temporary file is private (mkstemp); give it the mode a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o666 & ~umask)

    return write


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit export``."""
    out = Path(args.output)
    _check_output(out, args.to, args.force)
    if args.table and args.to != "mitsuba":
        raise InputError(f"--table: only Mitsuba scenes can render the table (not --to {args.to})")
    table, name = open_source(args.input)
    if args.table:
        written = export_files.write_export(
            table,
            out,
            "mitsuba",
            args.model,
            with_table=True,
            overwrite=args.force,
            source=name,
            table_file=args.input if Path(args.input).is_file() else None,
        )
        result = written.fit
    else:
        result = fit_module.fit(table, args.model, source=name)
        # Everything is made in memory first: a failure leaves no partial file.
        data = _content(args.to, result, out)
        fileio.write_files([(out, _writer(data))], overwrite=args.force, inputs=[args.input])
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
            f"{name}: {result.model} fit (relative error {result.relative_error:.4f}) "
            f"written as {args.to} to {out}"
        )
    return 0
