"""Tests of :mod:`brdfedit.compare` (issue 9, points 1–2).

Independent expectations: the global metrics are recomputed here with explicit loops
over channels and ``np.average`` weights on small synthetic tables, and on real
materials straight from the MERL tables (the physical values on the grid entries with
both reference cosines > 0, weights from the closed-form cosines of the bin reference
angles), not through the space's reconstruction.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from brdfedit import compare as C
from brdfedit import hull, merl, nbrdf
from brdfedit.errors import InputError
from brdfedit.functionals import ATTRIBUTES
from brdfedit.material import Material
from brdfedit.space import load_space

FABRIC, METAL, PAINT = "blue-fabric", "chrome", "blue-metallic-paint2"


@pytest.fixture(scope="module")
def materials() -> dict[str, Material]:
    space = load_space()
    return {n: Material(source=nbrdf.preset(n), name=n, space=space) for n in (FABRIC, METAL)}


def _reference_metrics(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """RMSE, cosine-weighted RMSE, cube-root metric: per channel, then the channel mean."""
    rmse, cw, cube = [], [], []
    for c in range(a.shape[0]):
        d = a[c] - b[c]
        rmse.append(np.sqrt(np.sum(d * d) / d.size))
        cw.append(np.sqrt(np.average(d * d, weights=w)))
        cube.append(np.sqrt(np.average((a[c] ** (1 / 3) - b[c] ** (1 / 3)) ** 2, weights=w)))
    return float(np.mean(rmse)), float(np.mean(cw)), float(np.mean(cube))


def test_global_metrics_match_numpy_on_synthetic_tables() -> None:
    rng = np.random.default_rng(7)
    a = rng.gamma(0.5, 2.0, size=(3, 200))
    b = rng.gamma(0.5, 2.0, size=(3, 200))
    w = rng.uniform(0.01, 1.0, size=200)
    valid = rng.random(200) > 0.2
    got = C.global_metrics(a, b, w, valid)
    expected = _reference_metrics(a[:, valid], b[:, valid], w[valid])
    for key, value in zip(("rmse", "cosine_weighted_rmse", "cube_root"), expected, strict=True):
        assert np.mean(got[key]) == pytest.approx(value, rel=1e-12)
    # A constant difference δ gives RMSE δ whatever the weights.
    same = C.global_metrics(a, a + 0.25, w)
    assert same["rmse"] == pytest.approx([0.25] * 3)
    assert same["cosine_weighted_rmse"] == pytest.approx([0.25] * 3)
    with pytest.raises(InputError):
        C.global_metrics(a, b, w, np.zeros(200, bool))
    with pytest.raises(InputError):
        C.global_metrics(a, b[:, :10], w)


def test_compare_self_is_zero(materials: dict[str, Material]) -> None:
    m = materials[FABRIC]
    result = C.compare(m, m)
    assert all(v == 0.0 for v in result.attribute_distance.values())
    assert set(result.attribute_distance) == set(ATTRIBUTES)
    assert result.attribute_space_distance == 0.0
    assert result.rmse == result.cosine_weighted_rmse == result.cube_root == 0.0
    assert result.delta_e2000 == pytest.approx(0.0, abs=1e-12)


def test_compare_is_symmetric_and_matches_the_tables(materials: dict[str, Material]) -> None:
    a, b = materials[FABRIC], materials[METAL]
    ab, ba = C.compare(a, b), C.compare(b, a)
    assert ab.attribute_distance == pytest.approx(ba.attribute_distance, abs=0)
    for key in ("attribute_space_distance", "rmse", "cosine_weighted_rmse", "cube_root"):
        assert getattr(ab, key) == pytest.approx(getattr(ba, key), rel=1e-12)
    assert ab.delta_e2000 == pytest.approx(ba.delta_e2000, rel=1e-9)
    # Attribute distances from the materials' own attributes.
    att_a, att_b = a.attributes(), b.attributes()
    diffs = np.array([att_a[k] - att_b[k] for k in ATTRIBUTES])
    assert ab.attribute_space_distance == pytest.approx(np.linalg.norm(diffs), rel=1e-12)
    assert ab.attribute_distance["glossy"] == pytest.approx(abs(diffs[ATTRIBUTES.index("glossy")]))
    # The global metrics straight from the two MERL tables (both fully measured presets).
    cos_i_cos_o = merl.cosine_weights()
    mask = cos_i_cos_o > 0
    rho_a = a.source.rgb[:, mask]
    rho_b = b.source.rgb[:, mask]
    expected = _reference_metrics(rho_a, rho_b, cos_i_cos_o[mask])
    got = (ab.rmse, ab.cosine_weighted_rmse, ab.cube_root)
    assert got == pytest.approx(expected, rel=1e-9)
    assert ab.n_entries == int(mask.sum()) == 1_111_432
    # Fabric and chrome differ most in gloss, least in tint (paper: reftint is separate).
    assert ab.attribute_distance["glossy"] > 0.8 > ab.attribute_distance["reftint"]
    assert ab.delta_e2000 > 5.0
    data = ab.to_dict()
    assert data["attribute_distance"] == ab.attribute_distance
    assert "cube_root" in data["metric_forms"]


def test_unmeasured_entries_are_left_out(materials: dict[str, Material]) -> None:
    a = materials[FABRIC]
    stored = a.source.stored.copy()
    stored[:, :30] = -1.0  # the first θh bins unmeasured (near the specular peak)
    holes = Material(source=merl.MerlBRDF(stored=stored), name="holes", space=a.space)
    result = C.compare(a, holes)
    mask = merl.cosine_weights() > 0
    kept = mask.copy()
    kept[:30] = False
    assert result.n_entries == int(kept.sum())
    # The remaining entries are equal: every global metric is 0.
    assert result.rmse == pytest.approx(0.0, abs=1e-12)


def test_similar_ranks_a_first_and_respects_by(materials: dict[str, Material]) -> None:
    space = load_space()
    names = (FABRIC, METAL, PAINT, "red-fabric", "steel")
    pool = {n: space.project(nbrdf.preset(n)).lab for n in names}
    ranked = C.similar(materials[FABRIC], pool, top=5, include_self=True)
    assert ranked[0] == (FABRIC, pytest.approx(0.0, abs=1e-12))
    # By default the material itself is left out: the other fabric comes first.
    without = C.similar(materials[FABRIC], pool, top=5)
    assert FABRIC not in dict(without) and without == ranked[1:]
    assert [d for _, d in ranked] == sorted(d for _, d in ranked)
    assert ranked[1][0] == "red-fabric"  # the other fabric
    # Distances are the Euclidean norms over the chosen attributes.
    by = ["glossy", "refstrng"]
    top2 = C.similar(materials[METAL], pool, by=by, top=2, include_self=True)
    assert top2[0][0] == METAL and len(top2) == 2
    att = C.attributes_at(pool["steel"][:, 0] / 100.0)
    mine = C.attributes_at(materials[METAL].x)
    cols = [ATTRIBUTES.index(k) for k in by]
    d_steel = float(np.linalg.norm(att[cols] - mine[cols]))
    assert dict(C.similar(materials[METAL], pool, by=by, top=5))["steel"] == pytest.approx(
        d_steel, rel=1e-12
    )
    for bad in ({"by": ["shiny"]}, {"by": ["glossy", "glossy"]}, {"top": 0}):
        with pytest.raises(InputError):
            C.similar(materials[FABRIC], pool, **bad)  # type: ignore[arg-type]


def test_preset_coordinates_are_cached_projections(materials: dict[str, Material]) -> None:
    coords = C.preset_coordinates()
    assert sorted(coords) == nbrdf.list_materials()
    assert np.array_equal(coords[METAL], materials[METAL].lab)
    # The same points as the MERL hull's (one projection of the presets, one cache).
    names, x = hull.merl_coordinates()
    assert np.array_equal(x[names.index(METAL)], materials[METAL].x)
    ranked = C.similar(materials[METAL], top=3, include_self=True)
    assert ranked[0] == (METAL, pytest.approx(0.0, abs=1e-12))


def test_folder_coordinates_skip_bad_files(tmp_path: Path, materials: dict[str, Material]) -> None:
    merl.write(tmp_path / "mine.binary", materials[FABRIC].source)
    (tmp_path / "broken.binary").write_bytes(b"not a merl file")
    coords, skipped = C.folder_coordinates(tmp_path)
    assert list(coords) == ["mine"] and list(skipped) == ["broken.binary"]
    assert np.array_equal(coords["mine"], materials[FABRIC].lab)
    with pytest.raises(InputError):
        C.folder_coordinates(tmp_path / "nowhere")
    (tmp_path / "mine.binary").unlink()
    with pytest.raises(InputError):
        C.folder_coordinates(tmp_path)


def test_preset_cache_is_written_read_and_refreshed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from brdfedit import config

    space = load_space()
    few = [FABRIC, METAL]
    monkeypatch.setattr(nbrdf, "list_materials", lambda: list(few))
    monkeypatch.setattr(config, "_cache_override", tmp_path)
    stale = tmp_path / "merl-points-0000-0000.json"
    stale.write_text("{}")
    hull._merl_coordinates_cached.cache_clear()
    try:
        coords = C.preset_coordinates()
        (path,) = tmp_path.glob("merl-points-*.json")
        assert not stale.exists()
        for name in few:
            assert np.array_equal(coords[name], space.project(nbrdf.preset(name)).lab)

        # A second call reads the file: nothing is projected (an instance attribute, so
        # the cache key, which hashes the projection code, stays the same).
        def refuse(table: merl.MerlBRDF) -> None:
            raise AssertionError("a preset was projected although cached")

        space.project = refuse  # type: ignore[method-assign]
        hull._merl_coordinates_cached.cache_clear()
        try:
            again = C.preset_coordinates()
        finally:
            del space.project  # back to the class's method
        assert all(np.array_equal(again[n], coords[n]) for n in few)
        # A damaged file is recomputed (and said so in the log).
        path.write_text("{not json")
        hull._merl_coordinates_cached.cache_clear()
        with caplog.at_level("WARNING", logger="brdfedit.hull"):
            fixed = C.preset_coordinates()
        assert "unreadable" in caplog.text
        assert all(np.array_equal(fixed[n], coords[n]) for n in few)
        assert json.loads(path.read_text())["names"] == few
    finally:
        hull._merl_coordinates_cached.cache_clear()
        hull._load_hull_cached.cache_clear()
