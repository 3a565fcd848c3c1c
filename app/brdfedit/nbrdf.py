"""The 100 MERL materials as neural BRDFs (Sztrajman et al. 2021).

Each material is a 6→21→21→3 multilayer perceptron with ReLU activations whose
output ``y`` gives the physical BRDF as ``exp(y) − 1`` per RGB channel (sr⁻¹). Its
input is ``[hx, hy, hz, dx, dy, dz]``: the half vector and the difference vector in
the Rusinkiewicz frame with φh = 0. The weights live in Keras ``.h5`` files under
``merl_nbrdf/`` of the datasets folder; they are read with h5py and evaluated with
numpy, so no deep-learning framework is needed.

The same format (a ``.h5`` of weights with a ``.json`` of the Keras architecture beside
it, Sztrajman et al. 2021, asztr/Neural-BRDF) is how the RGL-EPFL and Nielsen 2015
materials are published; :func:`decode` turns such a pair, wherever it lies, into a MERL
table through the decoder the presets use (:func:`preset`), once per file version.
"""

from __future__ import annotations

import difflib
import functools
import json
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import numpy.typing as npt

from . import config, fileio, merl
from ._blas import with_single_threaded_blas
from .errors import BrdfEditError, DatasetError, InputError

__all__ = [
    "HDF5_SIGNATURE",
    "NEURAL_SUFFIXES",
    "NeuralBRDF",
    "architecture_path",
    "decode",
    "grid_inputs",
    "is_neural_file",
    "list_materials",
    "load",
    "open_file",
    "preset",
    "tabulate",
]

log = logging.getLogger(__name__)

#: The first eight bytes of every HDF5 file (a Keras ``.h5`` is one).
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: File name endings read as neural BRDFs (any case).
NEURAL_SUFFIXES = (".h5", ".hdf5")
#: (units, activation) of the Dense layers of the 6→21→21→3 network, in order.
_DENSE = ((21, "relu"), (21, "relu"), (3, "linear"))
#: Decoded tables kept in memory (35 MB each): an opened file and the one before it.
_DECODED_KEEP = 2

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


def _read_weights(path: Path, layers: tuple[str, ...], error: type[BrdfEditError]) -> NeuralBRDF:
    """The network's weights from a Keras ``.h5``; one-line ``error`` when they are bad."""
    weights = []
    try:
        with h5py.File(path, "r") as f:
            for layer, (kshape, bshape) in zip(layers, _SHAPES, strict=True):
                group = f[layer][layer]
                kernel = np.asarray(group["kernel:0"], dtype=np.float32)
                bias = np.asarray(group["bias:0"], dtype=np.float32)
                if kernel.shape != kshape or bias.shape != bshape:
                    raise error(
                        f"{path}: bad layer {layer}: expected kernel {kshape} and bias {bshape}, "
                        f"found {kernel.shape} and {bias.shape}"
                    )
                if not (np.all(np.isfinite(kernel)) and np.all(np.isfinite(bias))):
                    raise error(f"{path}: layer {layer} holds NaN or Inf weights")
                weights.append((kernel, bias))
    except (OSError, KeyError, TypeError, ValueError, AttributeError) as exc:
        # h5py raises all of these for damaged files or unexpected structure.
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise error(f"{path}: not a readable neural BRDF file ({reason})") from None
    return NeuralBRDF(name=path.stem, weights=tuple(weights))


@functools.lru_cache(maxsize=128)
def _load_cached(path: Path, mtime_ns: int) -> NeuralBRDF:
    return _read_weights(path, _LAYERS, DatasetError)


def architecture_path(path: str | os.PathLike[str]) -> Path:
    """The ``.json`` beside a neural BRDF's ``.h5``: same folder, same stem."""
    return Path(path).with_suffix(".json")


