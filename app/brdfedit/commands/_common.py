"""Helpers shared by the subcommands: their common arguments, progress bars and JSON output."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

from tqdm import tqdm

from .. import strictjson

__all__ = [
    "MATERIAL_HELP",
    "NUMBER",
    "add_command",
    "add_gamut",
    "add_json",
    "add_materials",
    "add_output",
    "add_targets",
    "attribute_list",
    "open_materials",
    "parse_number",
    "per_attribute",
    "print_attribute_table",
    "print_json",
    "stage_progress",
    "with_mean",
]

#: What a material argument accepts, in every command that reads one.
MATERIAL_HELP = "MERL .binary file, neural-BRDF .h5 (with its .json) or preset name"

#: A plain decimal number (no underscores, hex or words): what options accept.
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_NUMBER_RE = re.compile(NUMBER)
_SPECIAL = ("nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity")


def parse_number(text: str) -> float:
    """``text`` as a float, accepting only plain decimal notation (and nan/inf, which the
    callers reject with their own message).

    ``float()`` alone reads ``0_5`` as 5.0 (digit grouping); here it is an error.

    Raises
    ------
    ValueError
        If ``text`` is not such a number.
    """
    stripped = text.strip()
    if _NUMBER_RE.fullmatch(stripped) is None and stripped.lower() not in _SPECIAL:
        raise ValueError(f"not a number: {text!r}")
    return float(stripped)


def add_command(
    subparsers: Any,
    name: str,
    run: Callable[[argparse.Namespace], int],
    *,
    help: str,
    description: str | None,
) -> argparse.ArgumentParser:
    """Add subcommand ``name`` whose ``run(args)`` returns the exit status."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name, help=help, description=description
    )
    parser.set_defaults(func=run)
    return parser


def add_materials(parser: argparse.ArgumentParser, *metavars: str, optional: bool = False) -> None:
    """Positional material arguments (a file or a preset name each), in order.

    ``IN`` is stored as ``args.input``, any other metavar (``A``, ``FILE``) in lower case;
    ``optional`` makes a single one optional (``nargs="?"``).
    """
    for metavar in metavars:
        dest = "input" if metavar == "IN" else metavar.lower()
        extra: dict[str, Any] = {"nargs": "?"} if optional else {}
        parser.add_argument(dest, metavar=metavar, help=MATERIAL_HELP, **extra)


def attribute_list(option: str, text: str | None) -> list[str] | None:
    """A comma-separated attribute option (``--by``, ``--attrs``) checked and named.

    Returns None where the option was not given.

    Raises
    ------
    InputError
        An empty name in the list (``""``, ``",,"``), an unknown or a repeated name; the
        message names ``option`` and its value.
    """
    from ..compare import parse_attributes
    from ..errors import InputError

    if text is None:
        return None
    names = [name.strip() for name in text.split(",")]
    if not all(names):
        raise InputError(f"{option} {text!r}: expected attribute names separated by commas")
    try:
        return parse_attributes(names)
    except InputError as exc:
        raise InputError(f"{option} {text!r}: {exc}") from None


def add_output(
    parser: argparse.ArgumentParser,
    help: str = "output .binary",
    metavar: str = "OUT",
    force_help: str = "overwrite OUT if it exists",
) -> None:
    """The required ``-o/--output`` and its ``--force`` (the only way to overwrite)."""
    parser.add_argument("-o", "--output", metavar=metavar, required=True, help=help)
    parser.add_argument("--force", action="store_true", help=force_help)


def add_targets(parser: argparse.ArgumentParser, set_help: str, hold_help: str) -> None:
    """The repeatable attribute targets ``--set ATTR=VALUE`` (``args.sets``) and holds
    ``--hold ATTR`` (``args.hold``)."""
    parser.add_argument(
        "--set", dest="sets", metavar="ATTR=VALUE", action="append", default=[], help=set_help
    )
    parser.add_argument("--hold", metavar="ATTR", action="append", default=[], help=hold_help)


