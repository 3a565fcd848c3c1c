"""``brdfedit edit IN -o OUT``: set perceptual attributes and colour, save a MERL file."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import fileio
from ..errors import InputError
from ..material import CARRY_TOL
from ._common import (
    add_command,
    add_gamut,
    add_json,
    add_materials,
    add_output,
    add_targets,
    open_materials,
    parse_number,
    print_json,
)

__all__ = ["parse_ab", "parse_set", "register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``edit`` subcommand."""
    parser = add_command(
        subparsers,
        "edit",
        run,
        help="edit a material's attributes or colour and save it",
        description="Set perceptual attributes (normalised to [0, 1] over what the MERL "
        "materials span) and shift the colour, staying inside the convex hull of the MERL "
        "materials plus the input's own point (see --gamut); write the result as a MERL "
        "binary. IN may be a preset name.",
    )
    add_materials(parser, "IN")
    add_output(parser)
    add_targets(
        parser,
        set_help="target for an attribute: ATTR=0.3, or a change ATTR=+0.1 / ATTR=-0.1 "
        "(repeatable)",
        hold_help="keep ATTR as it is",
    )
    parser.add_argument(
        "--ab",
        metavar="DA,DB",
        action="append",
        help="move the colour (CIELab a*, b* of the albedo) by DA, DB (once; with --chroma, "
        "after the chroma scale: --chroma 0 --ab 10,10 is grey tinted by 10, 10)",
    )
    parser.add_argument(
        "--chroma",
        metavar="SCALE",
        type=_chroma,
        action="append",
        help="multiply the albedo's chroma C* (0 = grey, 1 = same; once)",
    )
    parser.add_argument(
        "--others",
        choices=("free", "still"),
        default="free",
        help="free (default): the other attributes move as the space's correlations make "
        "them; still: as little as the space allows (the table says what it cost them)",
    )
    parser.add_argument(
        "--colour",
        choices=("keep", "follow"),
        default="keep",
        help="keep (default): an attribute edit keeps the albedo's a*, b*; follow: the "
        "colour follows the lightness change",
    )
    add_gamut(parser)
    add_json(parser)


