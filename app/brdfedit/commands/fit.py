"""``brdfedit fit IN --model beckmann|ggx``: fit a material to an analytic model."""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

from .. import fit as fit_module
from ..errors import InputError
from ..material import open_source
from ._common import (
    add_command,
    add_json,
    add_materials,
    add_targets,
    print_json,
)

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``fit`` subcommand."""
    parser = add_command(
        subparsers,
        "fit",
        run,
        help="fit a material to Lambert + a Beckmann or GGX microfacet lobe",
        description="Fit a MERL table (a file or a preset name) to Lambert + Cook-Torrance "
        "(Schlick Fresnel, separable Smith shadowing) with the cosine-weighted cube-root "
        "loss; print the parameters, the error and the time. Fits are cached. With --all, "
        "fit the 100 presets and the 400 study materials (the batch the analytic "
        "functionals are trained on) and print error statistics.",
    )
    add_materials(parser, "IN", optional=True)
    parser.add_argument(
        "--model", choices=fit_module.MODELS, default="ggx", help="analytic model (ggx)"
    )
    parser.add_argument(
        "--all", action="store_true", help="fit all presets and study materials (cached batch)"
    )
    parser.add_argument("--no-cache", action="store_true", help="fit again, ignoring the cache")
    add_targets(
        parser,
        set_help="then edit the fit's parameters: a normalised attribute target ATTR=0.3 or a "
        "change ATTR=+0.1 (repeatable), inside the hull of the 400 study materials' fits",
        hold_help="with --set: keep ATTR",
    )
    add_json(parser)


def _print_fit(result: fit_module.FitResult, name: str, fitted: bool = True) -> None:
    def rgb(values: Any) -> str:
        return "(" + ", ".join(f"{v:.4f}" for v in values) + ")"

    print(f"{name}: Lambert + {result.model} microfacet lobe")
    print(f"  diffuse albedo  {rgb(result.diffuse)}")
    print(f"  specular scale  {rgb(result.specular)}")
    print(f"  roughness alpha {result.roughness:.5f}")
    print(f"  F0              {result.f0:.4f}")
    if not fitted:
        return
    # The relative error divides by the data's cube-root RMS: undefined for black data.
    relative = (
        # .4g, not .4f: data near 1e-300 give a relative error near 1e93 (97 digits).
        f"relative {result.relative_error:.4g}"
        if math.isfinite(result.relative_error)
        else "relative error undefined (the data are black)"
    )
    print(
        f"  error           {result.error:.3e} (cube-root loss), {relative}"
        f" on {result.n_entries} entries"
    )
    print(f"  fit time        {result.seconds:.2f} s")
    bounds = result.at_bound()
    if bounds:
        items = ", ".join(f"{k} at its {v} bound" for k, v in bounds.items())
        print(f"  at a bound      {items} (the model's limit, not a measurement)")


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit fit``."""
    if args.all:
        if args.input:
            raise InputError("fit --all takes no IN")
        if args.sets or args.hold:
            # The batch is never edited: an edit of it would be silently dropped.
            option = "--set" if args.sets else "--hold"
            raise InputError(f"fit --all takes no {option} (edit one material: fit IN --set)")
        from ..analytic import batch_report

        report = batch_report(args.model, use_cache=not args.no_cache)
        if args.json:
            print_json(report)
        else:
            for group, stats in report["summary"].items():
                print(
                    f"{group:<10} n={stats['n']:<4} relative error median {stats['median']:.4f}"
                    f"  p95 {stats['p95']:.4f}  max {stats['max']:.4f}"
                )
            print(
                "synthesized: the 306 study materials published only as coordinates, fitted "
                "on tables reconstructed from the space (5 components, a = b = 0)"
            )
            print(
                f"({report['model']}; batch of {report['n_entries']} entries per fit, "
                f"errors on {report['n_eval_entries']} other entries; "
                f"{report['seconds']:.1f} s)"
            )
        return 0
    if not args.input:
        raise InputError("fit: give IN (a .binary file or a preset name) or --all")
    t0 = time.perf_counter()
    parsed = _parse_targets(args)  # bad --set/--hold fail before the fit
    table, name = open_source(args.input)
    result = fit_module.fit(table, args.model, use_cache=not args.no_cache, source=name)
    edit = _edit(args, result, parsed) if args.sets or args.hold else None
    exports = _exports(table, args.model, name, not args.no_cache)
    if args.json:
        out = result.to_dict()
        out["exports"] = exports
        out["input"] = str(args.input)
        out["wall_seconds"] = time.perf_counter() - t0
        if edit is not None:
            out["edit"] = edit
        print_json(out)
    else:
        _print_fit(result, name)
        _print_exports(exports)
        if edit is not None:
            print()
            _print_fit(fit_module.FitResult.from_dict(edit["params"]), f"{name}, edited", False)
            for key, goal in edit["targets"].items():
                flag = "reached" if edit["reached"][key] else "NOT reached"
                print(
                    f"  {key:<10} {edit['before'][key]:.3f} -> {edit['after'][key]:.3f} "
                    f"(target {goal:.3f}, {flag})"
                )
            for key in args.hold:
                print(f"  {key:<10} {edit['before'][key]:.3f} -> {edit['after'][key]:.3f} (held)")
            print(f"  {edit['message']}")
    return 0