def add_gamut(parser: argparse.ArgumentParser) -> None:
    """``--gamut own|merl``: the feasible set an edit (or a sweep's steps) may use."""
    from ..gamut import DEFAULT_GAMUT, GAMUTS

    parser.add_argument(
        "--gamut",
        choices=GAMUTS,
        default=DEFAULT_GAMUT,
        help="where edits may move: 'own' (default) = the MERL hull plus this material's "
        "own point, so a material from outside the MERL gamut moves locally; 'merl' = the "
        "MERL hull only (a material outside is first moved to its nearest point)",
    )


def add_json(parser: argparse.ArgumentParser, help: str = "print a JSON report") -> None:
    """The ``--json`` flag: print the report as JSON on stdout instead of text."""
    parser.add_argument("--json", action="store_true", help=help)


def per_attribute(values: Sequence[float]) -> dict[str, float]:
    """``values`` (one per attribute, in ``ATTRIBUTES`` order) keyed by attribute."""
    from ..functionals import ATTRIBUTES

    return {a: float(v) for a, v in zip(ATTRIBUTES, values, strict=True)}


def with_mean(key: str, mean_key: str, values: Mapping[str, float]) -> dict[str, Any]:
    """``{key: values, mean_key: their mean}`` for a report (e.g. per-attribute MSE)."""
    import numpy as np

    return {key: values, mean_key: float(np.mean(list(values.values())))}


#: One column of :func:`print_attribute_table`: title, width (characters), the value of
#: each attribute key and the mean row's value (``None``: left blank).
TableColumn = tuple[str, int, Mapping[str, float], float | None]
#: Width of the table's first column (the attributes' display names).
_NAME_WIDTH = 26


def print_attribute_table(
    columns: Sequence[TableColumn], units: Sequence[str] | None = None
) -> None:
    """Print one row per attribute (in ``ATTRIBUTES`` order) and a ``mean`` row.

    ``units``, one per column, adds a second header line (e.g. ``MSE``). Values are
    printed with 4 decimals.
    """
    from ..functionals import ATTRIBUTES, DISPLAY_NAMES

    header = f"{'attribute':<{_NAME_WIDTH}}" + "".join(f"{t:>{w}}" for t, w, _, _ in columns)
    print(header)
    if units is not None:
        cells = zip(units, columns, strict=True)
        print(f"{'':<{_NAME_WIDTH}}" + "".join(f"{u:>{c[1]}}" for u, c in cells))
    print("-" * len(header))
    for key in ATTRIBUTES:
        cells_row = "".join(f"{v[key]:>{w}.4f}" for _, w, v, _ in columns)
        print(f"{DISPLAY_NAMES[key]:<{_NAME_WIDTH}}" + cells_row)
    print("-" * len(header))
    means = "".join(f"{m:>{w}.4f}" if m is not None else " " * w for _, w, _, m in columns)
    print((f"{'mean':<{_NAME_WIDTH}}" + means).rstrip())


def print_json(data: Any) -> None:
    """Print data as indented strict JSON on stdout (NaN/±inf, "not computed", as null).

    Every ``--json`` report goes through here: see :mod:`brdfedit.strictjson`.
    """
    sys.stdout.write(strictjson.dumps(data, indent=2) + "\n")


@contextmanager
def stage_progress(enabled: bool = True) -> Iterator[Callable[[str, float], None]]:
    """A ``(stage, fraction)`` callback that draws one tqdm bar per stage on stderr."""
    bars: dict[str, tqdm] = {}
    show = enabled and sys.stderr.isatty()

    def update(stage: str, fraction: float) -> None:
        if not show:
            return
        bar = bars.get(stage)
        if bar is None:
            for other in bars.values():
                other.close()
            bar = bars[stage] = tqdm(total=1000, desc=stage, file=sys.stderr, leave=False)
        bar.n = round(1000 * min(max(fraction, 0.0), 1.0))
        bar.refresh()

    try:
        yield update
    finally:
        for bar in bars.values():
            bar.close()


def open_materials(specs: Sequence[str]) -> list[Any]:
    """Open files or presets as :class:`brdfedit.material.Material` in the cached space.

    Every input is read before the space loads, so a malformed one fails at once.
    """
    from ..material import Material, open_source
    from ..space import load_space

    sources = [open_source(spec) for spec in specs]
    with stage_progress() as progress:
        space = load_space(progress)
    return [Material(source=table, name=name, space=space) for table, name in sources]