def _chroma(text: str) -> float:
    try:
        return parse_number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def parse_set(text: str) -> tuple[str, float, bool]:
    """Parse ``ATTR=VALUE`` / ``ATTR=+DELTA`` / ``ATTR=-DELTA`` into (attr, value, relative)."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise InputError(f"--set {text!r}: expected ATTR=VALUE, ATTR=+DELTA or ATTR=-DELTA")
    relative = value[0] in "+-"
    try:
        number = parse_number(value)
    except ValueError:
        raise InputError(f"--set {text!r}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise InputError(f"--set {text!r}: value must be finite")
    return name, number, relative


def parse_ab(text: str) -> tuple[float, float]:
    """Parse ``DA,DB``."""
    parts = text.split(",")
    try:
        da, db = (parse_number(p) for p in parts)
    except ValueError:
        raise InputError(f"--ab {text!r}: expected two numbers DA,DB") from None
    if not (math.isfinite(da) and math.isfinite(db)):
        raise InputError(f"--ab {text!r}: values must be finite")
    return da, db


def _targets(
    args: argparse.Namespace,
    current: dict[str, float],
    target_range: Callable[[str], tuple[float, float]] | None = None,
) -> dict[str, float]:
    """The absolute targets; ``target_range`` gives the accepted range of an attribute
    (the edit's solver's :meth:`~brdfedit.solver.Solver.target_range`; asked only for
    a target outside [0, 1]; default [0, 1])."""
    targets: dict[str, float] = {}
    for text in args.sets:
        name, value, relative = parse_set(text)
        if name not in current:
            raise InputError(
                f"--set {text!r}: unknown attribute {name!r} (known: {', '.join(current)})"
            )
        if name in targets:
            raise InputError(f"--set {text!r}: attribute {name!r} is set twice")
        goal = current[name] + value if relative else value
        lo, hi = 0.0, 1.0
        if not lo <= goal <= hi and target_range is not None:
            lo, hi = target_range(name)
        if not lo <= goal <= hi:
            what = f"{current[name]:.3f} {value:+.3f} = {goal:.3f}" if relative else f"{goal}"
            raise InputError(
                f"--set {text!r}: target must be in [{lo:.4g}, {hi:.4g}] (what this material "
                f"can reach), found {what}"
            )
        targets[name] = goal
    for name in args.hold:
        if name not in current:
            raise InputError(f"--hold {name!r}: unknown attribute (known: {', '.join(current)})")
        if name in targets:
            raise InputError(f"--hold {name!r}: attribute is also set with --set")
    return targets


def _once(option: str, values: list[Any] | None) -> Any:
    """The one value of a colour option given at most once (``None`` when not given)."""
    if not values:
        return None
    if len(values) > 1:
        given = " and ".join(
            f"{option} {v:g}" if isinstance(v, float) else f"{option} {v}" for v in values
        )
        raise InputError(f"{option} given {len(values)} times ({given}): give it once")
    return values[0]


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit edit``."""
    out = Path(args.output)
    target = fileio.check_target(args.output, args.force, inputs=[args.input], option="-o")
    # The work takes seconds: a folder that cannot be written is named before it.
    fileio.check_folder_writable(target, "-o", named=args.output)
    args.ab = _once("--ab", args.ab)
    args.chroma = _once("--chroma", args.chroma)
    ab = parse_ab(args.ab) if args.ab is not None else None  # "" is refused there
    if args.chroma is not None and (not math.isfinite(args.chroma) or args.chroma < 0):
        raise InputError(f"--chroma {args.chroma}: must be a finite number >= 0")
    (material,) = open_materials([args.input])
    before = material.info()
    targets = _targets(
        args, before["attributes"], lambda name: material.solver(args.gamut).target_range(name)
    )
    result = None
    if targets:
        # The saved file must carry the targets the edit reaches (re-aimed when its
        # read-back misses one); a refusal names the request and the nearest value.
        asked = " ".join(f"--set {item}" for item in args.sets)
        result = material.edit_carried(
            targets,
            hold=args.hold,
            gamut=args.gamut,
            what=asked,
            others=args.others,
            colour=args.colour,
        )
    # The scale first, then the shift: so neither undoes the other (a --chroma 0 after
    # the shift would make the --ab grey again).
    if args.chroma is not None:
        try:
            material.set_chroma(args.chroma)
        except InputError as exc:
            raise InputError(f"--chroma {args.chroma:g}: {exc}") from None
    if ab is not None:
        try:
            material.shift_ab(*ab)
        except InputError as exc:
            raise InputError(f"--ab {args.ab}: {exc}") from None
    material.save(out, overwrite=args.force)
    # The report is what re-opening the saved file reads: the written table's own
    # projection (issue 19), not the state it was made from.
    after = material.saved_info()
    reached = {k: abs(after["attributes"][k] - goal) <= CARRY_TOL for k, goal in targets.items()}
    held = {
        k: abs(after["attributes"][k] - before["attributes"][k]) <= CARRY_TOL for k in args.hold
    }
    report: dict[str, Any] = {
        "input": str(args.input),
        "output": str(out),
        "before": before,
        "after": after,
        "targets": targets,
        "hold": list(args.hold),
        "inside_hull": result.inside_hull if result else True,
        "reached": reached,
        "held": held,
        "solve_ms": result.solve_ms if result else 0.0,
        "residual_weight": material.residual_weight,
        "message": result.message if result else "",
        "gamut": args.gamut,
        "outside_merl_gamut": material.outside_merl_gamut,
        "gamut_distance": material.gamut_distance,
        "start_clamped": result.start_clamped if result else False,
        "stopped_local": result.stopped_local if result else False,
        "others": args.others,
        "others_moved": dict(result.others_moved) if result else {},
        "others_max": result.others_max if result else 0.0,
        "colour": args.colour,
        "colour_delta_e": result.colour_delta_e if result else None,
    }
    intervals = before.get("attribute_intervals")
    if intervals is not None:
        # A change smaller than the value's own uncertainty (half the 90 % interval).
        report["within_uncertainty"] = {
            name: abs(after["attributes"][name] - before["attributes"][name])
            <= 0.5 * (intervals[name][1] - intervals[name][0])
            for name in targets
        }
    if args.json:
        print_json(report)
    else:
        for name, goal in targets.items():
            flag = "reached" if reached[name] else "NOT reached"
            print(
                f"{name:<10} {before['attributes'][name]:.3f} -> {after['attributes'][name]:.3f} "
                f"(target {goal:.3f}, {flag})"
            )
        for name in args.hold:
            old, new = before["attributes"][name], after["attributes"][name]
            print(f"{name:<10} {old:.3f} -> {new:.3f} ({'held' if held[name] else 'NOT held'})")
        for name, inside in report.get("within_uncertainty", {}).items():
            if inside:
                print(f"{name:<10} the change is within the model's uncertainty (90 % interval)")
        if result is not None and result.others_moved:
            worst = max(result.others_moved, key=lambda k: abs(result.others_moved[k]))
            print(
                f"others ({args.others}): largest change {worst} {result.others_moved[worst]:+.3f}"
            )
        if report["message"]:
            print(report["message"])
        print(f"wrote {out}")
    return 0
