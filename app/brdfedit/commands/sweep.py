"""``brdfedit sweep IN --attr A --to V --steps N -o strip.png``: an attribute sweep (Fig. 11).

IN's attribute A moves from its current value to V in N equal steps, each solved from
the previous one as ``edit`` solves it (``--gamut``); the N + 1 frames (the start
first) are rendered headless and laid out in a labelled strip. A step the hull does
not allow is labelled in red and reported. ``--save-dir`` keeps every frame as a MERL
binary (the folder, and folders above it, are created when missing); a saved step's
report (coordinates, attributes, reached) is then what re-opening its file reads. Every
output is checked before the work starts and written atomically at the end; nothing is
overwritten without ``--force``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import fileio
from ..errors import InputError
from . import _apps
from ._common import (
    add_command,
    add_gamut,
    add_json,
    add_materials,
    add_output,
    open_materials,
    print_json,
)

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand."""
    parser = add_command(
        subparsers,
        "sweep",
        run,
        help="step one attribute to a target and render the steps as a strip",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    add_materials(parser, "IN")
    parser.add_argument("--attr", required=True, metavar="ATTR", help="attribute to sweep")
    parser.add_argument("--to", required=True, type=float, metavar="V", help="target in [0, 1]")
    parser.add_argument("--steps", type=int, default=6, metavar="N", help="steps (default 6)")
    add_output(parser, "strip (PNG/JPEG)", "STRIP.png", "overwrite existing outputs")
    parser.add_argument(
        "--save-dir", metavar="DIR", help="also save each step as a .binary in DIR (created)"
    )
    add_gamut(parser)
    _apps.add_render_options(parser)
    add_json(parser)


def _binary_writer(material: Any, lab: Any, readback: list[Any]) -> Callable[[Path], None]:
    """Write the step at ``lab``; append what re-opening the file reads (its table's
    own projection, :meth:`Space.project`) to ``readback``."""
    from .. import merl
    from ..material import residual_weight_for

    def writer(tmp: Path) -> None:
        weight = (
            material.residual_override
            if material.residual_override is not None
            else residual_weight_for(lab[:, 0] / 100.0, material.x_source)
        )
        table = material.space.reconstruct(
            lab, material.projection, float(weight), carry=material.source
        )
        merl.write(tmp, table, overwrite=True)
        readback.append(material.space.project(table).lab)

    return writer


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit sweep``."""
    from ..fileio import write_files
    from ..functionals import ATTRIBUTES
    from ..sweep import hull_stop, read_back, step_tables, sweep

    out = _apps.check_strip_args(args, [args.input])
    if args.attr not in ATTRIBUTES:
        raise InputError(
            f"--attr {args.attr!r}: unknown attribute (known: {', '.join(ATTRIBUTES)})"
        )
    if not (0.0 <= args.to <= 1.0):
        raise InputError(f"--to {args.to}: must be in [0, 1]")
    scene = _apps.scene_from_args(args)
    _apps.check_strip_size(out, scene["size"], args.steps + 1)
    save_dir = Path(args.save_dir) if args.save_dir else None
    # Checked now, created only when the files are written (a failed run leaves none).
    new_folders = (
        fileio.missing_folders(save_dir, option="--save-dir") if save_dir is not None else []
    )
    (material,) = open_materials([args.input])
    targets: list[Path] = []
    if save_dir is not None:
        targets = [
            save_dir / f"{material.name}-{args.attr}-{k:02d}.binary" for k in range(args.steps + 1)
        ]
        if not new_folders:  # (files in a folder still to be made cannot exist yet)
            for path in targets:  # the one overwrite rule, before any work
                fileio.check_target(path, args.force, inputs=[args.input], option="--save-dir")
    steps = sweep(material, args.attr, args.to, args.steps, gamut=args.gamut)
    frames = _apps.render_frames(step_tables(material, [s.lab for s in steps]), scene)
    labels = [
        f"{s.index}: {s.achieved:.2f}" + ("" if s.reached else f"\n(target {s.target:.2f})")
        for s in steps
    ]
    title = f"{material.name}\n{args.attr} -> {args.to:g}"
    strip = _apps.compose_strip([frames], [labels], [title], [[not s.reached for s in steps]])
    items = [(out, _apps.strip_writer(out, strip))]
    readback: list[Any] = []
    if targets:
        items += [
            (p, _binary_writer(material, s.lab, readback))
            for p, s in zip(targets, steps, strict=True)
        ]
    write_files(items, overwrite=args.force, inputs=[args.input], folders=new_folders)
    if targets:
        # Each saved step is reported as its file reads (issue 19), not as the state.
        steps = [read_back(s, lab, args.attr) for s, lab in zip(steps, readback, strict=True)]
    stop = hull_stop(steps)
    report = {
        "input": str(args.input),
        "attribute": args.attr,
        "to": args.to,
        "steps": [s.to_dict() for s in steps],
        "hull_stop": stop,
        "gamut": args.gamut,
        "output": str(out),
        "saved": [str(p) for p in targets],
    }
    if args.json:
        print_json(report)
    else:
        for s in steps:
            note = "" if s.reached else "  NOT reached"
            print(f"step {s.index:2d}  target {s.target:.3f}  {args.attr} {s.achieved:.3f}{note}")
        if stop is not None:
            print(f"the sweep stops short at step {stop}: {steps[stop].message}")
        print(f"wrote {out}" + (f" and {len(targets)} files in {save_dir}" if targets else ""))
    return 0
