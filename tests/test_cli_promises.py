"""The command line's promises (README): outputs checked before the work, repeated or
conflicting options refused instead of dropped, one-line errors that say what is wrong."""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from brdfedit import cli, config


def run_main(*args: str) -> tuple[int, str, str]:
    """``brdfedit ARGS`` in process: status, stdout, stderr (argparse's exit counts)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = cli.main(list(args))
        except SystemExit as exc:
            status = int(exc.code or 0)
    return status, out.getvalue(), err.getvalue()


def one_line(status: int, err: str, *needles: str) -> str:
    assert status == 2, (status, err)
    assert "Traceback" not in err and "Warning" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture(autouse=True)
def _reset_overrides() -> Iterator[None]:
    yield
    config.set_datasets_dir(None)
    config.set_cache_dir(None)


# ------------------------------------------------------------ outputs before the work


def test_render_read_only_folder_named_before_the_work(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    # Tests may run as root, where a 0o555 folder is still writable: access() is faked.
    folder = tmp_path / "ro"
    folder.mkdir()
    real = os.access

    def no_write_in_ro(path: object, mode: int, **kwargs: object) -> bool:
        if mode & os.W_OK and os.path.abspath(os.fspath(path)) == str(folder):  # type: ignore[arg-type]
            return False
        return real(path, mode, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "access", no_write_in_ro)
    from brdfedit.render import context

    def no_render() -> None:
        raise AssertionError("rendered before the output was checked")

    monkeypatch.setattr(context, "create_headless_context", no_render)
    status, out, err = run_main("render", "chrome", "-o", str(folder / "x.png"), "--size", "8")
    one_line(status, err, f"-o {folder / 'x.png'}", "is not writable")
    assert out == "" and list(folder.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0o555 folder")
def test_render_chmod_555_folder(tmp_path: Path) -> None:
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        status, _, err = run_main("render", "chrome", "-o", str(folder / "x.png"), "--size", "8")
    finally:
        folder.chmod(0o755)
    one_line(status, err, "-o", "is not writable")
