"""``brdfedit gui``'s command-line promises (the README's rules for every command).

``--screenshot`` writes through :mod:`brdfedit.fileio` (never over an existing file
without ``--force``, never over the command's input, a FIFO, a folder, or into a missing
folder); a start that fails or times out writes nothing and says why in one line; bad
``--frames`` / ``--timeout`` values are refused. The refusals happen before the window
opens; the tests that open one need an X display (run them under ``xvfb-run``).
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from brdfedit import merl
from brdfedit.render import lambertian_table
from cli_helpers import run_cli

#: PNG files start with these bytes.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture()
def folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A private config/data folder; the working folder is ``tmp_path``."""
    monkeypatch.setenv("BRDFEDIT_CONFIG", str(tmp_path / "config"))
    monkeypatch.setenv("BRDFEDIT_DATA", str(tmp_path / "data"))
    monkeypatch.chdir(tmp_path)
    yield tmp_path


@pytest.fixture()
def display(x_display: str) -> str:
    """The X display the window opens on (``conftest.x_display``)."""
    return x_display


def _material(path: Path) -> bytes:
    merl.write(path, merl.MerlBRDF.from_rgb(lambertian_table((0.5, 0.4, 0.3))))
    return path.read_bytes()


def _one_line_error(stderr: str, *words: str) -> None:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("brdfedit: error: "), stderr
    assert "Traceback" not in stderr
    for word in words:
        assert word in lines[0], (word, stderr)


# ------------------------------------------------------------ the overwrite rule


@pytest.mark.parametrize("force", [False, True])
def test_screenshot_never_replaces_the_material_it_opens(
    folder: Path, display: str, force: bool
) -> None:
    material = folder / "inp.png"  # a MERL table under a picture's name
    before = _material(material)
    args = ["gui", str(material), "--screenshot", "inp.png", "--frames", "2", "--fresh"]
    proc = run_cli(*args, *(["--force"] if force else []))
    assert proc.returncode == 2, proc.stderr
    _one_line_error(proc.stderr, "--screenshot", "inp.png", "input")
    assert material.read_bytes() == before


@pytest.mark.parametrize("force", [False, True])
def test_screenshot_never_replaces_the_recent_material_it_opens(
    folder: Path, display: str, force: bool
) -> None:
    from brdfedit.gui.settings import Settings

    material = folder / "last.png"  # opened without a FILE argument: the most recent one
    before = _material(material)
    remembered = Settings()
    remembered.add_recent(str(material))
    remembered.save()
    args = ["gui", "--screenshot", str(material), "--frames", "2"]
    proc = run_cli(*args, *(["--force"] if force else []))
    assert proc.returncode == 2, proc.stderr
    _one_line_error(proc.stderr, "--screenshot", "last.png", "input")
    assert material.read_bytes() == before


def test_screenshot_keeps_an_existing_file_and_a_symlinks_target(
    folder: Path, display: str
) -> None:
    existing = folder / "shot.png"
    existing.write_bytes(b"keep me")
    victim = folder / "victim.binary"
    before = _material(victim)
    (folder / "link.png").symlink_to(victim.name)
    for name, kept, content in (("shot.png", existing, b"keep me"), ("link.png", victim, before)):
        proc = run_cli("gui", "blue-fabric", "--screenshot", name, "--frames", "2", "--fresh")
        assert proc.returncode == 2, proc.stderr
        _one_line_error(proc.stderr, "--screenshot", name, "--force")
        assert kept.read_bytes() == content
    assert (folder / "link.png").is_symlink()


def test_screenshot_refuses_a_fifo_a_folder_and_a_missing_folder(
    folder: Path, display: str
) -> None:
    os.mkfifo(folder / "fifo.png")
    (folder / "dir.png").mkdir()
    for name, why in (
        ("fifo.png", "FIFO"),
        ("dir.png", "folder"),
        ("nodir/deep/x.png", "does not exist"),
    ):
        proc = run_cli("gui", "blue-fabric", "--screenshot", name, "--frames", "2", "--fresh")
        assert proc.returncode == 2, proc.stderr
        _one_line_error(proc.stderr, "--screenshot", name, why)
    assert stat.S_ISFIFO((folder / "fifo.png").lstat().st_mode)
    assert list((folder / "dir.png").iterdir()) == []
    assert not (folder / "nodir").exists()  # no folder made on the way


def test_screenshot_with_force_replaces_a_file_with_the_window(folder: Path, display: str) -> None:
    from PIL import Image

    out = folder / "shot.png"
    out.write_bytes(b"old")
    proc = run_cli(
        "gui", "blue-fabric", "--screenshot", "shot.png", "--frames", "2", "--fresh", "--force"
    )
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[: len(PNG_SIGNATURE)] == PNG_SIGNATURE
    with Image.open(out) as image:
        assert image.size[0] >= 800 and image.size[1] >= 600
    # Atomic: no temporary file is left beside it.
    assert sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) == []


# ------------------------------------------------------------ a start that fails


