"""``brdfedit compare A B``: per-attribute distances and global BRDF metrics (paper Fig. 13)."""

from __future__ import annotations

import argparse
from typing import Any

from ._common import add_command, add_json, add_materials, print_json

__all__ = ["format_comparison", "register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``compare`` subcommand."""
    parser = add_command(
        subparsers,
        "compare",
        run,
        help="compare two materials attribute by attribute and with global metrics",
        description="Print the 14 per-attribute distances |Δŷ| and the attribute-space "
        "distance of two materials (files or presets), with the global metrics for contrast: "
        "RMSE, cosine-weighted RMSE and the cube-root metric (Fores et al. 2012) over the "
        "entries both measured, per channel then averaged, and ΔE2000 of the albedo colours.",
    )
    add_materials(parser, "A", "B")
    add_json(parser, "print JSON")


#: Narrowest value column of the text table (characters); a longer name widens it.
_VALUE_WIDTH = 10


def format_comparison(data: dict[str, Any]) -> str:
    """Human-readable form of :meth:`brdfedit.compare.Comparison.to_dict`.

    The two value columns are as wide as the longer material name (at least
    :data:`_VALUE_WIDTH`), so both names are shown whole.
    """
    width = max(_VALUE_WIDTH, len(data["a"]), len(data["b"]))
    lines = [f"{'attribute':<10} {data['a']:>{width}} {data['b']:>{width}}   |Δ|"]
    for key, dist in data["attribute_distance"].items():
        a, b = data["attributes_a"][key], data["attributes_b"][key]
        lines.append(f"{key:<10} {a:{width}.3f} {b:{width}.3f}   {dist:.3f}")
    lines += [
        f"attribute-space distance   {data['attribute_space_distance']:.4f}",
        f"RMSE                       {data['rmse']:.6g}",
        f"cosine-weighted RMSE       {data['cosine_weighted_rmse']:.6g}",
        f"cube-root metric           {data['cube_root']:.6g}",
        "ΔE2000 of albedo colours   "
        + (
            f"{data['delta_e2000']:.3f}"
            if data["delta_e2000"] is not None
            else f"undefined: {data['delta_e2000_undefined']}"
        ),
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit compare``."""
    from ..compare import compare
    from ._common import open_materials

    a, b = open_materials([args.a, args.b])
    data = compare(a, b).to_dict()
    if args.json:
        print_json(data)
    else:
        print(format_comparison(data))
    return 0
