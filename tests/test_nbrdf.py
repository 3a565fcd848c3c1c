"""Tests of brdfedit.nbrdf against an independent float64 evaluation of the networks.

The reference reads the Keras ``.h5`` weights with h5py here, builds the inputs from
the Rusinkiewicz formulas (h = (sinθh, 0, cosθh), d = (sinθd cosφd, sinθd sinφd, cosθd))
and runs the ReLU MLP in float64 with output exp(y) − 1 (DESIGN §1).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import numpy.typing as npt
import pytest

from brdfedit import config, merl, nbrdf
from brdfedit.errors import DatasetError, InputError

FEATURED = "blue-metallic-paint2"
SHAPE = (90, 90, 180)
MY_SCALE = np.array([1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0])
# float32 inside nbrdf: its error is absolute in y = ln(1 + ρ), so it is bounded
# relative to 1 + ρ (measured: ≈ 2e-6 over all 100 materials).
RTOL = 1e-4

Weights = list[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]


def my_weights(name: str) -> Weights:
    with h5py.File(config.merl_nbrdf_dir() / f"{name}.h5", "r") as f:
        return [
            (
                np.asarray(f[layer][layer]["kernel:0"], dtype=np.float64),
                np.asarray(f[layer][layer]["bias:0"], dtype=np.float64),
            )
            for layer in ("dense_1", "dense_2", "dense_3")
        ]


def my_angles(
    i_h: npt.NDArray[np.int64], i_d: npt.NDArray[np.int64], i_p: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Bin reference angles of DESIGN §2."""
    return (i_h / 90.0) ** 2 * (math.pi / 2), i_d * math.pi / 180, i_p * math.pi / 180


