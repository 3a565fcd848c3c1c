"""``brdfedit collection``: the user's own materials (references, not copies).

``add DIR|FILE…`` registers files (a folder is searched for ``.binary``, ``.h5`` and
``.hdf5``) and caches their coordinates; ``list`` shows them with their status (a file
that disappeared or changed is marked, and not used); ``remove`` forgets entries;
``refresh`` reads changed ones again (``--prune`` drops missing ones). The collection's
points join the feasible set of every edit (DESIGN §5.1). See
:mod:`brdfedit.collection`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from tqdm import tqdm

from ..errors import InputError
from ._common import add_command, add_json, print_json

__all__ = ["register", "run"]

_EPILOG = """examples:
  brdfedit collection add ~/brdfs/rgl/ my-paint.binary
  brdfedit collection list --search felt
  brdfedit collection remove my-paint
  brdfedit collection refresh --prune"""


def register(subparsers: Any) -> None:
    """Add the ``collection`` subcommand to the CLI's subparsers."""
    parser = add_command(
        subparsers,
        "collection",
        run,
        help="your own materials: add, list, remove, refresh",
        description=(
            "Keep a collection of your own materials: references to .binary and neural-BRDF "
            ".h5 files (never copies) with cached coordinates, kept in the user data folder "
            "($BRDFEDIT_COLLECTION to use another). Its points join the feasible set of edits."
        ),
    )
    parser.epilog = _EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    sub = parser.add_subparsers(dest="action", metavar="ACTION", parser_class=type(parser))
    add = sub.add_parser("add", help="register files or folders")
    add.add_argument("paths", nargs="+", metavar="DIR|FILE", help="material files or folders")
    add.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_json(add)
    show = sub.add_parser("list", help="list the materials and their status")
    show.add_argument(
        "--search", metavar="TEXT", default=None, help="only names/paths holding TEXT"
    )
    add_json(show)
    remove = sub.add_parser("remove", help="forget materials (their files are left alone)")
    remove.add_argument("specs", nargs="+", metavar="PATH|NAME", help="entries to forget")
    refresh = sub.add_parser("refresh", help="read changed files again")
    refresh.add_argument("--prune", action="store_true", help="forget files that are gone")
    add_json(refresh)


def _add(args: argparse.Namespace, coll: Any) -> int:
    show = not args.quiet and sys.stderr.isatty()
    with tqdm(total=0, desc="adding", file=sys.stderr, disable=not show, leave=False) as bar:

        def progress(done: int, total: int, path: str) -> None:
            bar.total = total
            bar.n = done
            bar.set_postfix_str(path[-40:], refresh=True)

        report = coll.add(args.paths, progress=progress)
    if args.json:
        print_json({"collection": str(coll.file), **report.to_dict()})
        return 0
    print(
        f"{coll.file}: {len(report.added)} added, {len(report.refreshed)} refreshed, "
        f"{len(report.unchanged)} already there, {len(report.skipped)} skipped "
        f"({len(coll.entries)} in all)"
    )
    for path, reason in report.skipped:
        print(f"skipped {path}: {reason}")
    return 0


def _list(args: argparse.Namespace, coll: Any) -> int:
    from ..space import load_space

    entries = coll.search(args.search) if args.search else coll.entries
    key = load_space().key if entries else None
    rows = [(e, e.status(key)) for e in entries]
    if args.json:
        print_json(
            {
                "collection": str(coll.file),
                "materials": [
                    {
                        "name": e.name,
                        "path": e.path,
                        "status": status,
                        "L": [row[0] for row in e.lab],
                        "thumbnail": str(coll.thumbnail_path(e))
                        if coll.thumbnail_path(e).is_file()
                        else None,
                    }
                    for e, status in rows
                ],
            }
        )
        return 0
    print(f"{coll.file}: {len(rows)} of {len(coll.entries)} materials")
    for entry, status in rows:
        print(f"{status:<8} {entry.name:<32} {entry.path}")
    return 0


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit collection``; returns the exit status."""
    if args.action is None:
        raise InputError("collection: give an ACTION: add, list, remove or refresh")
    from ..collection import Collection

    coll = Collection.load()
    if args.action == "add":
        return _add(args, coll)
    if args.action == "list":
        return _list(args, coll)
    if args.action == "remove":
        gone = coll.remove(args.specs)
        print(f"{coll.file}: removed {len(gone)} ({len(coll.entries)} left)")
        return 0
    report = coll.refresh(prune=args.prune)
    if args.json:
        print_json({"collection": str(coll.file), **report.to_dict()})
        return 0
    print(
        f"{coll.file}: {len(report.refreshed)} refreshed, {len(report.skipped)} unreadable, "
        f"{len(coll.entries)} in all"
    )
    for path, reason in report.skipped:
        print(f"unreadable {path}: {reason}")
    return 0