def _exports(table: Any, model: str, name: str, use_cache: bool) -> dict[str, Any]:
    """Each export target's own model fitted to the table, judged in image space.

    ``check`` is the image-space check (:func:`brdfedit.mitsuba.check_fit`), or null
    with ``check_skipped`` saying why (Mitsuba or ꟻLIP not installed).
    """
    from .. import consumer_fit

    out: dict[str, Any] = {}
    bm: Any = None
    reference, why = None, ""
    try:
        from .. import mitsuba as bm

        reference = bm.table_render(table)
    except ImportError as exc:
        bm, why = None, str(exc)
    for target in consumer_fit.TARGETS:
        fitted = consumer_fit.consumer_fit(table, target, model, use_cache=use_cache, source=name)
        entry = fitted.to_dict()
        entry.pop("raw", None)
        entry["params"] = {k: v for k, v in entry["params"].items() if k != "diffuse_factor"}
        if bm is not None:
            entry["check"] = bm.check_fit(table, fitted, table_image=reference).to_dict()
        else:
            entry["check"], entry["check_skipped"] = None, why
        entry["at_bound_note"] = fitted.bound_note()
        out[target] = entry
    return out


def _print_exports(exports: dict[str, Any]) -> None:
    for target, entry in exports.items():
        check = entry["check"]
        judged = (
            f"FLIP {check['flip']:.3f}, energy x{check['energy_ratio']:.2f}"
            if check
            else f"not judged in image space ({entry.get('check_skipped', '')})"
        )
        rel = entry["relative_error"]
        error = (
            f"relative error {rel:.4g}"
            if rel is not None and math.isfinite(rel)
            else "relative error undefined"
        )
        print(f"  export {target:<8}{entry['plugin']:<21} {error}; {judged}")
        if entry["at_bound_note"]:
            print(f"    at a bound: {entry['at_bound_note']}")


def _parse_targets(args: argparse.Namespace) -> list[tuple[str, float, bool]]:
    """``--set`` parsed (:func:`brdfedit.commands.edit.parse_set`) and ``--hold`` checked:
    known attributes, each set once, none both set and held."""
    from ..functionals import ATTRIBUTES
    from .edit import parse_set

    parsed = [parse_set(text) for text in args.sets]  # bad syntax fails before the set-up
    seen: set[str] = set()
    for text, (key, _, _) in zip(args.sets, parsed, strict=True):
        if key not in ATTRIBUTES:
            raise InputError(f"--set {text!r}: unknown attribute {key!r}")
        if key in seen:  # as in edit: the first would be dropped
            raise InputError(f"--set {text!r}: attribute {key!r} is set twice")
        seen.add(key)
    for i, key in enumerate(args.hold):
        if key not in ATTRIBUTES:
            raise InputError(f"--hold {key!r}: unknown attribute")
        if key in seen:
            raise InputError(f"--hold {key!r}: attribute is also set with --set")
        if key in args.hold[:i]:
            raise InputError(f"--hold {key!r}: given twice")
    if args.hold and not parsed:
        raise InputError("--hold needs --set (an attribute to change)")
    return parsed


def _edit(
    args: argparse.Namespace,
    result: fit_module.FitResult,
    parsed: list[tuple[str, float, bool]],
) -> dict[str, Any]:
    """Edit the fit's parameters with the analytic functionals (``--set``/``--hold``;
    ``parsed`` is :func:`_parse_targets`'s)."""
    from ..analytic import editor

    tool = editor(result.model)
    before = tool.attributes(result)
    targets: dict[str, float] = {}
    for text, (key, value, relative) in zip(args.sets, parsed, strict=True):
        goal = before[key] + value if relative else value
        if not 0.0 <= goal <= 1.0:
            raise InputError(f"--set {text!r}: target must be in [0, 1], found {goal:.3f}")
        targets[key] = goal
    change = tool.edit(result, targets, hold=args.hold)
    edited = change.params.to_dict()
    edited["source"] = f"{result.source} (edited)"
    return {
        "targets": targets,
        "hold": list(args.hold),
        "before": before,
        "after": change.attributes,
        "reached": change.reached,
        "inside_hull": change.inside_hull,
        "start_clamped": change.start_clamped,
        "message": change.message,
        "params": edited,
    }