def my_network(
    weights: Weights,
    theta_h: npt.NDArray[np.float64],
    theta_d: npt.NDArray[np.float64],
    phi_d: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """Physical RGB of the network in float64, shape (..., 3)."""
    x = np.stack(
        [
            np.sin(theta_h),
            np.zeros_like(theta_h),
            np.cos(theta_h),
            np.sin(theta_d) * np.cos(phi_d),
            np.sin(theta_d) * np.sin(phi_d),
            np.cos(theta_d),
        ],
        axis=-1,
    )
    (w1, b1), (w2, b2), (w3, b3) = weights
    h1 = np.maximum(x @ w1 + b1, 0.0)
    h2 = np.maximum(h1 @ w2 + b2, 0.0)
    return np.exp(h2 @ w3 + b3) - 1.0


def assert_close(got: npt.ArrayLike, ref: npt.ArrayLike) -> None:
    got = np.asarray(got, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    err = np.abs(got - ref) / (1.0 + np.abs(ref))
    assert err.max() <= RTOL, f"max error {err.max():.3g} relative to 1 + ρ"


def random_bins(
    seed: int, n: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 90, n), rng.integers(0, 90, n), rng.integers(0, 180, n)


@pytest.fixture(scope="module")
def featured_preset() -> merl.MerlBRDF:
    return nbrdf.preset(FEATURED)


@pytest.fixture
def restore_datasets() -> Iterator[None]:
    yield
    config.set_datasets_dir(None)


def test_list_materials() -> None:
    names = nbrdf.list_materials()
    assert len(names) == 100
    assert len(set(names)) == 100
    assert names == sorted(names)
    assert FEATURED in names
    on_disk = {f[:-3] for f in os.listdir(config.merl_nbrdf_dir()) if f.endswith(".h5")}
    assert set(names) == on_disk


def test_grid_inputs_follow_rusinkiewicz_formulas() -> None:
    inputs = nbrdf.grid_inputs()
    assert inputs.shape == (*SHAPE, 6)
    assert not inputs.flags.writeable
    i_h, i_d, i_p = np.meshgrid(np.arange(90), np.arange(90), np.arange(180), indexing="ij")
    th, td, pd = my_angles(i_h, i_d, i_p)
    expected = np.stack(
        [
            np.sin(th),
            0 * th,
            np.cos(th),
            np.sin(td) * np.cos(pd),
            np.sin(td) * np.sin(pd),
            np.cos(td),
        ],
        axis=-1,
    )
    np.testing.assert_allclose(inputs, expected, rtol=0, atol=1e-7)


def test_tabulate_full_grid_matches_float64_reference() -> None:
    table = nbrdf.tabulate(FEATURED)
    assert table.shape == (3, *SHAPE)
    i_h, i_d, i_p = random_bins(seed=1, n=20_000)
    ref = my_network(my_weights(FEATURED), *my_angles(i_h, i_d, i_p))
    assert_close(table[:, i_h, i_d, i_p].T, ref)
    # Every bin of one θh row, to catch a layout mix-up (φd fastest, then θd).
    i_d2, i_p2 = np.meshgrid(np.arange(90), np.arange(180), indexing="ij")
    i_h2 = np.full_like(i_d2, 61)
    ref_row = my_network(my_weights(FEATURED), *my_angles(i_h2, i_d2, i_p2))
    assert_close(np.moveaxis(table[:, 61], 0, -1), ref_row)


@pytest.mark.parametrize("name", nbrdf.list_materials())
def test_tabulate_selected_entries_matches_reference_for_every_material(name: str) -> None:
    seed = sum(name.encode())
    i_h, i_d, i_p = random_bins(seed=seed, n=3000)
    entries = np.zeros(SHAPE, dtype=bool)
    entries[i_h, i_d, i_p] = True
    values = nbrdf.tabulate(name, entries=entries)
    k_h, k_d, k_p = np.nonzero(entries)  # C order, as documented
    assert values.shape == (3, k_h.size)
    ref = my_network(my_weights(name), *my_angles(k_h, k_d, k_p))
    assert_close(values.T, ref)


def test_preset_is_network_at_reference_angles(featured_preset: merl.MerlBRDF) -> None:
    i_h, i_d, i_p = random_bins(seed=2, n=20_000)
    ref = my_network(my_weights(FEATURED), *my_angles(i_h, i_d, i_p))
    got = featured_preset.rgb[:, i_h, i_d, i_p].T
    assert_close(got, np.maximum(ref, 0.0))
    # Stored units are physical / scale.
    np.testing.assert_allclose(
        featured_preset.stored * MY_SCALE[:, None, None, None], featured_preset.rgb, rtol=1e-15
    )
    assert featured_preset.n_valid == 90 * 90 * 180


def test_preset_clamps_negative_network_values_at_zero() -> None:
    # Find, among the materials, one whose network goes below zero at sampled bins.
    i_h, i_d, i_p = random_bins(seed=3, n=5000)
    entries = np.zeros(SHAPE, dtype=bool)
    entries[i_h, i_d, i_p] = True
    name = next(n for n in nbrdf.list_materials() if np.any(nbrdf.tabulate(n, entries=entries) < 0))
    raw = nbrdf.tabulate(name).astype(np.float64)
    table = nbrdf.preset(name)
    negative = raw < 0
    assert negative.any()
    assert np.all(table.rgb[negative] == 0.0)
    np.testing.assert_allclose(table.rgb[~negative], raw[~negative], rtol=1e-15)
    # No network undershoot may turn into an "unmeasured" entry.
    assert table.n_valid == 90 * 90 * 180
    assert np.all(table.stored >= 0)


def test_preset_clamps_synthetic_negative_network(monkeypatch: pytest.MonkeyPatch) -> None:
    # A network whose output is exp(-1) - 1 < 0 where the first input (sinθh) is small.
    w1 = np.zeros((6, 21), np.float32)
    w1[0, 0] = 1.0
    w2 = np.zeros((21, 21), np.float32)
    w2[0, 0] = 1.0
    w3 = np.zeros((21, 3), np.float32)
    w3[0, :] = 4.0
    b3 = np.full(3, -1.0, np.float32)
    net = nbrdf.NeuralBRDF(
        name="synthetic",
        weights=((w1, np.zeros(21, np.float32)), (w2, np.zeros(21, np.float32)), (w3, b3)),
    )
    monkeypatch.setattr(nbrdf, "load", lambda name: net)
    table = nbrdf.preset("synthetic")
    th = (np.arange(90) / 90) ** 2 * (math.pi / 2)
    y = 4.0 * np.sin(th) - 1.0
    expected = np.maximum(np.expm1(y), 0.0)
    np.testing.assert_allclose(table.rgb[0, :, 7, 9], expected, rtol=1e-5, atol=1e-7)
    assert np.any(expected == 0) and np.any(expected > 0)
    assert table.n_valid == 90 * 90 * 180


def test_preset_reports_progress() -> None:
    seen: list[float] = []
    nbrdf.preset(FEATURED, progress=seen.append)
    assert seen and seen[-1] == 1.0
    assert all(0.0 <= a <= b <= 1.0 for a, b in zip(seen, [*seen[1:], 1.0], strict=True))


def test_written_preset_round_trips_bit_identically(
    tmp_path: Path, featured_preset: merl.MerlBRDF
) -> None:
    first = tmp_path / "preset.binary"
    merl.write(first, featured_preset)
    back = merl.read(first)
    np.testing.assert_array_equal(
        back.stored.view(np.uint64), np.ascontiguousarray(featured_preset.stored).view(np.uint64)
    )
    second = tmp_path / "again.binary"
    merl.write(second, back)
    assert first.read_bytes() == second.read_bytes()


def test_unknown_preset_is_input_error_with_hint() -> None:
    with pytest.raises(InputError) as info:
        nbrdf.preset("no-such-material")
    message = str(info.value)
    assert "\n" not in message
    assert "no-such-material" in message
    assert "--list" in message
    with pytest.raises(InputError) as info:
        nbrdf.load("metallic-paint")
    assert FEATURED in str(info.value)  # a near name is suggested


def test_evaluate_checks_input_columns_and_keeps_shape() -> None:
    net = nbrdf.load(FEATURED)
    with pytest.raises(InputError):
        net.evaluate(np.zeros((4, 5)))
    i_h, i_d, i_p = random_bins(seed=4, n=24)
    th, td, pd = my_angles(i_h, i_d, i_p)
    x = np.stack(
        [
            np.sin(th),
            0 * th,
            np.cos(th),
            np.sin(td) * np.cos(pd),
            np.sin(td) * np.sin(pd),
            np.cos(td),
        ],
        axis=-1,
    ).reshape(2, 3, 4, 6)
    out = net.evaluate(x)
    assert out.shape == (2, 3, 4, 3)
    assert_close(out.reshape(-1, 3), my_network(my_weights(FEATURED), th, td, pd))


def test_missing_datasets_is_dataset_error(tmp_path: Path, restore_datasets: None) -> None:
    config.set_datasets_dir(tmp_path / "nowhere")
    with pytest.raises(DatasetError):
        nbrdf.list_materials()
    (tmp_path / "empty" / "merl_nbrdf").mkdir(parents=True)
    config.set_datasets_dir(tmp_path / "empty")
    with pytest.raises(DatasetError):
        nbrdf.list_materials()
