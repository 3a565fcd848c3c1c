"""``brdfedit analysis``: the paper's analysis of the attributes (Figs. 7–9).

Fig. 8: Pearson correlations of the 14 attributes with p-values, the paper's shading
classes, and Spearman, over the MOS of the 346 rated stimuli and over the released
functionals at the 400 materials. Fig. 7: per-material mean score and agreement
(variance of the ratings) for the clusters of measured materials, from the raw survey.
Fig. 9: α1–α2 slices of chosen attributes at low and high α3..α5. The JSON names the
population of each figure; ``--plots DIR`` draws them as PNG files (needs matplotlib).
"""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import InputError
from ._common import add_command, add_json, print_json
from ._plots import PlotFolder, check_plots

__all__ = ["register", "run"]

#: Files written by ``--plots DIR``, besides one ``fig7-<cluster>.png`` per cluster.
PLOT_FILES = ("fig8-correlation-mos.png", "fig8-correlation-functionals.png", "fig9-slices.png")


def register(subparsers: Any) -> None:
    """Add the ``analysis`` subcommand."""
    parser = add_command(
        subparsers,
        "analysis",
        run,
        help="correlations, cluster agreement and slices of the attributes (Figs. 7-9)",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    parser.add_argument(
        "--cluster",
        action="append",
        default=[],
        metavar="NAME",
        help="cluster for Fig. 7 (repeatable; default all six)",
    )
    parser.add_argument(
        "--attrs",
        metavar="ATTR,...",
        help="attributes of Fig. 9 (default metallic,refstrng,rubber)",
    )
    parser.add_argument(
        "--resolution", type=int, default=41, metavar="N", help="Fig. 9 grid size (default 41)"
    )
    parser.add_argument(
        "--plots",
        metavar="DIR",
        help="write the figures as PNG files into DIR (created if missing)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite existing plots")
    add_json(parser, "print JSON")


def _plot_folder(text: str, clusters: list[str], force: bool) -> PlotFolder:
    # The one overwrite rule for every figure, before any work.
    names = [*PLOT_FILES, *(f"fig7-{cluster}.png" for cluster in clusters)]
    return check_plots(text, names, force)


def _summary(corr: dict[str, Any]) -> list[str]:
    from ..analysis import P_THRESHOLD

    attrs = corr["attributes"]
    pairs = []
    for i in range(len(attrs)):
        for j in range(i + 1, len(attrs)):
            pairs.append((corr["pearson"][i][j], attrs[i], attrs[j], corr["pearson_p"][i][j]))
    pairs.sort(key=lambda p: -abs(p[0]))
    lines = [f"Fig. 8 ({corr['population']}, n = {corr['n']}): strongest pairs"]
    lines += [f"  {a:<9} {b:<9} r = {r:+.3f} (p = {p:.1e})" for r, a, b, p in pairs[:6]]
    none = sum(1 for r, _, _, p in pairs if p > P_THRESHOLD)
    lines.append(
        f"  {none} of {len(pairs)} pairs not significant (p > {P_THRESHOLD}); Spearman agrees "
        f"in sign and significance on {corr['spearman_same_trend']:.0%}"
    )
    return lines


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit analysis``."""
    from .. import analysis
    from ._common import attribute_list

    clusters = list(args.cluster) or list(analysis.CLUSTERS)
    repeated = sorted({c for c in clusters if clusters.count(c) > 1})
    if repeated:
        raise InputError(f"--cluster {', '.join(repeated)}: named more than once")
    for cluster in clusters:
        if cluster not in analysis.CLUSTERS:
            raise InputError(
                f"--cluster {cluster!r}: unknown (choose from {', '.join(analysis.CLUSTERS)})"
            )
    attrs = attribute_list("--attrs", args.attrs)
    if not 2 <= args.resolution <= 512:
        raise InputError(f"--resolution {args.resolution}: must be within 2..512")
    plots = _plot_folder(args.plots, clusters, args.force) if args.plots else None
    if plots is not None:
        analysis._pyplot()  # fail before the work when matplotlib is missing
    corr = {p: analysis.correlation(p) for p in ("mos", "functionals")}
    stats = analysis.cluster_agreement(clusters)
    slices = analysis.slices(attrs, args.resolution)
    report: dict[str, Any] = {
        "fig8": {k: v.to_dict() for k, v in corr.items()},
        "fig7": {
            "population": "rated MERL stimuli among the 346 (MOS; variance of the ratings "
            "that enter the MOS, on the (rating - 1)/4 scale)",
            "clusters": {k: v.to_dict() for k, v in stats.items()},
        },
        "fig9": slices.to_dict(),
    }
    if plots is not None:
        # Drawn first, then written together: all the figures or none (a full disk).
        figures = [
            analysis.figure_correlation(corr["mos"]),
            analysis.figure_correlation(corr["functionals"]),
            analysis.figure_slices(slices),
            *(analysis.figure_clusters(stats[cluster]) for cluster in clusters),
        ]
        try:
            written = plots.write([analysis.png_writer(fig) for fig in figures])
        finally:
            analysis._pyplot().close("all")
        report["plots"] = [str(p) for p in written]
    if args.json:
        print_json(report)
    else:
        for key in ("mos", "functionals"):
            print("\n".join(_summary(report["fig8"][key])))
        for name, st in stats.items():
            d = st.to_dict()
            top = sorted(d["mean_score"].items(), key=lambda kv: -kv[1]["median"])[:3]
            agree = max(v["mean"] for v in d["agreement"].values())
            print(
                f"Fig. 7 {name} ({len(st.materials)} materials): highest median scores "
                + ", ".join(f"{k} {v['median']:.2f}" for k, v in top)
                + f"; largest mean rating variance {agree:.3f}"
            )
        print(
            f"Fig. 9: {', '.join(slices.attributes)} on a {args.resolution}^2 grid at x3..x5 "
            f"low {tuple(round(v, 2) for v in slices.levels['low'])} and high "
            f"{tuple(round(v, 2) for v in slices.levels['high'])}"
        )
        for p in report.get("plots", []):
            print(f"wrote {p}")
    return 0
