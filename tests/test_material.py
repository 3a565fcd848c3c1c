"""The Material API: open, attributes, edits, colour, history, save."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from brdfedit import merl, nbrdf
from brdfedit.errors import InputError, MerlFormatError
from brdfedit.hull import load_hull
from brdfedit.material import Material
from brdfedit.space import load_space, rgb_to_lab


@pytest.fixture(scope="module")
def preset_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mat") / "bmp2.binary"
    merl.write(path, nbrdf.preset("blue-metallic-paint2"))
    return path


@pytest.fixture()
def material(preset_file: Path) -> Material:
    return Material.open(preset_file, space=load_space())


def test_open_preset_by_name_equals_open_file(preset_file: Path) -> None:
    a = Material.open("blue-metallic-paint2")
    b = Material.open(preset_file)
    assert np.array_equal(a.lab, b.lab)
    assert a.name == "blue-metallic-paint2" and b.name == "bmp2"


def test_open_rejects_unknown(tmp_path: Path) -> None:
    with pytest.raises(MerlFormatError, match="neither"):
        Material.open("no-such-material")
    bad = tmp_path / "x.binary"
    bad.write_bytes(b"not a merl file")
    with pytest.raises(MerlFormatError, match=str(bad)):
        Material.open(bad)


def test_attributes_in_unit_range_for_merl_materials() -> None:
    m = Material.open("gray-plastic")
    values = m.attributes()
    assert len(values) == 14
    assert all(0.0 <= v <= 1.0 for v in values.values())
    raw = m.attributes_raw()
    assert set(raw) == set(values)


def test_edit_reaches_target_inside_hull_and_survives_save(
    material: Material, tmp_path: Path
) -> None:
    result = material.edit({"metallic": 0.3})
    assert result.inside_hull
    # The solver tests show metallic = 0.3 is reachable from here: it must be reached.
    assert result.reached["metallic"], result.message
    assert abs(material.attributes()["metallic"] - 0.3) <= 0.01
    assert bool(load_hull().contains(material.x))
    out = material.save(tmp_path / "edited.binary")
    again = Material.open(out)
    a, b = material.attributes(), again.attributes()
    assert max(abs(a[k] - b[k]) for k in a) <= 0.01
    assert not material.dirty


def test_hold_keeps_attribute(material: Material) -> None:
    before = material.attributes()
    material.edit({"glossy": before["glossy"] - 0.2}, hold=["bright"])
    after = material.attributes()
    assert after["glossy"] < before["glossy"] - 0.1
    assert abs(after["bright"] - before["bright"]) <= 0.01


def test_relative_edit(material: Material) -> None:
    before = material.attributes()["glossy"]
    material.edit({"glossy": -0.1}, relative=True)
    assert abs(material.attributes()["glossy"] - (before - 0.1)) <= 0.01


def test_bad_edits_are_input_errors(material: Material) -> None:
    with pytest.raises(InputError):
        material.edit({"metallic": 1.5})
    with pytest.raises(InputError):
        material.edit({"shiny": 0.5})
    with pytest.raises(InputError):
        material.edit({"glossy": 0.5}, hold=["glossy"])
    assert material.history_index == 0  # nothing was pushed


def test_undo_redo_walks_history(material: Material) -> None:
    start = material.lab
    material.edit({"rough": 0.8})
    edited = material.lab
    assert material.can_undo and material.dirty
    assert material.undo()
    assert np.array_equal(material.lab, start)
    assert not material.dirty
    assert material.redo()
    assert np.array_equal(material.lab, edited)
    assert not material.redo()
    material.undo()
    material.shift_ab(5.0, 0.0)  # a new edit drops the redo branch
    assert not material.can_redo
    assert len(material.history) == 2


def test_unedited_material_saves_its_source_exactly(material: Material, tmp_path: Path) -> None:
    out = material.save(tmp_path / "same.binary")
    assert out.read_bytes() == Path(material.source.path or "").read_bytes()


def test_save_never_overwrites_silently(material: Material, tmp_path: Path) -> None:
    target = tmp_path / "exists.binary"
    target.write_bytes(b"keep me")
    with pytest.raises(InputError, match="exists"):
        material.save(target)
    assert target.read_bytes() == b"keep me"
    material.save(target, overwrite=True)
    assert merl.read(target).n_valid > 0


def test_colour_is_cielab_of_albedo(material: Material) -> None:
    albedo = material.albedo()
    assert albedo.shape == (3,) and np.all(albedo > 0) and np.all(albedo < 1)
    # blue-metallic-paint2 is blue: b* < 0 and B the largest channel.
    lab = material.colour()
    # CIE 1976 L*a*b* written out here: sRGB primaries, D65 white (x, y) = (0.3127, 0.329).
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    white = np.array([0.3127 / 0.329, 1.0, (1 - 0.3127 - 0.329) / 0.329])
    t = (m @ albedo) / white
    d = 6 / 29
    f = np.where(t > d**3, np.cbrt(t), t / (3 * d * d) + 4 / 29)
    expected = [116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])]
    np.testing.assert_allclose(lab, expected, atol=0.05)
    # The authors' Lab-like transform of the space agrees closely (its constants differ).
    np.testing.assert_allclose(lab, rgb_to_lab(albedo), atol=0.1)
    assert lab[2] < -5 and albedo[2] == albedo.max()


def test_swatch_is_the_srgb_encoded_albedo(material: Material) -> None:
    albedo = np.clip(material.albedo(), 0.0, 1.0)
    # IEC 61966-2-1's encoding, written out here.
    expected = np.where(albedo <= 0.0031308, 12.92 * albedo, 1.055 * albedo ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(material.swatch_srgb(), expected, atol=1e-6)


def test_albedo_follows_every_state_and_cannot_be_changed_by_callers(material: Material) -> None:
    """The albedo is remembered per state: it must never outlive its state."""

    def fresh() -> np.ndarray:
        # The space's own estimate at the current coordinates, computed anew.
        return material.space.albedo(material.lab, material.projection, material.residual_weight)

    first = material.albedo()
    kept = first.copy()
    first[:] = -1.0  # a caller scribbling on the result does not reach the memo
    np.testing.assert_array_equal(material.albedo(), kept)
    np.testing.assert_array_equal(kept, fresh())
    material.shift_ab(0.0, -10.0)
    shifted = material.albedo()
    np.testing.assert_array_equal(shifted, fresh())
    assert not np.allclose(shifted, kept)
    material.undo()
    np.testing.assert_array_equal(material.albedo(), fresh())
    assert not np.array_equal(material.albedo(), shifted)


@pytest.mark.parametrize("da, db", [(10.0, 0.0), (-8.0, 0.0), (0.0, 10.0), (0.0, -10.0)])
def test_shift_ab_moves_colour_as_named(material: Material, da: float, db: float) -> None:
    before_colour = material.colour()
    before_attrs = material.attributes()
    before_l = material.lab[:, 0]
    got = material.shift_ab(da, db)
    change = material.colour() - before_colour
    assert np.allclose(change[1:], [da, db], atol=0.1)
    assert np.allclose(got, [da, db], atol=0.1)
    assert np.array_equal(material.lab[:, 0], before_l)  # L untouched
    after = material.attributes()
    assert max(abs(after[k] - before_attrs[k]) for k in after) < 1e-12


def test_save_writes_the_checked_table_reconstructed_once(
    material: Material, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[int] = []
    reconstruct = material.space.reconstruct_entries

    def counted(*args: object, **kwargs: object) -> np.ndarray:
        if kwargs.get("index") is None and (len(args) < 4 or args[3] is None):
            calls.append(1)  # a full reconstruction, not the albedo's subsample
        return reconstruct(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(material.space, "reconstruct_entries", counted)
    material.shift_ab(6.0, -4.0)
    assert calls == [1]  # the colour edit's read-back check
    out = material.save(tmp_path / "shifted.binary")
    assert calls == [1]  # that state was checked: saved without another reconstruction
    np.testing.assert_array_equal(merl.read(out).stored, material.to_merl().stored)
    material.edit({"metallic": material.attributes()["metallic"] + 0.05})
    calls.clear()
    out = material.save(tmp_path / "edited.binary")
    assert calls == [1]  # an attribute edit is checked on save, and rebuilt by that once
    np.testing.assert_array_equal(merl.read(out).stored, material.to_merl().stored)


def test_chroma_zero_is_grey_and_one_is_identity(material: Material) -> None:
    lab = material.lab
    material.set_chroma(1.0)
    assert np.array_equal(material.lab, lab)
    material.set_chroma(0.0)
    colour = material.colour()
    assert abs(colour[1]) < 1.0 and abs(colour[2]) < 1.0
    material.undo()
    material.set_chroma(1.5)
    c = material.colour()
    assert np.hypot(c[1], c[2]) > np.hypot(*rgb_to_lab(material.albedo(lab))[1:])


def test_jump_to_outside_point_is_clamped(material: Material) -> None:
    hull = load_hull()
    far = hull.vertices.mean(axis=0) + 10.0
    inside = material.jump_to(far)
    assert not inside
    assert bool(hull.contains(material.x, tol=1e-9))


def test_history_round_trip_through_json(material: Material) -> None:
    material.edit({"matte": 0.7})
    material.shift_ab(3.0, -2.0)
    data = json.loads(json.dumps(material.history_dict()))
    fresh = Material(source=material.source, name="restored", space=material.space)
    fresh.restore_history(data)
    assert np.array_equal(fresh.lab, material.lab)
    assert [e.label for e in fresh.history] == [e.label for e in material.history]
    with pytest.raises(InputError):
        fresh.restore_history({"entries": [], "index": 0})


def test_rgb_table_matches_saved_table(material: Material) -> None:
    material.edit({"bright": 0.2})
    display = material.rgb_table()
    saved = material.to_merl().rgb
    m = material.space.mask
    scale = saved[:, m] + 1e-3 / material.space.weights
    assert np.all(np.abs(display[:, m] - saved[:, m]) <= 4e-6 * scale)


@pytest.mark.parametrize("name", ["gray-plastic", "red-fabric", "white-paint"])
@pytest.mark.parametrize("da, db", [(-10.0, 0.0), (0.0, 10.0), (10.0, -10.0)])
def test_shift_ab_on_other_materials(name: str, da: float, db: float) -> None:
    # Materials whose components respond to a and b with mixed signs.
    m = Material.open(name)
    before = m.colour()
    m.shift_ab(da, db)
    assert np.allclose((m.colour() - before)[1:], [da, db], atol=0.1)
