"""The collection's points in the feasible set of an edit (DESIGN §5.1):
conv(MERL points ∪ {x_source} ∪ the collection's points).

The expectations come from scipy's Qhull run here on the stacked points, and from the
coordinates the space gives each generated file (a preset scaled by 0.05 and by 4:
both measured outside the MERL hull, by about 0.12 and 0.74 in x).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from brdfedit import collection, config, gamut, hull, merl, nbrdf
from brdfedit.material import Material
from brdfedit.space import load_space
from cli_helpers import run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("outside")
    table = nbrdf.decode(config.merl_nbrdf_dir() / "alum-bronze.h5")
    out = {}
    for name, factor in (("dim", 0.05), ("bright", 4.0)):
        out[name] = folder / f"{name}.binary"
        merl.write(out[name], merl.MerlBRDF.from_rgb(table.rgb * factor))
    return out


def x_of(path: Path) -> np.ndarray:
    return np.asarray(load_space().project(merl.read(path)).lab[:, 0] / 100.0)


def test_edit_hull_adds_outside_collection_points() -> None:
    merl_hull = hull.load_hull()
    centre = merl_hull.centre
    far = centre + 1.5 * (merl_hull.vertices[0] - centre)  # outside, beyond a vertex
    near = centre.copy()  # inside: adds nothing
    h = gamut.edit_hull_for(centre, merl_hull, extra=(("far", "near"), np.stack([far, near])))
    assert h.names[-2:] == ("collection:far", "source")
    expected = ConvexHull(np.vstack([merl_hull.points, far[None], centre[None]]))
    assert sorted(h.vertex_indices.tolist()) == sorted(expected.vertices.tolist())
    assert bool(h.contains(far))
    # No point outside: the MERL hull itself, the same object.
    assert gamut.edit_hull_for(centre, merl_hull, extra=(("near",), near[None])) is merl_hull


def test_edit_of_outside_material_uses_the_collection(
    files: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = x_of(files["bright"])
    merl_hull = hull.load_hull()
    assert gamut.distance_to_hull(merl_hull, p) > 0.1
    source = Material.open(files["dim"])
    assert source.outside_merl_gamut
    target = source.x_source + 0.95 * (p - source.x_source)  # near the collection point
    assert not bool(source.edit_hull.contains(target))  # without a collection: outside

    monkeypatch.setenv(collection.COLLECTION_ENV, str(tmp_path / "coll"))
    status, _, err = run_main("collection", "add", str(files["bright"]), "-q")
    assert status == 0, err
    m = Material.open(files["dim"])
    assert f"collection:{files['bright']}" in m.edit_hull.names
    assert bool(m.edit_hull.contains(p))
    assert m.jump_to(target)  # inside the feasible set now, reached exactly
    assert np.allclose(m.x, target, atol=1e-12)

    status, out, err = run_main("info", str(files["dim"]), "--json")
    assert status == 0, err
    feasible = json.loads(out)["feasible_set"]
    assert feasible["merl"] == merl_hull.points.shape[0]
    assert feasible["collection"] == [str(files["bright"])]
    assert feasible["source"] is True
    assert feasible["vertices"]["collection"] == [str(files["bright"])]
    assert feasible["vertices"]["source"] is True

    # A changed file is marked and no longer spans anything.
    files["bright"].touch()
    status, out, err = run_main("info", str(files["dim"]), "--json")
    assert json.loads(out)["feasible_set"]["collection"] == []
