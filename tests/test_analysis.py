"""Tests of :mod:`brdfedit.analysis` (issue 9, point 6).

Independent expectations: the correlations are recomputed with ``np.corrcoef`` on the
authors' released scores ``_final_ans_mtx.mat`` (not the scores we rebuild from the raw
survey), p-values from the t distribution, Spearman as Pearson of ranks; the agreement
of one material from the raw questionnaires read here with ``json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from scipy import stats

from brdfedit import analysis as A
from brdfedit import config, functionals, hull, survey
from brdfedit.errors import InputError
from brdfedit.functionals import ATTRIBUTES

N_ATTR = len(ATTRIBUTES)


@pytest.fixture(scope="module")
def mos_corr() -> A.Correlation:
    return A.correlation("mos")


def _released_mos() -> np.ndarray:
    data = scipy.io.loadmat(config.serrano_dir() / "_final_ans_mtx.mat")
    return np.asarray(data["ans_mtx"]["values"][0, 0], dtype=float)


def test_correlation_matrix_matches_numpy(mos_corr: A.Correlation) -> None:
    r = mos_corr.pearson
    assert mos_corr.n == 346 and r.shape == (N_ATTR, N_ATTR)
    assert np.array_equal(r, r.T) and np.all(np.diag(r) == 1.0)
    scores = _released_mos()
    assert scores.shape == (346, N_ATTR)
    assert np.allclose(r, np.corrcoef(scores, rowvar=False), atol=1e-12)
    # p-values: two-sided t test of r with n − 2 degrees of freedom.
    n = scores.shape[0]
    off = ~np.eye(N_ATTR, dtype=bool)
    t = r[off] * np.sqrt((n - 2) / (1 - r[off] ** 2))
    assert np.allclose(
        mos_corr.pearson_p[off], 2 * stats.t.sf(np.abs(t), n - 2), rtol=1e-6, atol=1e-300
    )
    # Spearman: Pearson of the ranks.
    ranks = np.apply_along_axis(stats.rankdata, 0, scores)
    assert np.allclose(mos_corr.spearman, np.corrcoef(ranks, rowvar=False), atol=1e-12)
    # The paper's reading of Fig. 8.
    i = ATTRIBUTES.index
    assert r[i("glossy"), i("refsharp")] > 0.8 and r[i("glossy"), i("refstrng")] > 0.8
    assert r[i("matte"), i("glossy")] < -0.8 and r[i("hard"), i("soft")] < -0.8
    assert r[i("rough"), i("refsharp")] < -0.7
    assert mos_corr.same_trend() > 0.9  # "Spearman gave the same trends"


def test_shading_classes(mos_corr: A.Correlation) -> None:
    assert A.shading_class(0.9, 0.2) == ("none", 0)
    assert A.shading_class(0.75, 0.01) == ("positive", 2)
    assert A.shading_class(-0.81, 0.01) == ("negative", 3)
    assert A.shading_class(0.7, 0.01) == ("positive", 1)
    assert A.shading_class(0.2, 0.05) == ("positive", 1)
    classes = mos_corr.classes()
    for i in range(N_ATTR):
        for j in range(N_ATTR):
            sign, strength = A.shading_class(mos_corr.pearson[i, j], mos_corr.pearson_p[i, j])
            assert classes[i][j] == (sign if strength == 0 else f"{sign}-{strength}")
            assert classes[i][j] == classes[j][i]
    data = mos_corr.to_dict()
    assert data["population"] == "mos" and data["n"] == 346


def test_correlation_of_the_functionals() -> None:
    result = A.correlation("functionals")
    assert result.n == 400 and result.population == "functionals"
    folder = config.serrano_dir() / "projections_Lab"
    names = (config.serrano_dir() / "names.txt").read_text().split()
    x = []
    for name in names:
        stem = name[: -len(".png")]
        stem = stem.replace("_5PCs", " _5PCs")
        x.append(np.asarray(scipy.io.loadmat(folder / f"{stem}.mat")["L"], float).ravel() / 100)
    values = hull.load_normalisation().normalise(functionals.load_released().evaluate(np.stack(x)))
    assert np.allclose(result.pearson, np.corrcoef(values, rowvar=False), atol=1e-12)
    with pytest.raises(InputError):
        A.correlation("everyone")


def _raw_agreement(material: str, attribute: str) -> tuple[float, float]:
    """Mean and variance of one material's kept ratings, from the raw JSON files."""
    image = f"{material}_5PCs.png"
    control = "blue-fabric_5PCs.png"
    ratings = []
    for path in sorted((config.serrano_dir() / "survey").glob("*.json")):
        data = json.loads(path.read_text())
        entries = [v for v in data.values() if isinstance(v, dict) and "image" in v]
        rejected = any(
            int(e["answers"][a]) >= 4
            for e in entries
            if e["image"] == control
            for a in ("glossy", "metallic", "refsharp")
        )
        if rejected:
            continue
        ratings += [int(e["answers"][attribute]) for e in entries if e["image"] == image]
    r = np.array(ratings, float)
    q1, q3 = np.percentile(r, [25, 75], method="hazen")
    iqr = q3 - q1
    kept = (r[(r >= q1 - 1.5 * iqr) & (r <= q3 + 1.5 * iqr)] - 1) / 4
    return float(kept.mean()), float(kept.var())


