"""``brdfedit datasets check [DIR]``: is a datasets folder complete and intact?"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .. import config
from ..datasets import check_folder
from ..errors import DatasetError

__all__ = ["register", "run_check"]


def register(subparsers: Any) -> None:
    """Add the ``datasets`` subcommand group."""
    parser = subparsers.add_parser(
        "datasets",
        help="check the datasets folder",
        description="Check a datasets folder against the list of files brdfedit expects "
        "(names, sizes, SHA-256). merl_nbrdf/ comes from asztr/Neural-BRDF "
        "(data/merl_nbrdf.zip, MIT); serrano2016/ from ana-serrano/Material-app "
        "(surveydata_and_training/).",
    )
    sub = parser.add_subparsers(dest="datasets_command", metavar="ACTION", required=True)
    check = sub.add_parser("check", help="verify the files of a datasets folder")
    check.add_argument(
        "folder",
        metavar="DIR",
        nargs="?",
        help="folder to check (default: the one brdfedit uses, see --datasets)",
    )
    check.add_argument(
        "--no-checksums", action="store_true", help="check presence and sizes only (faster)"
    )
    check.set_defaults(func=run_check)


def run_check(args: argparse.Namespace) -> int:
    """Run ``brdfedit datasets check``: one line; exit status 2 when something is wrong."""
    folder = Path(args.folder) if args.folder else config.datasets_dir()
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a folder (set {config.DATASETS_ENV} or give DIR)")
    result = check_folder(folder, checksums=not args.no_checksums)
    if not result.ok:
        raise DatasetError(result.summary())
    print(result.summary())
    return 0
