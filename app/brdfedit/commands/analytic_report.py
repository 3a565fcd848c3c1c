"""``brdfedit functionals report --model ggx|beckmann``: functionals of analytic parameters.

Trains the paper's RBF recipe on the fitted parameters of the 346 rated stimuli
(:mod:`brdfedit.analytic`) and prints its 10-fold CV MSE per attribute beside the PCA
functionals' (same recipe, same folds). ``--plots DIR`` also writes the Fig. 14 view:
a functional over (specular scale, roughness) with a material's other parameters held.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .. import analytic, survey
from ..errors import InputError
from ..functionals import DISPLAY_NAMES, RBFNetworks
from ._common import per_attribute, print_attribute_table, print_json, with_mean
from ._plots import PlotFolder, check_plots

__all__ = [
    "PLOT_ATTRIBUTES",
    "PLOT_MATERIAL",
    "build_report",
    "plot_names",
    "run",
    "write_plots",
]

#: The material of the paper's Fig. 14 and the attributes plotted for it.
PLOT_MATERIAL = "blue-fabric"
PLOT_ATTRIBUTES: tuple[str, ...] = ("refstrng", "glossy", "refsharp", "metallic")


class _MeanScore:
    """A baseline model: the mean training score of each attribute, whatever the input."""

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.value = np.asarray(y, dtype=np.float64).mean(axis=0)

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.value, (len(x), len(self.value))).copy()


def build_report(
    model: str,
    folds: int = survey.DEFAULT_FOLDS,
    seed: int = 0,
    networks: RBFNetworks | None = None,
) -> dict[str, Any]:
    """CV MSE of the analytic and PCA functionals on the same folds, and the fit errors.

    ``networks`` are ``analytic.train(model)``'s (trained here when not given).
    """
    pca = survey.cross_validate(folds, seed, fit=survey.paper_recipe)
    # A floor to read the two against: predicting the training folds' mean score.
    mean = survey.cross_validate(folds, seed, fit=_MeanScore)
    ours = analytic.cross_validate(model, folds, seed)
    data = analytic.training_set(model)
    if networks is None:
        networks = analytic.train(model)
    train_mse = np.mean((networks.evaluate(data.x) - data.y) ** 2, axis=0)
    batch = analytic.batch_report(model)
    return {
        "model": model,
        "inputs": list(analytic.INPUT_NAMES),
        "n_stimuli": len(data.names),
        "cv": {
            "folds": folds,
            "seed": seed,
            **with_mean("analytic_mse", "analytic_mean", ours),
            **with_mean("pca_mse", "pca_mean", pca),
            **with_mean("mean_score_mse", "mean_score_mean", mean),
        },
        "analytic_train_mse": per_attribute(train_mse),
        "fit_errors": batch["summary"],
    }


def _print(report: dict[str, Any]) -> None:
    cv = report["cv"]
    print(
        f"Functionals of the {report['model']} fit's parameters ({', '.join(report['inputs'])}),"
        f" paper recipe, {report['n_stimuli']} rated stimuli"
    )
    print_attribute_table(
        [
            ("CV analytic", 13, cv["analytic_mse"], cv["analytic_mean"]),
            ("CV PCA (L/100)", 16, cv["pca_mse"], cv["pca_mean"]),
            ("CV mean score", 15, cv["mean_score_mse"], cv["mean_score_mean"]),
            ("train analytic", 16, report["analytic_train_mse"], None),
        ]
    )
    print(f"({cv['folds']}-fold MSE, shuffled KFold seed {cv['seed']}, the same folds for both)")
    for group, stats in report["fit_errors"].items():
        print(
            f"fit relative error, {group:<11} median {stats['median']:.4f}  p95 {stats['p95']:.4f}"
        )


def plot_names(model: str, material: str = PLOT_MATERIAL) -> list[str]:
    """The file names :func:`write_plots` writes, one per :data:`PLOT_ATTRIBUTES`."""
    return [f"fig14-{model}-{material}-{attribute}.png" for attribute in PLOT_ATTRIBUTES]


def write_plots(
    model: str,
    plots: PlotFolder,
    material: str = PLOT_MATERIAL,
    networks: RBFNetworks | None = None,
) -> list[Path]:
    """Fig. 14: PNGs of functionals over (ks, α) at ``material``'s other parameters.

    ``plots`` is :func:`brdfedit.commands._plots.check_plots` of :func:`plot_names`;
    the files are written all or none. ``networks`` are ``analytic.train(model)``'s
    (trained here when not given).

    Raises
    ------
    InputError
        If matplotlib is missing, the material is unknown or a file cannot be written.
    """
    from ..analysis import _pyplot

    plt = _pyplot()
    by_name = {f.name: f for f in analytic.study_fits(model)}
    if material not in by_name:
        raise InputError(f"{material}: not a preset")
    base = analytic.to_vector(by_name[material].fit)
    if networks is None:
        networks = analytic.train(model)
    from ..hull import Hull

    hull = Hull(np.array([analytic.to_vector(f.fit) for f in by_name.values() if f.in_study]))
    writers: list[Callable[[Path], None]] = []
    for attribute in PLOT_ATTRIBUTES:
        ks, alpha, values = analytic.functional_slice(networks, attribute, base)
        fig, ax = plt.subplots(figsize=(4.6, 3.8), dpi=100)
        mesh = ax.pcolormesh(ks, alpha, values, shading="auto", cmap="viridis")
        ax.contour(ks, alpha, values, levels=8, colors="white", linewidths=0.6)
        # Pale: the slice outside the 400 materials' hull (what the editor cannot reach).
        # A material on the hull's boundary may meet its slice only at its own point.
        outside = ~hull.contains(analytic.slice_inputs(base, ks, alpha))
        note = "pale: outside the hull"
        if outside.all():
            note = "the slice meets the hull only at the material"
        else:
            ax.contourf(
                ks, alpha, outside.astype(float), levels=[0.5, 1.5], colors=["white"], alpha=0.55
            )
        point = by_name[material].fit
        ax.plot(
            [float(analytic.LUMINANCE @ point.specular)], [point.roughness], "r*", markersize=12
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("specular scale Y(ks)")
        ax.set_ylabel(f"roughness α ({model})")
        ax.set_title(f"{DISPLAY_NAMES[attribute]} — {material}\n({note})", fontsize=9)
        fig.colorbar(mesh, ax=ax, label="functional (MOS)")
        fig.tight_layout()

        def save(tmp: Path, fig: Any = fig) -> None:
            fig.savefig(tmp, format="png")

        writers.append(save)
    try:
        return plots.write(writers)
    finally:
        plt.close("all")


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit functionals report --model MODEL``."""
    # Every plot target is checked (the one overwrite rule) before the work.
    plots = check_plots(args.plots, plot_names(args.model), args.force) if args.plots else None
    if plots is not None:
        from ..analysis import _pyplot

        _pyplot()  # fail before the work when matplotlib is missing
    # Trained once (a few seconds) for both the report and the plots.
    networks = analytic.train(args.model)
    report = build_report(args.model, folds=args.folds, seed=args.seed, networks=networks)
    if plots is not None:
        written = write_plots(args.model, plots, networks=networks)
        report["plots"] = [str(p) for p in written]
    if args.json:
        print_json(report)
    else:
        _print(report)
        for path in report.get("plots", []):
            print(f"wrote {path}")
    return 0