def test_cluster_agreement_from_the_raw_survey() -> None:
    stats_ = A.cluster_agreement(["metallic", "fabric"])
    metallic = stats_["metallic"]
    assert "aluminium" in metallic.materials and "chrome" in metallic.materials
    assert all(A.cluster_of(m) == "fabric" for m in stats_["fabric"].materials)
    assert A.cluster_of("blue-metallic-paint2") == "metallic-paint"
    assert A.cluster_of("specular-red-phenolic_5PCs.png") == "phenolic"
    assert A.cluster_of("white-marble") is None
    row = metallic.materials.index("aluminium")
    for attribute in ("metallic", "glossy", "rubber"):
        col = ATTRIBUTES.index(attribute)
        mean, var = _raw_agreement("aluminium", attribute)
        assert metallic.mean_scores[row, col] == pytest.approx(mean, abs=1e-12)
        assert metallic.agreement[row, col] == pytest.approx(var, abs=1e-12)
    # Mean scores are the released MOS rows of these materials.
    keys, values = survey.load_reference_mos()
    released = values[keys.index("i_aluminium_5PCs")]
    assert np.allclose(metallic.mean_scores[row], released, atol=1e-12)
    # The paper: metallic-like, glossy, refstrng and refsharp high for metals, low for fabric.
    boxes_m = metallic.to_dict()["mean_score"]
    boxes_f = stats_["fabric"].to_dict()["mean_score"]
    for attribute in ("metallic", "glossy", "refstrng", "refsharp"):
        assert boxes_m[attribute]["median"] > 0.7 > 0.3 > boxes_f[attribute]["median"]
    # Agreement (variance of ratings on the 0..1 scale) is low, as the paper reports.
    assert float(metallic.agreement.mean()) < 0.1
    with pytest.raises(InputError):
        A.cluster_agreement(["wood"])


def test_slices_are_functional_values_on_the_grid() -> None:
    result = A.slices(["metallic", "rubber"], resolution=9)
    assert result.values["metallic"]["low"].shape == (9, 9)
    level = np.array(result.levels["high"])
    x = np.array([result.x1[3], result.x2[5], *level])
    direct = hull.load_normalisation().normalise(functionals.load_released().evaluate(x))
    assert result.values["rubber"]["high"][5, 3] == pytest.approx(
        direct[ATTRIBUTES.index("rubber")]
    )
    _, inputs = A.functional_population()
    assert np.allclose(level, np.percentile(inputs[:, 2:], 90, axis=0))
    assert result.x1[0] == pytest.approx(inputs[:, 0].min())
    with pytest.raises(InputError):
        A.slices(["shiny"])


def test_plots_are_written(mos_corr: A.Correlation, tmp_path: Path) -> None:
    from PIL import Image

    path = A.plot_correlation(mos_corr, tmp_path / "c.png")
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] > 300
    A.plot_slices(A.slices(resolution=5), tmp_path / "s.png")
    A.plot_clusters(A.cluster_agreement(["acrylic"])["acrylic"], tmp_path / "k.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.png", "k.png", "s.png"]


def test_missing_matplotlib_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(InputError, match=r"brdfedit\[plots\]"):
        A._pyplot()
