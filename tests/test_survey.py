"""Tests of brdfedit.survey (MOS from the raw study, training set, CV) and the report CLI."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from brdfedit import cli, config, functionals, survey
from brdfedit.errors import DatasetError, InputError
from brdfedit.functionals import ATTRIBUTES


@pytest.fixture(scope="module")
def mos() -> survey.MOS:
    return survey.compute_mos()


def released_ans() -> tuple[list[str], np.ndarray]:
    struct = scipy.io.loadmat(config.serrano_dir() / "_final_ans_mtx.mat")["ans_mtx"]
    names = [str(n[0][0]) for n in struct["names"][0, 0]]
    return names, np.asarray(struct["values"][0, 0], dtype=np.float64)


def test_mos_matches_released_matrix(mos: survey.MOS) -> None:
    names, values = released_ans()
    assert list(mos.keys) == names
    assert mos.scores.shape == values.shape == (346, 14)
    assert np.max(np.abs(mos.scores - values)) <= 1e-9
    assert mos.n_questionnaires == 302
    assert mos.n_questionnaires_read == len(list((config.serrano_dir() / "survey").glob("*.json")))
    assert len(mos.names) + len(mos.dropped) == len(
        (config.serrano_dir() / "names.txt").read_text().split()
    )
    assert np.all(mos.n_raters >= survey.MIN_RATERS)
    assert np.all((mos.scores >= 0) & (mos.scores <= 1))
    # The loader used by the CLI reads the same file.
    keys, loaded = survey.load_reference_mos()
    assert list(keys) == names
    np.testing.assert_array_equal(loaded, values)


def test_mos_order_follows_names_txt(mos: survey.MOS) -> None:
    order = (config.serrano_dir() / "names.txt").read_text().split()
    positions = [order.index(n) for n in mos.names]
    assert positions == sorted(positions)
    assert survey.stimulus_key("alum-bronze_5PCs.png") == "i_alumbronze_5PCs"
    assert survey.stimulus_key("a b/c-d.png") == "i_abcd"


def test_control_quirk_matters(mos: survey.MOS) -> None:
    intended = survey.compute_mos(control_attributes=survey.CONTROL_ATTRIBUTES_INTENDED)
    assert intended.n_questionnaires < mos.n_questionnaires
    # Counted independently: a questionnaire kept by the quirky test but dropped by the
    # intended one rated the control's refstrng >= 4.
    questionnaires = survey.read_questionnaires()
    col = ATTRIBUTES.index("refstrng")
    extra = sum(
        1
        for q in questionnaires
        if q.passes_control()
        and any(
            q.ratings[i, col] >= survey.CONTROL_THRESHOLD
            for i, image in enumerate(q.images)
            if image == survey.CONTROL_IMAGE
        )
    )
    assert mos.n_questionnaires - intended.n_questionnaires == extra > 0
    assert all(survey.CONTROL_IMAGE in q.images for q in questionnaires)
    with pytest.raises(InputError):
        survey.compute_mos(control_attributes=("shiny",))


def test_outlier_rule_on_a_stimulus(mos: survey.MOS) -> None:
    # Recompute one stimulus from the parsed questionnaires with MATLAB's prctile
    # written out (sorted sample i at percentile 100 (i - 0.5) / n, linear in between).
    name = mos.names[int(np.argmax(mos.n_raters))]
    rows = np.array(
        [
            q.ratings[i]
            for q in survey.read_questionnaires()
            if q.passes_control()
            for i, image in enumerate(q.images)
            if image == name
        ],
        dtype=float,
    )
    assert len(rows) == mos.n_raters[mos.names.index(name)]
    n = len(rows)

    def prctile(col: np.ndarray, p: float) -> float:
        s = np.sort(col)
        pos = np.clip(p / 100 * n + 0.5, 1, n)  # 1-based position
        lo = int(np.floor(pos))
        hi = min(lo + 1, n)
        return float(s[lo - 1] + (pos - lo) * (s[hi - 1] - s[lo - 1]))

    expected = []
    for j in range(14):
        col = rows[:, j]
        q1, q3 = prctile(col, 25), prctile(col, 75)
        iqr = q3 - q1
        kept = col[(col >= q1 - 1.5 * iqr) & (col <= q3 + 1.5 * iqr)]
        expected.append((kept.mean() - 1) / 4)
    np.testing.assert_allclose(mos.scores[mos.names.index(name)], expected, rtol=0, atol=1e-12)


def test_training_set_equals_final_mtx() -> None:
    data = survey.training_set()
    mtx = scipy.io.loadmat(config.serrano_dir() / "_final_mtx.mat")["MTX"]
    assert mtx.shape == (346, 19)
    assert np.max(np.abs(data.x - mtx[:, 14:])) <= 1e-12
    assert np.max(np.abs(data.y - mtx[:, :14])) <= 1e-9
    x, y = survey.load_final_mtx()
    np.testing.assert_array_equal(x, mtx[:, 14:])
    np.testing.assert_array_equal(y, mtx[:, :14])
    assert survey.input_file("alum-bronze_5PCs.png").name == "alum-bronze _5PCs.mat"
    assert survey.input_file("007.png").name == "007.mat"


def test_kfold_splits_partition() -> None:
    splits = survey.kfold_splits(346, 10, seed=0)
    assert len(splits) == 10
    tests = np.concatenate([te for _, te in splits])
    np.testing.assert_array_equal(np.sort(tests), np.arange(346))
    for train, test in splits:
        assert len(np.intersect1d(train, test)) == 0
        assert len(train) + len(test) == 346
    again = survey.kfold_splits(346, 10, seed=0)
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(splits, again, strict=True))
    other = survey.kfold_splits(346, 10, seed=1)
    assert not np.array_equal(splits[0][1], other[0][1])
    with pytest.raises(InputError):
        survey.kfold_splits(346, 1)


def test_cross_validate() -> None:
    data = survey.training_set()
    paper = survey.cross_validate(10, 0)
    assert list(paper) == list(ATTRIBUTES)
    values = np.array(list(paper.values()))
    assert np.all(np.isfinite(values))
    # Held-out error: above the released networks' training error on average, and well
    # below predicting every stimulus by the mean score.
    released = functionals.load_released()
    train_mse = np.mean((released.evaluate(data.x) - data.y) ** 2, axis=0)
    assert values.mean() > train_mse.mean()
    ratio = values / np.var(data.y, axis=0)
    assert np.all(ratio < 1.0) and ratio.mean() < 0.6, ratio
    assert survey.cross_validate(10, 0) == paper  # deterministic

    class MeanModel:
        def __init__(self, y: np.ndarray) -> None:
            self.mean = y.mean(axis=0)

        def evaluate(self, x: np.ndarray) -> np.ndarray:
            return np.tile(self.mean, (len(x), 1))

    # Same folds, another model: the pooled held-out error of the training-fold mean
    # equals the independent formula sum over folds of the squared errors / n.
    baseline = survey.cross_validate(10, 0, fit=lambda x, y: MeanModel(y), data=data)
    sq = np.zeros(14)
    for train, test in survey.kfold_splits(len(data.x), 10, 0):
        sq += np.sum((data.y[test] - data.y[train].mean(axis=0)) ** 2, axis=0)
    np.testing.assert_allclose(list(baseline.values()), sq / len(data.x), rtol=1e-12)


def test_bad_survey_folder(tmp_path: Path) -> None:
    src = config.serrano_dir()
    dst = tmp_path / "serrano2016"
    dst.mkdir()
    for name in ("attributes.txt", "names.txt"):
        shutil.copy(src / name, dst / name)
    with pytest.raises(DatasetError, match="survey"):
        survey.compute_mos(tmp_path)
    (dst / "survey").mkdir()
    (dst / "survey" / "x.json").write_text("{not json")
    with pytest.raises(DatasetError, match=r"x\.json"):
        survey.compute_mos(tmp_path)


def test_cli_report_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["functionals", "report", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["mos_max_abs_diff"] <= 1e-9
    assert report["n_questionnaires"] == 302
    assert report["n_stimuli"] == 346
    assert list(report["released_train_mse"]) == list(ATTRIBUTES)
    assert round(report["released_train_mse_mean"], 4) == 0.0172
    cv = report["cv"]
    assert cv["folds"] == 10 and cv["seed"] == 0
    assert cv["paper_recipe_mse"] == survey.cross_validate(10, 0)
    assert cv["mean"] == pytest.approx(np.mean(list(cv["paper_recipe_mse"].values())))
    assert list(cv["quadratic_ridge_mse"]) == list(ATTRIBUTES)
    # Issue 20: 90 % intervals calibrated out of fold (0.88-0.92 for every attribute).
    intervals = report["intervals"]
    assert intervals["level"] == 0.9
    assert list(intervals["coverage"]) == list(ATTRIBUTES)
    assert all(0.88 <= v <= 0.92 for v in intervals["coverage"].values()), intervals
    # A 90 % interval of errors with RMSE √MSE is about 2 · 1.645 · RMSE wide.
    for key, width in intervals["median_width"].items():
        rmse = np.sqrt(cv["paper_recipe_mse"][key])
        assert 2.0 * 1.2 * rmse < width < 2.0 * 2.2 * rmse, key


def test_cli_table_and_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert cli.main(["functionals", "report", "--folds", "5"]) == 0
    out = capsys.readouterr().out
    assert "Sharpness of reflections" in out and "5-fold" in out
    assert "coverage" in out and "prediction intervals" in out
    try:
        assert cli.main(["--datasets", str(tmp_path), "functionals", "report"]) == 2
    finally:
        config.set_datasets_dir(None)
    err = capsys.readouterr().err.strip()
    assert err.startswith("brdfedit: error:") and "\n" not in err
    with pytest.raises(SystemExit) as exc:
        cli.main(["functionals", "report", "--help"])
    assert exc.value.code == 0
