"""``brdfedit space build|report``: the PCA control space."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from ..space import load_space, published_merl_coordinates, space_cache_key
from ._common import print_json, stage_progress

__all__ = [
    "attribute_agreement",
    "five_component_error",
    "hull_report",
    "register",
    "run_build",
    "run_report",
]


def register(subparsers: Any) -> None:
    """Add the ``space`` subcommand group."""
    parser = subparsers.add_parser(
        "space",
        help="build or describe the PCA control space",
        description="Build the control space from the neural BRDFs (cached) or report on it.",
    )
    sub = parser.add_subparsers(dest="space_command", metavar="ACTION", required=True)
    build = sub.add_parser("build", help="build the space (or load it from the cache)")
    build.add_argument("--force", action="store_true", help="rebuild even if cached")
    build.set_defaults(func=run_build)
    report = sub.add_parser("report", help="figures of the space and its alignment")
    report.add_argument("--json", action="store_true", help="print JSON")
    report.set_defaults(func=run_report)


def attribute_agreement() -> dict[str, Any]:
    """The released functionals at our coordinates vs at the published ones.

    Our coordinates of a MERL material are its training coefficients (its own table
    projected onto the basis), aligned; the differences are of the functionals' raw
    values (MOS scale, [0, 1]) over the 94 × 14 pairs.
    """
    from ..functionals import load_released

    space = load_space()
    names, published = published_merl_coordinates()
    index = {n: i for i, n in enumerate(space.training_names)}
    alpha = space.training_alpha[[index[n] for n in names]]
    ours = space.alpha_to_lab(alpha)[:, :, 0] / 100.0
    nets = load_released()
    diff = np.abs(nets.evaluate(ours) - nets.evaluate(published / 100.0))
    return {
        "mean": float(diff.mean()),
        "p95": float(np.percentile(diff, 95)),
        "max": float(diff.max()),
        "pairs": int(diff.size),
    }


def five_component_error(stride: int = 37) -> dict[str, float]:
    """Error of the plain 5-component reconstruction (no residual) of the 100 materials.

    Each material's training coefficients are reconstructed on every ``stride``-th
    entry of the space and compared with the neural BRDF there: relative error
    |ρ̂ − ρ| / ρ over entries with ρ > 0, pooled over materials and channels.
    """
    from .. import merl, nbrdf

    space = load_space()
    index = np.arange(0, space.n_entries, stride)
    entries = np.zeros(merl.N_ENTRIES, dtype=bool)
    entries[np.flatnonzero(space.mask.reshape(-1))[index]] = True
    lab = space.alpha_to_lab(space.training_alpha)
    errors = []
    for i, name in enumerate(space.training_names):
        rho = np.maximum(nbrdf.tabulate(name, entries.reshape(merl.SHAPE)), 0.0)
        rho_hat = space.reconstruct_entries(lab[i], index=index)
        ok = rho > 0
        errors.append(np.abs(rho_hat - rho)[ok] / rho[ok])
    rel = np.concatenate(errors)
    return {
        "median_relative": float(np.median(rel)),
        "p95_relative": float(np.percentile(rel, 95)),
        "entries_per_material": int(index.size),
    }


def hull_report() -> dict[str, Any]:
    """The MERL hull (our projections of the presets) and the published points against it.

    ``published_outside`` counts the 94 published points outside the hull; the
    distances (Euclidean, x = L/100) are to the hull, 0 for a point inside.
    """
    from ..gamut import distance_to_hull
    from ..hull import load_hull

    merl_hull = load_hull()
    names, published = published_merl_coordinates()
    distances = np.array([distance_to_hull(merl_hull, p / 100.0) for p in published])
    worst = int(np.argmax(distances))
    return {
        "points": len(merl_hull.points),
        "vertices": len(merl_hull.vertices),
        "facets": merl_hull.n_facets,
        "published_outside": int(np.count_nonzero(distances > 0.0)),
        "published_distance_mean": float(distances.mean()),
        "published_distance_max": float(distances.max()),
        "published_farthest": names[worst],
    }


def run_build(args: argparse.Namespace) -> int:
    """Run ``brdfedit space build``."""
    start = time.perf_counter()
    with stage_progress() as progress:
        space = load_space(progress, rebuild=args.force)
    took = time.perf_counter() - start
    print(
        f"space {space_cache_key()}: {space.n_entries:,} entries, "
        f"{space.basis.shape[1]} components, ready in {took:.1f} s "
        f"(build took {space.report.get('build_seconds', float('nan')):.1f} s)"
    )
    return 0


def run_report(args: argparse.Namespace) -> int:
    """Run ``brdfedit space report``."""
    with stage_progress() as progress:
        space = load_space(progress)
    report = space.report_dict()
    report["cache_key"] = space_cache_key()
    report["five_component_error"] = five_component_error()
    report["merl_hull"] = hull_report()
    try:
        report["attribute_agreement"] = attribute_agreement()
    except ImportError:  # pragma: no cover - functionals always ship
        pass
    if args.json:
        print_json(report)
        return 0
    for key, value in report.items():
        if isinstance(value, list):
            value = " ".join(f"{v:.4f}" for v in value)
        elif isinstance(value, dict):
            value = ", ".join(
                f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in value.items()
            )
        print(f"{key:<28} {value}")
    return 0
