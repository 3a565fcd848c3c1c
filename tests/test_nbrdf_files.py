"""Neural-BRDF files (``.h5`` + ``.json``) opened wherever a MERL file is accepted.

The expectations: a pair decodes to the very table the preset of the same weights gives
(bit for bit, the presets' decoder being checked against an independent float64 network
in test_nbrdf.py), ``info`` on it reports the preset's attributes, ``convert`` writes a
file that reads back as that table, and every malformed pair generated here (never
data copied into the repository) is refused with one line naming the file and the fault.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from brdfedit import config, merl, nbrdf
from brdfedit.errors import InputError
from brdfedit.material import Material, open_source
from cli_helpers import one_line, run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")

NAME = "alum-bronze"
SHAPES = [((6, 21), (21,)), ((21, 21), (21,)), ((21, 3), (3,))]


def keras_json(units: tuple[int, ...] = (21, 21, 3), names: tuple[str, ...] = ()) -> dict[str, Any]:
    """A Keras 2.2 ``Sequential`` architecture of Dense layers then a Lambda (our own)."""
    names = names or tuple(f"dense_{i + 1}" for i in range(len(units)))
    acts = ["relu"] * (len(units) - 1) + ["linear"]
    layers: list[dict[str, Any]] = [
        {"class_name": "Dense", "config": {"name": n, "units": u, "activation": a}}
        for n, u, a in zip(names, units, acts, strict=True)
    ]
    layers.append({"class_name": "Lambda", "config": {"name": "lambda_1"}})
    return {"class_name": "Sequential", "config": {"name": "sequential_1", "layers": layers}}


def write_pair(
    path: Path,
    weights: list[tuple[np.ndarray, np.ndarray]],
    arch: dict[str, Any] | None,
    names: tuple[str, ...] = ("dense_1", "dense_2", "dense_3"),
) -> Path:
    """Write a Keras-layout ``.h5`` (``name/name/kernel:0``) and, unless None, its json."""
    with h5py.File(path, "w") as f:
        for name, (kernel, bias) in zip(names, weights, strict=True):
            group = f.create_group(name).create_group(name)
            group["kernel:0"] = kernel
            group["bias:0"] = bias
    if arch is not None:
        path.with_suffix(".json").write_text(json.dumps(arch))
    return path


def preset_weights(name: str = NAME) -> list[tuple[np.ndarray, np.ndarray]]:
    with h5py.File(config.merl_nbrdf_dir() / f"{name}.h5", "r") as f:
        return [
            (np.asarray(f[k][k]["kernel:0"]), np.asarray(f[k][k]["bias:0"]))
            for k in ("dense_1", "dense_2", "dense_3")
        ]


@pytest.fixture(scope="module")
def dataset_h5() -> Path:
    """A published MERL encoding, read in place (nothing copied into the repository)."""
    return config.merl_nbrdf_dir() / f"{NAME}.h5"


@pytest.fixture(scope="module")
def decoded(dataset_h5: Path) -> merl.MerlBRDF:
    """The one decode of the session (later opens of the same file hit the cache)."""
    return nbrdf.decode(dataset_h5)


# ------------------------------------------------------------------- decoding


def test_decode_equals_the_preset_bit_for_bit(decoded: merl.MerlBRDF) -> None:
    preset = nbrdf.preset(NAME)
    assert np.array_equal(decoded.stored, preset.stored)
    assert decoded.n_valid == merl.N_ENTRIES


def test_decode_is_cached_and_read_only(dataset_h5: Path, decoded: merl.MerlBRDF) -> None:
    table, name = open_source(dataset_h5)
    assert table is decoded  # decoded once, not per open
    assert name == NAME
    assert table.path == dataset_h5.absolute()
    assert not table.stored.flags.writeable


def test_a_changed_file_is_decoded_again(tmp_path: Path, decoded: merl.MerlBRDF) -> None:
    weights = preset_weights()
    h5 = write_pair(tmp_path / "m.h5", weights, keras_json())
    first = nbrdf.decode(h5)
    assert np.array_equal(first.stored, decoded.stored)
    # Double the last bias of red: ρ_new = exp(y + 0.5) − 1, a different table.
    weights[2][1][0] += 0.5
    write_pair(h5, weights, keras_json())
    os.utime(h5, ns=(first_ns := h5.stat().st_mtime_ns + 10**9, first_ns))
    second = nbrdf.decode(h5)
    assert second is not first
    expected_red = (np.exp(np.log1p(first.rgb[0]) + 0.5) - 1.0)[first.rgb[0] > 0]
    got = second.rgb[0][first.rgb[0] > 0]
    assert np.allclose(got, expected_red, rtol=1e-4)


def test_layer_names_come_from_the_json(tmp_path: Path, decoded: merl.MerlBRDF) -> None:
    # Keras numbers layers per session: a model saved after another has dense_4…6.
    names = ("dense_4", "dense_5", "dense_6")
    h5 = write_pair(tmp_path / "later.h5", preset_weights(), keras_json(names=names), names)
    assert np.array_equal(nbrdf.decode(h5).stored, decoded.stored)


def test_hdf5_sniffed_without_the_suffix(tmp_path: Path, dataset_h5: Path) -> None:
    odd = tmp_path / "weights.keras"
    shutil.copyfile(dataset_h5, odd)
    assert nbrdf.is_neural_file(odd)
    (tmp_path / "x.binary").write_bytes(np.array([90, 90, 180], "<i4").tobytes())
    assert not nbrdf.is_neural_file(tmp_path / "x.binary")


# ----------------------------------------------------------------- commands


def test_info_on_h5_equals_info_on_preset(dataset_h5: Path, decoded: merl.MerlBRDF) -> None:
    status, out, err = run_main("info", str(dataset_h5), "--json")
    assert status == 0, err
    status, out_preset, err = run_main("info", NAME, "--json")
    assert status == 0, err
    got, ref = json.loads(out), json.loads(out_preset)
    assert got["name"] == NAME
    for key in ("attributes", "attributes_raw"):
        for attr, value in ref[key].items():
            assert abs(got[key][attr] - value) <= 1e-6, (key, attr)
    assert np.allclose(np.asarray(got["L"]), np.asarray(ref["L"]), atol=1e-6, rtol=0)


def test_convert_then_info_agrees(tmp_path: Path, dataset_h5: Path, decoded: merl.MerlBRDF) -> None:
    out = tmp_path / "out.binary"
    status, text, err = run_main("convert", str(dataset_h5), "-o", str(out))
    assert status == 0, err
    assert str(out) in text
    # The file holds the header (90, 90, 180) and then the decoded doubles.
    raw = out.read_bytes()
    assert np.array_equal(np.frombuffer(raw[:12], "<i4"), [90, 90, 180])
    assert np.array_equal(np.frombuffer(raw[12:], "<f8"), decoded.stored.ravel())
    a = json.loads(run_main("info", str(out), "--json")[1])
    b = json.loads(run_main("info", str(dataset_h5), "--json")[1])
    assert a["attributes"] == pytest.approx(b["attributes"], abs=1e-9)
    # No overwrite without --force; the file is left as it was.
    status, _, err = run_main("convert", str(dataset_h5), "-o", str(out))
    one_line(status, err, str(out))
    assert out.read_bytes() == raw


def test_edit_saves_from_an_h5(tmp_path: Path, dataset_h5: Path, decoded: merl.MerlBRDF) -> None:
    out = tmp_path / "edited.binary"
    status, _, err = run_main("edit", str(dataset_h5), "--set", "glossy=0.5", "-o", str(out))
    assert status == 0, err
    m = Material.open(out)
    assert abs(m.attributes()["glossy"] - 0.5) <= 0.02


def test_render_and_gui_openers_read_h5(dataset_h5: Path, decoded: merl.MerlBRDF) -> None:
    from brdfedit.commands.render import _load_input
    from brdfedit.gui import backend

    assert np.array_equal(_load_input(str(dataset_h5)).stored, decoded.stored)
    material = backend.open_material(str(dataset_h5))
    assert np.array_equal(material.source.stored, decoded.stored)
    assert backend.source_of(material) == str(dataset_h5.absolute())


# ------------------------------------------------------------- bad pairs


def _bad(tmp_path: Path, case: str) -> tuple[Path, str]:
    """A malformed pair and a phrase its one-line refusal must hold."""
    weights = preset_weights()
    h5 = tmp_path / f"{case}.h5"
    if case == "no-json":
        write_pair(h5, weights, None)
        return h5, "missing no-json.json"
    if case == "shape":
        weights[1] = (np.zeros((21, 20), np.float32), np.zeros(21, np.float32))
        write_pair(h5, weights, keras_json())
        return h5, "bad layer dense_2: expected kernel (21, 21)"
    if case == "nan":
        weights[0][0][2, 3] = np.nan
        write_pair(h5, weights, keras_json())
        return h5, "layer dense_1 holds NaN"
    if case == "units":
        write_pair(h5, weights, keras_json(units=(32, 32, 3)))
        return h5.with_suffix(".json"), "expected Dense layers of 21 relu, 21 relu, 3 linear units"
    if case == "no-group":
        write_pair(h5, weights[:2], keras_json(), names=("dense_1", "dense_2"))
        return h5, "not a readable neural BRDF"
    if case == "not-hdf5":
        h5.write_bytes(b"this is not HDF5 at all" * 10)
        (tmp_path / f"{case}.json").write_text(json.dumps(keras_json()))
        return h5, "not a readable neural BRDF"
    if case == "bad-json":
        write_pair(h5, weights, None)
        h5.with_suffix(".json").write_text("{not json")
        return h5.with_suffix(".json"), "not a readable Keras architecture"
    raise AssertionError(case)


CASES = ["no-json", "shape", "nan", "units", "no-group", "not-hdf5", "bad-json"]


@pytest.mark.parametrize("case", CASES)
def test_bad_pair_is_one_line(tmp_path: Path, case: str) -> None:
    named, phrase = _bad(tmp_path, case)
    with pytest.raises(InputError, match=None) as info:
        nbrdf.open_file(tmp_path / f"{case}.h5")
    assert str(named) in str(info.value) and phrase in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("command", ["info", "convert", "render", "compare"])
def test_bad_pair_refused_by_commands(tmp_path: Path, command: str) -> None:
    named, phrase = _bad(tmp_path, "nan")
    h5 = str(tmp_path / "nan.h5")
    argv = {
        "info": ["info", h5],
        "convert": ["convert", h5, "-o", str(tmp_path / "o.binary")],
        "render": ["render", h5, "-o", str(tmp_path / "o.png")],
        "compare": ["compare", h5, NAME],
    }[command]
    status, _, err = run_main(*argv)
    one_line(status, err, str(named), phrase)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["nan.h5", "nan.json"]
