"""The 100 MERL materials as neural BRDFs (Sztrajman et al. 2021).

Each material is a 6→21→21→3 multilayer perceptron with ReLU activations whose
output ``y`` gives the physical BRDF as ``exp(y) − 1`` per RGB channel (sr⁻¹). Its
input is ``[hx, hy, hz, dx, dy, dz]``: the half vector and the difference vector in
the Rusinkiewicz frame with φh = 0. The weights live in Keras ``.h5`` files under
``merl_nbrdf/`` of the datasets folder; they are read with h5py and evaluated with
numpy, so no deep-learning framework is needed.
"""

from __future__ import annotations

import difflib
import functools
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import numpy.typing as npt

from . import config, fileio, merl
from ._blas import with_single_threaded_blas
from .errors import DatasetError, InputError

__all__ = [
    "NeuralBRDF",
    "grid_inputs",
    "list_materials",
    "load",
    "preset",
    "tabulate",
]

_LAYERS = ("dense_1", "dense_2", "dense_3")
_SHAPES = (((6, 21), (21,)), ((21, 21), (21,)), ((21, 3), (3,)))
_CHUNK = 1 << 17


@dataclass(frozen=True, eq=False)
class NeuralBRDF:
    """One material's network.

    Attributes
    ----------
    name
        Material name, e.g. ``"blue-metallic-paint2"``.
    weights
        Three (kernel, bias) pairs, float32.
    """

    name: str
    weights: tuple[tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]], ...]

    def evaluate(self, inputs: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """BRDF values for network inputs.

        Parameters
        ----------
        inputs
            Array of shape (..., 6): ``[hx, hy, hz, dx, dy, dz]``.

        Returns
        -------
        ndarray of float32
            Physical RGB BRDF values (sr⁻¹), shape (..., 3).
        """
        x = np.asarray(inputs, dtype=np.float32)
        if x.shape[-1] != 6:
            raise InputError(f"neural BRDF inputs must have 6 columns, found {x.shape[-1]}")
        flat = x.reshape(-1, 6)
        out = np.empty((flat.shape[0], 3), dtype=np.float32)
        (w1, b1), (w2, b2), (w3, b3) = self.weights
        for start in range(0, flat.shape[0], _CHUNK):
            h = flat[start : start + _CHUNK] @ w1
            h += b1
            np.maximum(h, 0.0, out=h)
            h2 = h @ w2
            h2 += b2
            np.maximum(h2, 0.0, out=h2)
            y = h2 @ w3
            y += b3
            np.expm1(y, out=out[start : start + _CHUNK])
        return out.reshape(*x.shape[:-1], 3)


def list_materials() -> list[str]:
    """Names of the available materials, sorted (100 with the shipped datasets)."""
    folder = config.merl_nbrdf_dir()
    names = sorted(p.stem for p in folder.glob("*.h5"))
    if not names:
        raise DatasetError(f"{folder}: no neural BRDF (.h5) files found")
    return names


def _path_of(name: str) -> Path:
    path = config.merl_nbrdf_dir() / f"{name}.h5"
    if not path.is_file() and os.path.lexists(path):
        # The dataset's file is there but broken: name it ("unknown preset; did you mean
        # chrome" for chrome's own dangling link or folder named the wrong thing).
        try:
            what = fileio.kind_of(path.stat().st_mode)
        except OSError:
            what = "a dangling symlink"
        raise DatasetError(f"{path}: the {name} preset's file is {what}, not a file")
    if not path.is_file():
        known = list_materials()
        close = [n for n in known if name.lower() in n.lower()][:5]
        close = close or difflib.get_close_matches(name, known, n=3)
        hint = f"; did you mean {', '.join(close)}" if close else " (see `brdfedit preset --list`)"
        raise InputError(f"{name}: unknown preset{hint}")
    return path


@functools.lru_cache(maxsize=128)
def _load_cached(path: Path, mtime_ns: int) -> NeuralBRDF:
    weights = []
    try:
        with h5py.File(path, "r") as f:
            for layer, (kshape, bshape) in zip(_LAYERS, _SHAPES, strict=True):
                group = f[layer][layer]
                kernel = np.asarray(group["kernel:0"], dtype=np.float32)
                bias = np.asarray(group["bias:0"], dtype=np.float32)
                if kernel.shape != kshape or bias.shape != bshape:
                    raise DatasetError(
                        f"{path}: bad layer {layer}: expected kernel {kshape} and bias {bshape}, "
                        f"found {kernel.shape} and {bias.shape}"
                    )
                if not (np.all(np.isfinite(kernel)) and np.all(np.isfinite(bias))):
                    raise DatasetError(f"{path}: layer {layer} holds NaN or Inf weights")
                weights.append((kernel, bias))
    except (OSError, KeyError, TypeError, ValueError, AttributeError) as exc:
        # h5py raises all of these for damaged files or unexpected structure.
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DatasetError(f"{path}: not a readable neural BRDF file ({reason})") from None
    return NeuralBRDF(name=path.stem, weights=tuple(weights))


def load(name: str) -> NeuralBRDF:
    """Load the network of a material by name."""
    path = _path_of(name)
    return _load_cached(path, path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=1)
def _grid_inputs_cached() -> npt.NDArray[np.float32]:
    th, td, pd = merl.reference_grid()
    inputs = np.empty((*merl.SHAPE, 6), dtype=np.float32)
    inputs[..., 0] = np.sin(th)
    inputs[..., 1] = 0.0
    inputs[..., 2] = np.cos(th)
    inputs[..., 3] = np.sin(td) * np.cos(pd)
    inputs[..., 4] = np.sin(td) * np.sin(pd)
    inputs[..., 5] = np.cos(td)
    inputs.setflags(write=False)
    return inputs


def grid_inputs() -> npt.NDArray[np.float32]:
    """Network inputs at every bin reference angle, shape (90, 90, 180, 6), read-only."""
    return _grid_inputs_cached()


@with_single_threaded_blas
def tabulate(
    material: str | NeuralBRDF, entries: npt.NDArray[np.bool_] | None = None
) -> npt.NDArray[np.float32]:
    """Evaluate a material on the MERL grid at the bin reference angles.

    Parameters
    ----------
    material
        Name or loaded network.
    entries
        Optional mask of shape (90, 90, 180): evaluate only these entries.

    Returns
    -------
    ndarray of float32
        Physical RGB values: shape (3, 90, 90, 180) without ``entries``, else (3, n)
        for the n selected entries (in C order).
    """
    net = load(material) if isinstance(material, str) else material
    inputs = grid_inputs()
    if entries is None:
        values = net.evaluate(inputs.reshape(-1, 6))
        return np.ascontiguousarray(values.T).reshape(3, *merl.SHAPE)
    values = net.evaluate(inputs[entries])
    return np.ascontiguousarray(values.T)


def preset(name: str, progress: Callable[[float], None] | None = None) -> merl.MerlBRDF:
    """A MERL table of a material, evaluated at the bin reference angles.

    Values are clamped at 0 (a network can undershoot slightly below zero, which a
    MERL file would read as "unmeasured").
    """
    net = load(name)
    rgb = tabulate(net).astype(np.float64)
    if progress is not None:
        progress(1.0)
    np.maximum(rgb, 0.0, out=rgb)
    return merl.MerlBRDF.from_rgb(rgb)
