"""Tests of ``brdfedit preset`` (in process through brdfedit.cli.main, and once per error
kind as a real subprocess, to see exactly what a user sees)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from brdfedit import cli, merl, nbrdf

NAME = "blue-metallic-paint2"
N = 90 * 90 * 180


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)


def _error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["preset", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "usage: brdfedit preset" in out
    for option in ("--list", "--output", "--force", "--quiet", "NAME"):
        assert option in out


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["preset", "--list"]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines() == nbrdf.list_materials()
    assert len(captured.out.splitlines()) == 100
    assert NAME in captured.out.splitlines()
    assert captured.err == ""


def test_write_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "blue.binary"
    assert cli.main(["preset", NAME, "-o", str(out)]) == 0
    captured = capsys.readouterr()
    # Not a TTY under capsys: no progress bar, nothing on stderr.
    assert captured.err == ""
    lines = captured.out.splitlines()
    assert len(lines) == 1
    assert str(out) in lines[0] and str(N) in lines[0]
    data = out.read_bytes()
    assert struct.unpack("<3i", data[:12]) == (90, 90, 180)
    assert len(data) == 12 + 3 * N * 8
    # Exactly the library's preset, bit for bit.
    expected = np.ascontiguousarray(nbrdf.preset(NAME).stored, dtype="<f8")
    assert data[12:] == expected.tobytes()
    assert merl.read(out).n_valid == N
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blue.binary"]


def test_default_output_name_and_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["preset", "gold-paint", "--quiet"]) == 0
    out = tmp_path / "gold-paint.binary"
    first = out.read_bytes()
    assert len(first) == 12 + 3 * N * 8
    capsys.readouterr()
    out.write_bytes(b"old")
    assert cli.main(["preset", "gold-paint", "-o", str(out), "--force"]) == 0
    assert out.read_bytes() == first
    assert capsys.readouterr().err == ""


def test_refuses_to_overwrite_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "keep.binary"
    out.write_bytes(b"precious")
    assert cli.main(["preset", NAME, "-o", str(out)]) == 2
    captured = capsys.readouterr()
    line = _error_line(captured.err)
    assert str(out) in line and "--force" in line
    assert captured.out == ""
    assert out.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.binary"]


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["preset", "no-such-material", "-o", "x.binary"], "no-such-material"),
        (["preset"], "NAME"),
        (["preset", "--list", NAME], "--list"),
        (["preset", NAME, "-o", "."], "."),
        (["preset", NAME, "-o", "missing/folder/x.binary"], "missing"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], fragment: str
) -> None:
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert fragment in _error_line(captured.err)
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []


def test_bad_option_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["preset", "--no-such-option"])
    assert info.value.code == 2
    _error_line(capsys.readouterr().err)


def test_progress_bar_only_on_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert cli.main(["preset", NAME, "-o", "a.binary"]) == 0
    captured = capsys.readouterr()
    assert "100%" in captured.err and NAME in captured.err
    assert len(captured.out.splitlines()) == 1
    assert cli.main(["preset", NAME, "-o", "b.binary", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert (tmp_path / "a.binary").read_bytes() == (tmp_path / "b.binary").read_bytes()


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env.pop("COLUMNS", None)
    return subprocess.run(
        [sys.executable, "-m", "brdfedit.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


def test_subprocess_errors_are_one_line_exit_2(tmp_path: Path) -> None:
    unknown = _run("preset", "no-such-material", "-o", str(tmp_path / "x.binary"))
    assert unknown.returncode == 2
    assert "no-such-material" in _error_line(unknown.stderr)
    assert unknown.stdout == ""
    existing = tmp_path / "keep.binary"
    existing.write_bytes(b"precious")
    refused = _run("preset", NAME, "-o", str(existing))
    assert refused.returncode == 2
    assert "--force" in _error_line(refused.stderr)
    assert existing.read_bytes() == b"precious"
    bad_option = _run("preset", "--bogus")
    assert bad_option.returncode == 2
    _error_line(bad_option.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.binary"]


def test_subprocess_list_into_closed_pipe_is_quiet() -> None:
    # `brdfedit preset --list | head -1` must not print a traceback.
    proc = subprocess.Popen(
        [sys.executable, "-m", "brdfedit.cli", "preset", "--list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in err
    assert proc.returncode == 0
