"""``brdfedit similar A``: the nearest presets (or files of a folder) in attribute space."""

from __future__ import annotations

import argparse
from typing import Any

from ..compare import DEFAULT_TOP
from ..errors import InputError
from ._common import add_command, add_json, add_materials, print_json

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``similar`` subcommand."""
    parser = add_command(
        subparsers,
        "similar",
        run,
        help="find the materials nearest to one in attribute space",
        description="Rank the 100 presets (or the .binary files of a folder, --in) by the "
        "Euclidean distance of their normalised attributes to A's, over all 14 attributes "
        "or only those given with --by. A itself (the candidate of its name) is left out "
        "unless --include-self is given.",
    )
    add_materials(parser, "A")
    parser.add_argument("--by", metavar="ATTR,...", help="compare on these attributes only")
    parser.add_argument(
        "--top", type=int, default=DEFAULT_TOP, metavar="K", help=f"results (default {DEFAULT_TOP})"
    )
    parser.add_argument("--in", dest="folder", metavar="DIR", help="rank the .binary files of DIR")
    parser.add_argument(
        "--include-self",
        action="store_true",
        help="keep A itself among the results (it comes first, at distance 0)",
    )
    add_json(parser, "print JSON")


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit similar``."""
    from ..compare import folder_coordinates, similar
    from ._common import attribute_list, open_materials

    if args.top < 1:
        raise InputError(f"--top must be >= 1, got {args.top}")
    by = attribute_list("--by", args.by)
    if args.folder is not None:
        from pathlib import Path

        if not Path(args.folder).is_dir():
            raise InputError(f"--in {args.folder}: not a folder")
    (material,) = open_materials([args.a])
    skipped: dict[str, str] = {}
    if args.folder is not None:
        candidates, skipped = folder_coordinates(args.folder, material.space)
    else:
        from ..compare import preset_coordinates
        from ._common import stage_progress

        # The first call projects the 100 presets (about a minute); later ones read the cache.
        with stage_progress() as progress:
            candidates = preset_coordinates(lambda f: progress("projecting the presets", f))
    ranked = similar(material, candidates, by=by, top=args.top, include_self=args.include_self)
    data = {
        "a": material.name,
        "by": by or "all",
        "among": args.folder or "presets",
        "include_self": bool(args.include_self),
        "results": [{"name": name, "distance": dist} for name, dist in ranked],
        "skipped": skipped,
    }
    if args.json:
        print_json(data)
    else:
        for name, dist in ranked:
            print(f"{dist:8.4f}  {name}")
        for name, why in skipped.items():
            print(f"skipped {name}: {why}")
    return 0
