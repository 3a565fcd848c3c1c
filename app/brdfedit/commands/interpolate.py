"""``brdfedit interpolate A B --steps N -o strip.png``: linear vs perceptual rows (Fig. 10).

Two rows of N + 1 frames from A to B. Linear: straight in the PC space (L, a and b of
every component). Perceptual: each step solved for attribute values equally spaced on
the line between A's and B's, inside the hull, from the previous step (a and b as in
the linear row). Both rows use the plain 5-component reconstruction, so they differ
only in the path. The evenness of each row is the coefficient of variation (CV) of the
differences between successive frames, by two metrics: the mean per-pixel ΔE2000, and
NVIDIA's ꟻLIP (a perceptual difference for rendered images; needs flip-evaluator); lower
is more even. Both are printed, with the row each finds the more even.
``--pc-row`` adds a third row, straight in the PC coefficients α themselves (the space
of Nielsen et al. that the paper's Fig. 10 interpolates in).
"""

from __future__ import annotations

import argparse
from typing import Any

from . import _apps
from ._common import (
    add_command,
    add_json,
    add_materials,
    add_output,
    open_materials,
    print_json,
)

__all__ = ["register", "run"]

#: Row titles of the strip.
_ROW_TITLES = {
    "linear": "linear in x = L/100",
    "perceptual": "perceptual",
    "pc_linear": "linear in PC coeffs",
}


def register(subparsers: Any) -> None:
    """Add the ``interpolate`` subcommand."""
    parser = add_command(
        subparsers,
        "interpolate",
        run,
        help="interpolate two materials linearly and perceptually; measure evenness",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    add_materials(parser, "A", "B")
    parser.add_argument("--steps", type=int, default=6, metavar="N", help="steps (default 6)")
    add_output(parser, "strip (PNG/JPEG)", "STRIP.png", "overwrite an existing strip")
    parser.add_argument(
        "--pc-row", action="store_true", help="add a row straight in the PC coefficients α"
    )
    _apps.add_render_options(parser)
    add_json(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit interpolate``."""
    from ..errors import InputError
    from ..fileio import write_files
    from ..sweep import (
        flip_differences,
        frame_differences,
        interpolate,
        plain_tables,
        uniformity_of,
    )

    # One range in every --steps message: uniformity needs two differences at least.
    out = _apps.check_strip_args(
        args, [args.a, args.b], min_steps=2, why="two differences at least, to measure uniformity"
    )
    scene = _apps.scene_from_args(args)
    _apps.check_strip_size(out, scene["size"], args.steps + 1, rows=3 if args.pc_row else 2)
    a, b = open_materials([args.a, args.b])
    result = interpolate(a, b, args.steps, pc_row=args.pc_row)
    named = result.rows()
    labs = [s.lab for row in named.values() for s in row]
    frames = _apps.render_frames(plain_tables(a.space, labs), scene)
    n = args.steps + 1
    rows = {k: frames[i * n : (i + 1) * n] for i, k in enumerate(named)}
    diffs = {k: frame_differences(v) for k, v in rows.items()}
    cvs = {k: uniformity_of(v) for k, v in diffs.items()}
    flips: dict[str, list[float]] | None
    try:
        flips = {k: flip_differences(v) for k, v in rows.items()}
        flip_note = ""
    except InputError as exc:  # flip-evaluator not installed: ΔE2000 alone, said so
        flips, flip_note = None, str(exc)
    flip_cvs = {k: uniformity_of(v) for k, v in flips.items()} if flips else None
    more_even = {"delta_e2000": min(cvs, key=lambda k: cvs[k])}
    if flip_cvs:
        more_even["flip"] = min(flip_cvs, key=lambda k: flip_cvs[k])
    labels = [[f"t={s.t:.2f}" for s in row] for row in named.values()]
    titles = [
        f"{_ROW_TITLES[k]}\nCV ΔE {cvs[k]:.3f}" + (f" · ꟻLIP {flip_cvs[k]:.3f}" if flip_cvs else "")
        for k in named
    ]
    strip = _apps.compose_strip(list(rows.values()), labels, titles)
    write_files(
        [(out, _apps.strip_writer(out, strip))], overwrite=args.force, inputs=[args.a, args.b]
    )
    report = result.to_dict()
    report.update(
        {
            "output": str(out),
            "delta_e2000_steps": diffs,
            "uniformity_cv": cvs,
            "uniformity_definition": "population std / mean of the per-step mean per-pixel "
            "CIE 2000 difference of the sRGB frames (lower = more even)",
            "flip_steps": flips,
            "uniformity_cv_flip": flip_cvs,
            "uniformity_flip_definition": "population std / mean of the per-step mean "
            "FLIP (NVIDIA, LDR, 67 pixels per degree) between successive sRGB frames "
            "(lower = more even)",
            "more_even": more_even,
            "flip_note": flip_note,
            "reconstruction": "plain 5-component reconstruction for both rows",
        }
    )
    if args.json:
        print_json(report)
    else:
        for k in rows:
            steps = " ".join(f"{d:.2f}" for d in diffs[k])
            print(f"{k:<10} uniformity (CV of ΔE2000 steps) {cvs[k]:.3f}   steps: {steps}")
            if flips and flip_cvs:
                fsteps = " ".join(f"{d:.3f}" for d in flips[k])
                cv = flip_cvs[k]
                print(f"{'':<10} uniformity (CV of ꟻLIP steps)   {cv:.3f}   steps: {fsteps}")
        names = {"delta_e2000": "ΔE2000", "flip": "ꟻLIP"}
        verdict = "; ".join(f"by {names[m]}: {row}" for m, row in more_even.items())
        print(f"more even row: {verdict}")
        if flip_note:
            print(f"ꟻLIP not measured: {flip_note}")
        for note in result.notes:
            print(note)
        print(f"wrote {out}")
    return 0
