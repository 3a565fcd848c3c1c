"""``brdfedit fit IN --model beckmann|ggx``: fit a material to an analytic model."""

from __future__ import annotations

import argparse
import time
from typing import Any

from .. import fit as fit_module
from ..errors import InputError
from ..material import open_source
from ._common import print_json

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``fit`` subcommand."""
    parser = subparsers.add_parser(
        "fit",
        help="fit a material to Lambert + a Beckmann or GGX microfacet lobe",
        description="Fit a MERL table (a file or a preset name) to Lambert + Cook-Torrance "
        "(Schlick Fresnel, separable Smith shadowing) with the cosine-weighted cube-root "
        "loss; print the parameters, the error and the time. Fits are cached. With --all, "
        "fit the 100 presets and the 400 study materials (the batch the analytic "
        "functionals are trained on) and print error statistics.",
    )
    parser.add_argument("input", metavar="IN", nargs="?", help="MERL .binary file or preset name")
    parser.add_argument(
        "--model", choices=fit_module.MODELS, default="ggx", help="analytic model (ggx)"
    )
    parser.add_argument(
        "--all", action="store_true", help="fit all presets and study materials (cached batch)"
    )
    parser.add_argument("--no-cache", action="store_true", help="fit again, ignoring the cache")
    parser.add_argument("--json", action="store_true", help="print a JSON report")
    parser.set_defaults(func=run)


def _print_fit(result: fit_module.FitResult, name: str) -> None:
    def rgb(values: Any) -> str:
        return "(" + ", ".join(f"{v:.4f}" for v in values) + ")"

    print(f"{name}: Lambert + {result.model} microfacet lobe")
    print(f"  diffuse albedo  {rgb(result.diffuse)}")
    print(f"  specular scale  {rgb(result.specular)}")
    print(f"  roughness alpha {result.roughness:.5f}")
    print(f"  F0              {result.f0:.4f}")
    print(
        f"  error           {result.error:.3e} (cube-root loss), "
        f"relative {result.relative_error:.4f}"
        f" on {result.n_entries} entries"
    )
    print(f"  fit time        {result.seconds:.2f} s")


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit fit``."""
    if args.all:
        if args.input:
            raise InputError("fit --all takes no IN")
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
    table, name = open_source(args.input)
    result = fit_module.fit(table, args.model, use_cache=not args.no_cache, source=name)
    if args.json:
        out = result.to_dict()
        out["input"] = str(args.input)
        out["wall_seconds"] = time.perf_counter() - t0
        print_json(out)
    else:
        _print_fit(result, name)
    return 0