def _bad_material(folder: Path, kind: str) -> Path:
    path = folder / f"{kind}.binary"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "nan":
        stored = np.full((3, *merl.SHAPE), 0.1)
        stored[0, 0, 0, 0] = np.nan
        header = np.array(merl.SHAPE, "<i4").tobytes()
        path.write_bytes(header + stored.astype("<f8").tobytes())
    else:
        path.mkdir()
    return path


@pytest.mark.parametrize("kind", ["empty", "nan", "folder"])
def test_screenshot_of_a_material_that_cannot_open_is_an_error(
    folder: Path, display: str, kind: str
) -> None:
    bad = _bad_material(folder, kind)
    proc = run_cli("gui", bad.name, "--screenshot", "shot.png", "--frames", "2", "--fresh")
    assert proc.returncode == 2, proc.stderr
    _one_line_error(proc.stderr, bad.name)
    assert not (folder / "shot.png").exists()  # no picture of the failed window


def test_a_screenshot_run_leaves_the_preferences_alone(folder: Path, display: str) -> None:
    # Without --fresh the editor reads the preferences; a --screenshot run must not
    # write them (nor add its material to the recent files), whether it fails or not.
    bad = _bad_material(folder, "empty")
    failed = run_cli("gui", bad.name, "--screenshot", "bad.png", "--frames", "2")
    assert failed.returncode == 2, failed.stderr
    done = run_cli("gui", "blue-fabric", "--screenshot", "shot.png", "--frames", "2")
    assert done.returncode == 0, done.stderr
    config = folder / "config"
    assert not config.exists() or list(config.rglob("settings*")) == []


def test_screenshot_when_the_control_space_cannot_load_is_an_error(
    folder: Path, display: str
) -> None:
    datasets = folder / "datasets"
    for part in ("merl_nbrdf", "serrano2016"):
        (datasets / part).mkdir(parents=True)
    material = folder / "good.binary"
    _material(material)
    proc = run_cli(
        "--datasets", str(datasets), "--cache", str(folder / "cache"),
        "gui", material.name, "--screenshot", "shot.png", "--frames", "2", "--fresh",
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    _one_line_error(proc.stderr, "merl_nbrdf")
    assert not (folder / "shot.png").exists()


def test_a_start_not_finished_in_time_writes_nothing() -> None:
    from brdfedit.gui import app
    from brdfedit.gui.state import AppState, AutoStage

    state = AppState()
    state.auto.screenshot = "shot.png"
    state.auto.frames = 2
    state.auto.timeout_s = 5.0
    state.auto.deadline = 0.0  # long past: the material is still loading
    app._automation(state)
    assert state.auto.stage is AutoStage.FAILED
    assert state.auto.timed_out and not state.auto.shot_due
    assert state.auto.error is not None
    assert "did not finish loading within --timeout 5 s" in state.auto.error
    assert "shot.png" in state.auto.error


# ------------------------------------------------------------ option values


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--timeout", "-1"),
        ("--timeout", "0.001"),
        ("--timeout", "nan"),
        ("--timeout", "inf"),
        ("--timeout", "0"),
        ("--frames", "0"),
        ("--frames", "100000000"),
    ],
)
def test_out_of_range_frames_and_timeout_are_refused(
    folder: Path, display: str, option: str, value: str
) -> None:
    proc = run_cli(
        "gui", "blue-fabric", "--screenshot", "shot.png", f"{option}={value}", "--fresh",
        *(["--timeout", "5"] if option == "--frames" else ["--frames", "2"]),
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    _one_line_error(proc.stderr, option, value)
    assert not (folder / "shot.png").exists()


@pytest.mark.parametrize(
    "options", [["--frames", "3"], ["--timeout", "30"], ["--force"], ["--frames", "3", "--force"]]
)
def test_screenshot_options_without_screenshot_are_refused(
    folder: Path, monkeypatch: pytest.MonkeyPatch, options: list[str]
) -> None:
    # Refused before the window would open: no display needed (without one the old
    # code said only "no display"; with one it opened the window and ignored them).
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    proc = run_cli("gui", "blue-fabric", *options)
    assert proc.returncode == 2, proc.stderr
    _one_line_error(proc.stderr, *(o for o in options if o.startswith("--")), "--screenshot")


def test_screenshot_of_a_window_whose_material_cannot_be_shown_is_an_error(
    folder: Path, display: str
) -> None:
    # The standalone app once shipped without colour-science: the start job opened the
    # material but describing it failed, and --screenshot still wrote the window (with
    # no material in it) and exited 0, so packaging/smoke.sh passed. Here colour-science
    # is made unimportable in the command's process.
    script = (
        "import sys; sys.modules['colour'] = None\n"
        "from brdfedit import cli\n"
        "sys.exit(cli.main(sys.argv[1:]))\n"
    )
    args = ["gui", "blue-fabric", "--fresh", "--screenshot", "shot.png", "--frames", "2"]
    proc = subprocess.run(
        [sys.executable, "-c", script, *args],
        capture_output=True,
        text=True,
        cwd=folder,
        env=dict(os.environ),
        timeout=600,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("brdfedit: error: --screenshot "), proc.stderr
    assert "shot.png: not written" in last, proc.stderr
    assert "colour" in last
    assert not (folder / "shot.png").exists()
