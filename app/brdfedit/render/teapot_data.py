"""Newell's teapot: 32 bicubic Bézier patches over 306 control points (public data).

The classic data set (Martin Newell, 1975, as distributed by Frank Crow, 1987): the
rim, body, handle, spout, lid and bottom, stored as the package asset
``teapot.json`` (``assets/`` in the repository). Coordinates are z-up; each patch
holds 16 0-based indices in row-major order (4 rows of 4 control points). The lid and
bottom patches repeat one control point four times, making degenerate cusps whose
normals need care (see :mod:`brdfedit.render.meshes`).
"""

from __future__ import annotations

import functools
import json

import numpy as np
import numpy.typing as npt

from ..resources import read_asset_text

__all__ = ["TEAPOT_ASSET", "patch_control_points"]

TEAPOT_ASSET = "teapot.json"
_N_VERTICES, _N_PATCHES = 306, 32


@functools.lru_cache(maxsize=1)
def _load() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    data = json.loads(read_asset_text(TEAPOT_ASSET))
    vertices = np.asarray(data["vertices"], dtype=np.float64)
    patches = np.asarray(data["patches"], dtype=np.int64)
    if (
        vertices.shape != (_N_VERTICES, 3)
        or patches.shape != (_N_PATCHES, 16)
        or patches.min() < 0
        or patches.max() >= _N_VERTICES
    ):
        raise RuntimeError(f"{TEAPOT_ASSET}: teapot data is corrupt")
    return vertices, patches


def patch_control_points() -> npt.NDArray[np.float64]:
    """Control points of the 32 patches, z-up, shape (32, 4, 4, 3)."""
    vertices, patches = _load()
    return vertices[patches].reshape(_N_PATCHES, 4, 4, 3)
