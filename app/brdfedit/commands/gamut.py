"""``brdfedit gamut IN -o OUT --keep ATTR[,ATTR…]|all``: map a material into the MERL gamut."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .. import fileio
from ..errors import InputError
from ..functionals import ATTRIBUTES
from ..gamut import KEEP_TOL, OUTSIDE_TOL, parse_keep
from ._common import (
    add_command,
    add_json,
    add_materials,
    add_output,
    open_materials,
    print_json,
)

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``gamut`` subcommand."""
    parser = add_command(
        subparsers,
        "gamut",
        run,
        help="map a material into the MERL gamut, keeping chosen attributes",
        description="Move a material that lies outside the convex hull of the MERL "
        "materials to a point inside it, keeping the chosen attributes as close as "
        f"possible (within {KEEP_TOL:g} when that is possible; the report says when not), "
        "and save it as a MERL binary. IN may be a preset name (presets are inside).",
    )
    add_materials(parser, "IN")
    add_output(parser)
    parser.add_argument(
        "--keep",
        metavar="ATTR[,ATTR...]",
        action="append",
        help="attributes to keep (comma-separated, or --keep repeated: all of them kept), "
        "'all' (nearest in attribute space) or 'none' (nearest point)",
    )
    parser.add_argument(
        "--nearest", action="store_true", help="the geometrically nearest point (= --keep none)"
    )
    add_json(parser)


def _keep_text(values: list[str]) -> str:
    """Every ``--keep`` as one comma-separated list (their union, each name once).

    Raises
    ------
    InputError
        An attribute named twice, or ``all``/``none`` beside other names.
    """
    given = " ".join(f"--keep {v}" for v in values)
    items = [p.strip() for value in values for p in value.split(",")]
    if not all(items):  # "", ",," or "glossy,": nothing would be kept, silently
        raise InputError(f"{given}: expected attribute names separated by commas")
    for special in ("all", "none"):
        if special in items and len(items) > 1:
            raise InputError(f"{given}: '{special}' cannot be combined with other attributes")
    repeated = sorted({name for name in items if items.count(name) > 1})
    if repeated:
        raise InputError(f"{given}: attribute {', '.join(map(repr, repeated))} given twice")
    return ",".join(items)


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit gamut``."""
    out = Path(args.output)
    # The one overwrite rule (fileio): checked before the work, applied again on save.
    target = fileio.check_target(args.output, args.force, inputs=[args.input], option="-o")
    # The work takes seconds: a folder that cannot be written is named before it.
    fileio.check_folder_writable(target, "-o", named=args.output)
    if args.nearest and args.keep is not None:
        raise InputError("--nearest and --keep exclude each other (--nearest = --keep none)")
    if not args.nearest and args.keep is None:
        raise InputError("say what to keep: --keep ATTR[,ATTR...], --keep all, or --nearest")
    keep = None if args.nearest else _keep_text(args.keep)
    keys = parse_keep(keep, tuple(ATTRIBUTES))  # bad names fail before the space loads
    (material,) = open_materials([args.input])
    distance_before = material.gamut_distance
    result = material.bring_into_gamut(keys if keys else None)
    material.save(out, overwrite=args.force)
    report: dict[str, Any] = {
        "input": str(args.input),
        "output": str(out),
        "keep": list(keys),
        # The input's standing (as in edit --json), under both names; the saved file's
        # is gamut_distance_after.
        "outside_merl_gamut": material.outside_merl_gamut,
        "gamut_distance": distance_before,
        "input_outside_merl_gamut": material.outside_merl_gamut,
        "input_gamut_distance": distance_before,
        **result.to_dict(),
        "residual_weight": material.residual_weight,
    }
    if args.json:
        print_json(report)
        return 0
    if not result.moved:
        print(f"{material.name}: {result.message}")
    else:
        print(f"{material.name}: {distance_before:.4f} outside the MERL gamut (in x = L/100)")
        for key in result.before:
            mark = ""
            if key in result.kept:
                mark = "kept" if result.kept[key] else "NOT kept"
            print(f"  {key:<10} {result.before[key]:7.3f} -> {result.after[key]:7.3f}  {mark}")
        print(result.message)
        after = result.readback_distance
        if after is not None:
            where = "inside" if after <= OUTSIDE_TOL else f"{after:.4f} outside"
            print(f"the saved file lies {where} the MERL gamut")
    print(f"wrote {out}")
    return 0
