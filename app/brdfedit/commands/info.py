"""``brdfedit info FILE``: dimensions, valid entries, coordinates and attributes."""

from __future__ import annotations

import argparse
from typing import Any

from ._common import (
    add_command,
    add_json,
    add_materials,
    open_materials,
    print_json,
)

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``info`` subcommand."""
    parser = add_command(
        subparsers,
        "info",
        run,
        help="describe a MERL file or preset",
        description="Print a MERL file's dimensions, valid entries, its (L, a, b) coordinates "
        "per component and its perceptual attributes. FILE may be a preset name.",
    )
    add_materials(parser, "FILE")
    add_json(parser, "print JSON")


def format_info(info: dict[str, Any]) -> str:
    """Human-readable form of :meth:`Material.info`."""
    lines = [
        f"name:           {info['name']}",
        f"dimensions:     {' x '.join(str(d) for d in info['dimensions'])}",
        f"valid entries:  {info['valid_entries']:,}",
    ]
    for key in ("L", "a", "b"):
        lines.append(f"{key:<15} " + " ".join(f"{v:9.3f}" for v in info[key]))
    if "attributes" in info:
        intervals = info.get("attribute_intervals", {})
        level = f"   {info.get('interval_level', 0.9):.0%} interval" if intervals else ""
        lines.append(f"attributes (normalised / raw){level}:")
        for key, value in info["attributes"].items():
            flag = "  (outside the MERL scale)" if not 0.0 <= value <= 1.0 else ""
            sure = ""
            if key in intervals:
                sure = f"   {intervals[key][0]:6.3f} .. {intervals[key][1]:6.3f}"
            lines.append(
                f"  {key:<10} {value:6.3f}   {info['attributes_raw'][key]:6.3f}{sure}{flag}"
            )
    if "gamut_distance" in info:
        where = (
            f"outside the MERL gamut by {info['gamut_distance']:.4f} (in x = L/100)"
            if info["outside_merl_gamut"]
            else "inside the MERL gamut"
        )
        lines.append(f"gamut:          {where}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit info``."""
    (material,) = open_materials([args.file])
    info = material.info()
    # Which points span the feasible set of an edit (DESIGN §5.1): MERL, source, collection.
    from ..gamut import feasible_set_report
    from ..hull import load_hull

    info["feasible_set"] = feasible_set_report(material.edit_hull, load_hull())
    if args.json:
        print_json(info)
    else:
        print(format_info(info))
    return 0
