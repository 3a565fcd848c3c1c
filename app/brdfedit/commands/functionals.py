"""Check the perceptual functionals against the study data (``brdfedit functionals report``).

Recomputes the mean opinion scores from the raw questionnaires and compares them with
the released ``_final_ans_mtx.mat``, measures the released networks' training error on
``_final_mtx.mat`` and cross-validates the paper's training recipe (and a quadratic
ridge model, on the same folds).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from .. import functionals, survey
from ..errors import DatasetError, InputError
from ._common import per_attribute, print_attribute_table, print_json, with_mean

__all__ = ["MAX_SEED", "build_report", "register", "run"]

#: Largest ``--seed`` (numpy's and scikit-learn's seeds are 32-bit).
MAX_SEED = 2**32 - 1
_T = TypeVar("_T")


def build_report(folds: int = survey.DEFAULT_FOLDS, seed: int = 0) -> dict[str, Any]:
    """The numbers printed by ``brdfedit functionals report`` (see the ``--json`` output).

    Raises
    ------
    DatasetError
        If the study data is missing or malformed, or the released keys do not match the
        recomputed stimuli.
    """
    mos = survey.compute_mos()
    keys, reference = survey.load_reference_mos()
    if keys != mos.keys:
        raise DatasetError(
            f"recomputed stimuli ({len(mos.keys)}) differ from _final_ans_mtx.mat ({len(keys)})"
        )
    x, y = survey.load_final_mtx()
    released = functionals.load_released()
    train_mse = np.mean((released.evaluate(x) - y) ** 2, axis=0)
    data = survey.training_set()
    paper = survey.cross_validate(folds, seed, fit=survey.paper_recipe, data=data)
    ridge = survey.cross_validate(folds, seed, fit=functionals.fit_quadratic_ridge, data=data)
    intervals = functionals.prediction_intervals(folds=folds, seed=seed)
    return {
        "mos_max_abs_diff": float(np.max(np.abs(mos.scores - reference))),
        "n_questionnaires": mos.n_questionnaires,
        "n_questionnaires_read": mos.n_questionnaires_read,
        "n_stimuli": len(mos.names),
        "n_stimuli_dropped": len(mos.dropped),
        "training_set_max_abs_diff": float(
            max(np.max(np.abs(data.x - x)), np.max(np.abs(data.y - y)))
        ),
        "released_train_mse": per_attribute(train_mse),
        "released_train_mse_mean": float(np.mean(train_mse)),
        "cv": {
            "folds": folds,
            "seed": seed,
            **with_mean("paper_recipe_mse", "mean", paper),
            **with_mean("quadratic_ridge_mse", "quadratic_ridge_mean", ridge),
        },
        # How sure each value is: split-conformal intervals on the same folds; their
        # width is the same for every material, so the median width is 2 q.
        "intervals": {
            "level": intervals.level,
            **with_mean("coverage", "coverage_mean", per_attribute(intervals.coverage.tolist())),
            **with_mean(
                "median_width",
                "median_width_mean",
                per_attribute((2 * intervals.half_width).tolist()),
            ),
        },
    }


def _print_table(report: dict[str, Any]) -> None:
    cv = report["cv"]
    print(
        f"MOS recomputed from {report['n_questionnaires']} of "
        f"{report['n_questionnaires_read']} questionnaires: {report['n_stimuli']} stimuli "
        f"({report['n_stimuli_dropped']} dropped); max |diff| vs _final_ans_mtx.mat = "
        f"{report['mos_max_abs_diff']:.3g}"
    )
    print(f"training set vs _final_mtx.mat: max |diff| = {report['training_set_max_abs_diff']:.3g}")
    print()
    print_attribute_table(
        [
            ("released train", 15, report["released_train_mse"], report["released_train_mse_mean"]),
            ("CV paper", 14, cv["paper_recipe_mse"], cv["mean"]),
            ("CV quad. ridge", 16, cv["quadratic_ridge_mse"], cv["quadratic_ridge_mean"]),
        ],
        units=["MSE", f"{cv['folds']}-fold MSE", "MSE"],
    )
    print(f"(CV: shuffled KFold, seed {cv['seed']}, same folds for both models)")
    iv = report["intervals"]
    print()
    print_attribute_table(
        [
            ("coverage", 10, iv["coverage"], iv["coverage_mean"]),
            ("median width", 14, iv["median_width"], iv["median_width_mean"]),
        ],
        units=["out of fold", "MOS units"],
    )
    print(
        f"({iv['level']:.0%} prediction intervals for a new study's MOS: split-conformal on "
        "the paper recipe's CV folds; coverage from the other folds' calibration)"
    )


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit functionals ...``."""
    if args.action != "report":
        args.print_help()
        return 2
    if getattr(args, "plots", None) and not getattr(args, "model", None):
        raise InputError("--plots needs --model (the Fig. 14 slices are of analytic models)")
    # Checked before the work and named: numpy's seed rule and the folds' lower bound
    # were a ValueError traceback and an unnamed "folds must be..." after it.
    if args.folds < 2:
        raise InputError(f"--folds {args.folds}: need at least 2 folds")
    if not 0 <= args.seed <= MAX_SEED:
        raise InputError(f"--seed {args.seed}: must be within 0..{MAX_SEED}")
    if getattr(args, "model", None):  # functionals of an analytic model's parameters
        from . import analytic_report

        return _naming_folds(args, lambda: analytic_report.run(args))
    report = _naming_folds(args, lambda: build_report(folds=args.folds, seed=args.seed))
    if args.json:
        print_json(report)
    else:
        _print_table(report)
    return 0


def _naming_folds(args: argparse.Namespace, work: Callable[[], _T]) -> _T:
    """``work()``, with survey's "folds must be in 2..N" (more folds than stimuli, known
    once the data are read) naming ``--folds``."""
    try:
        return work()
    except InputError as exc:
        if str(exc).startswith("folds must be"):
            raise InputError(f"--folds {args.folds}: {exc}") from None
        raise


def register(subparsers: Any) -> None:
    """Add the ``functionals`` subcommand."""
    parser = subparsers.add_parser(
        "functionals",
        help="check the perceptual functionals against the study data",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    # Required, as in `space` and `datasets`: no ACTION is a one-line error, not the help.
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    report = actions.add_parser(
        "report",
        help="MOS reproduction, released training MSE and cross-validated MSE",
        description="Recompute the study's scores and measure the functionals' errors.",
    )
    report.add_argument("--json", action="store_true", help="print the report as JSON")
    report.add_argument(
        "--folds",
        type=int,
        default=survey.DEFAULT_FOLDS,
        help=f"cross-validation folds ({survey.DEFAULT_FOLDS})",
    )
    report.add_argument("--seed", type=int, default=0, help="fold shuffling seed (0)")
    report.add_argument(
        "--model",
        choices=("beckmann", "ggx"),
        help="functionals of this analytic model's fitted parameters, beside the PCA ones",
    )
    report.add_argument(
        "--plots",
        metavar="DIR",
        help="with --model: write the Fig. 14 slices (PNG) to DIR (created if missing)",
    )
    report.add_argument("--force", action="store_true", help="overwrite existing plots")
    parser.set_defaults(func=run, action=None, print_help=parser.print_help)
