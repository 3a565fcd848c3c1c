"""The export formats' real consumers, for the export tests: Mitsuba 3, the Khronos glTF
validator (npm, in ``.node/``), pygltflib and MaterialX (with its standard libraries).

Each helper skips the test when its consumer is not installed (the ``export`` extra;
``scripts/bootstrap.sh`` installs the validator).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit.consumer_fit import ConsumerFit
from brdfedit.fit import FitResult
from render_reference import ortho_sphere, to_local

__all__ = [
    "NODE_MODULES",
    "VALIDATOR",
    "analytic_sphere",
    "mitsuba_scalar_rgb",
    "mtlx_read_and_validate",
    "mtlx_standard_libraries",
    "validate_gltf",
]

REPO = Path(__file__).resolve().parents[1]
NODE_MODULES = REPO / ".node"
VALIDATOR = REPO / "tests" / "gltf_validate.js"
_VALIDATOR_TIMEOUT_S = 120


def mitsuba_scalar_rgb() -> Any:
    """The ``mitsuba`` module with the ``scalar_rgb`` variant set (else the test skips)."""
    mitsuba = pytest.importorskip("mitsuba", reason="mitsuba not installed (extra 'export')")
    mitsuba.set_variant("scalar_rgb")
    return mitsuba


def analytic_sphere(
    result: FitResult | ConsumerFit, size: int, light: tuple[float, ...]
) -> np.ndarray:
    """f·cosθi on the orthographic sphere, the fit evaluated in closed form per pixel."""
    normals, inside, _ = ortho_sphere(size)
    n = np.where(inside[..., None], normals, [[0.0, 0.0, 1.0]])
    l_dir = np.asarray(light) / np.linalg.norm(light)
    wi, wo = to_local(n, np.broadcast_to(l_dir, n.shape), np.broadcast_to([0, 0, 1.0], n.shape))
    f = result.evaluate_dirs(wi, wo)
    cos_i = np.clip(np.sum(n * l_dir, -1), 0, None)
    return f * cos_i[..., None] * inside[..., None]


def validate_gltf(path: Path) -> dict[str, Any]:
    """The Khronos glTF validator's JSON report of ``path`` (skips without node/validator)."""
    if shutil.which("node") is None:
        pytest.skip("node is not installed: the Khronos glTF validator cannot run")
    if not (NODE_MODULES / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("gltf-validator is not installed: run scripts/bootstrap.sh (needs npm)")
    proc = subprocess.run(
        ["node", str(VALIDATOR), str(NODE_MODULES), str(path)],
        capture_output=True,
        text=True,
        timeout=_VALIDATOR_TIMEOUT_S,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    report: dict[str, Any] = json.loads(proc.stdout)
    return report


@lru_cache(maxsize=1)
def mtlx_standard_libraries() -> Any:
    """MaterialX's standard data libraries, loaded the documented way (else skip)."""
    mx = pytest.importorskip("MaterialX", reason="materialx not installed (extra 'export')")
    libraries = mx.createDocument()
    files = mx.loadLibraries(
        mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), libraries
    )
    assert files, "MaterialX ships no standard libraries: validation would check nothing"
    return libraries


def mtlx_read_and_validate(text: str) -> tuple[Any, bool, str]:
    """(document, ok, message): ``text`` read and validated with the standard libraries
    imported (without them ``validate()`` passes any input name)."""
    mx = pytest.importorskip("MaterialX", reason="materialx not installed (extra 'export')")
    doc = mx.createDocument()
    mx.readFromXmlString(doc, text)
    doc.importLibrary(mtlx_standard_libraries())
    ok, message = doc.validate()
    return doc, bool(ok), str(message)