def is_neural_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is to be read as a neural BRDF: it ends in ``.h5``/``.hdf5``, or
    it starts with the HDF5 signature (a MERL file never does: its header is 90)."""
    p = Path(path)
    if p.suffix.lower() in NEURAL_SUFFIXES:
        return True
    try:
        with open(p, "rb") as fh:
            return fh.read(len(HDF5_SIGNATURE)) == HDF5_SIGNATURE
    except OSError as exc:
        log.debug("%s: not sniffed as HDF5 (%s); the MERL reader says why", p, exc)
        return False


def _dense_layers(path: Path) -> tuple[str, ...]:
    """Check the Keras architecture beside ``path``; the names of its three Dense layers.

    The names select the weight groups in the ``.h5`` (Keras numbers layers per session:
    ``dense_1`` in the published files, ``dense_4`` in a file saved after another model).
    """
    arch = architecture_path(path)
    if not arch.is_file():
        raise InputError(
            f"{path}: missing {arch.name} beside it: a neural BRDF is a .h5 of weights with "
            "a .json of its architecture of the same name"
        )
    try:
        data = json.loads(arch.read_text(encoding="utf-8"))
        config_ = data["config"]
        # Keras ≥ 2.2 nests the layers under "layers"; older versions give the list.
        layers = config_["layers"] if isinstance(config_, dict) else config_
        kinds = [str(layer["class_name"]) for layer in layers]
        dense = [layer["config"] for layer in layers if layer["class_name"] == "Dense"]
        found = tuple((d.get("units"), d.get("activation")) for d in dense)
        names = tuple(str(d["name"]) for d in dense)
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{arch}: not a readable Keras architecture ({reason})") from None
    if found != _DENSE:
        shown = ", ".join(f"{u} {a}" for u, a in _DENSE)
        raise InputError(
            f"{arch}: bad architecture: expected Dense layers of {shown} units (the "
            f"6→21→21→3 neural BRDF), found {', '.join(f'{u} {a}' for u, a in found) or 'none'}"
        )
    others = [k for k in kinds if k != "Dense"]
    if others != ["Lambda"] or kinds[-1] != "Lambda":
        raise InputError(
            f"{arch}: bad architecture: expected the Dense layers then one Lambda output "
            f"layer (exp(y) − 1), found {' → '.join(kinds)}"
        )
    return names


def open_file(path: str | os.PathLike[str]) -> NeuralBRDF:
    """Read a neural BRDF from a ``.h5`` file and the ``.json`` beside it.

    Raises
    ------
    InputError
        One line naming the file and the problem: the ``.json`` missing or not the
        6→21→21→3 architecture, a layer of another shape, NaN or Inf weights, a file
        HDF5 cannot read.
    """
    p = Path(path)
    return _read_weights(p, _dense_layers(p), InputError)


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


def _table_of(
    net: NeuralBRDF, progress: Callable[[float], None] | None, path: Path | None = None
) -> merl.MerlBRDF:
    """The decoder of presets and files alike: tabulate, clamp at 0 (a network can
    undershoot slightly below zero, which a MERL file would read as "unmeasured")."""
    rgb = tabulate(net).astype(np.float64)
    if progress is not None:
        progress(1.0)
    np.maximum(rgb, 0.0, out=rgb)
    return merl.MerlBRDF.from_rgb(rgb, path=path)


def preset(name: str, progress: Callable[[float], None] | None = None) -> merl.MerlBRDF:
    """A MERL table of a material, evaluated at the bin reference angles.

    Values are clamped at 0 (a network can undershoot slightly below zero, which a
    MERL file would read as "unmeasured").
    """
    return _table_of(load(name), progress)


@functools.lru_cache(maxsize=_DECODED_KEEP)
def _decode_cached(path: Path, stamp: tuple[int, int, int, int]) -> merl.MerlBRDF:
    log.info("decoding %s to the MERL grid", path)
    table = _table_of(open_file(path), None, path=path)
    # Shared by every caller that opens this file version: nobody may write into it.
    table.stored.setflags(write=False)
    return table


def decode(
    path: str | os.PathLike[str], progress: Callable[[float], None] | None = None
) -> merl.MerlBRDF:
    """A neural-BRDF file (``.h5`` with its ``.json``) as a MERL table.

    Evaluated at the bin reference angles exactly as :func:`preset` evaluates a preset
    (the same table, bit for bit, for the same weights), once per version of the pair:
    the table is cached in memory by path, size and modification time of both files.
    The returned table is read-only and remembers ``path``.

    Raises
    ------
    InputError
        As :func:`open_file`.
    """
    p = Path(path).absolute()
    try:
        h5 = p.stat()
        arch = architecture_path(p).stat()
        stamp = (h5.st_mtime_ns, h5.st_size, arch.st_mtime_ns, arch.st_size)
    except OSError:
        stamp = (0, 0, 0, 0)  # open_file names what is missing
        open_file(p)
    table = _decode_cached(p, stamp)
    if progress is not None:
        progress(1.0)
    return table
