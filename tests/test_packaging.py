"""The package as shipped: its layout, and a wheel installed into a fresh venv.

The ``packaging`` test builds the wheel and the sdist with ``python -m build``,
installs the wheel (not editable, at the lock's versions) into a new virtual
environment, and runs the installed ``brdfedit`` from a folder outside the checkout:
``--version``, ``info`` on a preset, ``datasets check``, a small ``render`` and
``gui --screenshot`` (under the display of the test run, e.g. Xvfb).

It also builds the standalone app with ``packaging/build.sh`` (PyInstaller, the ``app``
extra) into a temporary folder and runs ``packaging/smoke.sh`` against it, which runs
the app with no Python on PATH: ``--version``, ``info``, ``datasets check``, a render and
the editor's screenshot; the pictures it keeps are checked here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import brdfedit
from brdfedit import config, resources

ROOT = Path(__file__).resolve().parents[1]
#: Generous limits for the slow steps on a loaded two-core machine, seconds.
BUILD_TIMEOUT_S = 600
RUN_TIMEOUT_S = 600
#: The standalone app's build (PyInstaller): about 2 min of CPU, 11 min wall measured
#: on a loaded two-core machine.
APP_BUILD_TIMEOUT_S = 1800


def _pyproject() -> dict[str, object]:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    with open(ROOT / "pyproject.toml", "rb") as fh:
        return tomllib.load(fh)


def test_pyproject_lists_every_package_and_maps_the_data_folders() -> None:
    tool = _pyproject()["tool"]
    assert isinstance(tool, dict)
    setuptools_cfg = tool["setuptools"]
    listed = set(setuptools_cfg["packages"])
    on_disk = {
        ".".join(p.parent.relative_to(ROOT / "app").parts)
        for p in (ROOT / "app" / "brdfedit").rglob("__init__.py")
    }
    assert on_disk | {"brdfedit.shaders", "brdfedit.assets"} == listed
    mapping = setuptools_cfg["package-dir"]
    assert mapping["brdfedit.shaders"] == "shaders" and mapping["brdfedit.assets"] == "assets"
    assert (ROOT / "shaders" / "shade.frag").is_file()
    assert (ROOT / "assets" / "teapot.json").is_file()
    assert not (ROOT / "app" / "brdfedit" / "shaders").exists()


def test_resources_resolve_to_the_top_level_folders() -> None:
    # Editable install or source tree: the files are the checkout's own.
    for name in ("shade.frag", "brdf.glsl", "fullscreen.vert"):
        assert resources.shader(name).read_text() == (ROOT / "shaders" / name).read_text()
    assert resources.asset("icon.png").read_bytes() == (ROOT / "assets" / "icon.png").read_bytes()


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = RUN_TIMEOUT_S) -> str:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    assert proc.returncode == 0, f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}"
    return proc.stdout


@pytest.mark.packaging
def test_wheel_installs_into_a_fresh_venv_and_runs(tmp_path: Path, x_display: str) -> None:
    pytest.importorskip("build", reason="needs the test extra (python -m build)")
    dist = tmp_path / "dist"
    _run(
        [sys.executable, "-m", "build", "--outdir", str(dist), str(ROOT)],
        ROOT,
        dict(os.environ),
        BUILD_TIMEOUT_S,
    )
    wheels = list(dist.glob("brdfedit-*.whl"))
    sdists = list(dist.glob("brdfedit-*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1
    with zipfile.ZipFile(wheels[0]) as whl:
        names = set(whl.namelist())
    expected = {f"brdfedit/shaders/{p.name}" for p in (ROOT / "shaders").glob("*.*")}
    expected |= {f"brdfedit/assets/{p.name}" for p in (ROOT / "assets").glob("*.*")}
    assert expected <= names

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path, dict(os.environ))
    py = venv / "bin" / "python"
    exe = venv / "bin" / "brdfedit"
    env = {k: v for k, v in os.environ.items() if k not in {"PYTHONPATH", "VIRTUAL_ENV"}}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    # The wheel's dependencies are ranges; the versions installed are the lock's, as in
    # the checkout (uv from the lock, with its cache: seconds, not minutes of pip).
    uv = Path(sys.executable).with_name("uv")
    install = [str(uv), "pip", "install", "-q", "--python", str(py), str(wheels[0])]
    _run([*install, "-c", str(ROOT / "requirements-lock.txt")], tmp_path, env, BUILD_TIMEOUT_S)

    # Run from a folder with no checkout around it: the data come from the variable.
    work = tmp_path / "work"
    work.mkdir()
    env[config.DATASETS_ENV] = str(config.datasets_dir())
    env[config.CACHE_ENV] = str(config.cache_dir())
    where = _run(
        [str(py), "-c", "import brdfedit.resources as r; print(r.shader('shade.frag'))"],
        work,
        env,
    ).strip()
    assert Path(where).resolve().is_relative_to(venv.resolve())  # not the checkout

    assert _run([str(exe), "--version"], work, env).strip() == f"brdfedit {brdfedit.__version__}"
    info = json.loads(_run([str(exe), "info", "blue-fabric", "--json"], work, env))
    from brdfedit.material import Material

    here = Material.open("blue-fabric").info()
    assert np.allclose(info["L"], here["L"], atol=1e-9)
    assert info["valid_entries"] == here["valid_entries"]
    assert "present and intact" in _run([str(exe), "datasets", "check"], work, env)

    picture = work / "sphere.png"
    _run(
        [
            str(exe),
            "render",
            "blue-fabric",
            "-o",
            str(picture),
            "--size",
            "48",
            "--spp",
            "4",
            "--quiet",
        ],
        work,
        env,
    )
    image = np.asarray(Image.open(picture).convert("RGB"), dtype=np.float64)
    assert image.shape == (48, 48, 3)
    centre, corner = image[20:28, 20:28].mean(axis=(0, 1)), image[:4, :4].mean(axis=(0, 1))
    assert centre[2] > centre[0]  # a blue fabric looks blue where the sphere is
    assert not np.allclose(centre, corner)

    shot = work / "window.png"
    _run(
        [str(exe), "gui", "blue-fabric", "--fresh", "--screenshot", str(shot), "--frames", "3"],
        work,
        env,
    )
    window = np.asarray(Image.open(shot).convert("RGB"))
    assert window.shape[0] >= 400 and window.shape[1] >= 600
    assert window.std() > 5.0  # panels and a picture, not a blank window


@pytest.mark.packaging
def test_standalone_app_builds_and_passes_its_smoke_test(tmp_path: Path) -> None:
    pytest.importorskip("PyInstaller", reason="needs the app extra (PyInstaller)")
    env = dict(os.environ)
    env.update(
        PYTHON=sys.executable,
        BRDFEDIT_BUILD_DIR=str(tmp_path / "build"),
        BRDFEDIT_DIST_DIR=str(tmp_path / "dist"),
        PIP_DISABLE_PIP_VERSION_CHECK="1",
    )
    _run(["bash", str(ROOT / "packaging" / "build.sh")], ROOT, env, APP_BUILD_TIMEOUT_S)
    app = tmp_path / "dist" / "brdfedit" / "brdfedit"
    assert app.is_file() and os.access(app, os.X_OK)
    keep = tmp_path / "kept"
    keep.mkdir()
    env[config.DATASETS_ENV] = str(config.datasets_dir())
    env["SMOKE_KEEP"] = str(keep)
    out = _run(["bash", str(ROOT / "packaging" / "smoke.sh"), str(app)], tmp_path, env)
    assert f"brdfedit {brdfedit.__version__}" in out.splitlines()
    assert f"smoke: all passed ({app})" in out
    sphere = np.asarray(Image.open(keep / "sphere.png").convert("RGB"), dtype=np.float64)
    assert sphere.shape == (64, 64, 3)
    centre = sphere[28:36, 28:36].mean(axis=(0, 1))
    assert centre[2] > centre[0]  # a blue fabric looks blue where the sphere is
    window = np.asarray(Image.open(keep / "window.png").convert("RGB"))
    assert window.shape[0] >= 400 and window.shape[1] >= 600
    assert window.std() > 5.0  # panels and a picture, not a blank window
