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


# ----------------------------------------------- repeated or conflicting options


@pytest.fixture(scope="module")
def paint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("paint") / "bmp2.binary"
    status, _, err = run_main("preset", "blue-metallic-paint2", "-o", str(path))
    assert status == 0, err
    return path


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("edit", "{in}", "-o", "{out}", "--ab", "5,5", "--ab", "-5,-5"), ("--ab", "2 times")),
        (
            ("edit", "{in}", "-o", "{out}", "--chroma", "0", "--chroma", "1"),
            ("--chroma", "2 times"),
        ),
        (("gamut", "{in}", "-o", "{out}", "--keep", "glossy,glossy"), ("'glossy' given twice",)),
        (("gamut", "{in}", "-o", "{out}", "--keep", "glossy", "--keep", "glossy"), ("twice",)),
        (("gamut", "{in}", "-o", "{out}", "--keep", "all", "--keep", "glossy"), ("'all'",)),
        (("fit", "chrome", "--set", "glossy=-0.1", "--set", "glossy=0.3"), ("set twice",)),
        (("fit", "chrome", "--set", "glossy=0.3", "--hold", "glossy"), ("--hold 'glossy'",)),
        (("fit", "--all", "--set", "glossy=0.3"), ("fit --all takes no --set",)),
        (("fit", "--all", "--hold", "glossy"), ("fit --all takes no --hold",)),
    ],
)
def test_repeated_or_conflicting_options_are_refused(
    paint: Path, tmp_path: Path, args: tuple[str, ...], needles: tuple[str, ...]
) -> None:
    out = tmp_path / "out.binary"
    argv = [a.replace("{in}", str(paint)).replace("{out}", str(out)) for a in args]
    status, stdout, err = run_main(*argv)
    one_line(status, err, *needles)
    assert stdout == "" and not out.exists()


def test_gamut_keep_repeated_keeps_the_union(paint: Path, tmp_path: Path) -> None:
    import json

    out = tmp_path / "g.binary"
    argv = ["gamut", str(paint), "-o", str(out), "--json", "--keep", "glossy", "--keep", "bright"]
    status, stdout, err = run_main(*argv)
    assert status == 0, err
    assert json.loads(stdout)["keep"] == ["glossy", "bright"]


def test_edit_chroma_then_ab_both_applied(paint: Path, tmp_path: Path) -> None:
    from brdfedit.commands._common import open_materials

    for order in (("--chroma", "0", "--ab", "10,10"), ("--ab", "10,10", "--chroma", "0")):
        out = tmp_path / f"{order[0][2:]}.binary"
        status, _, err = run_main("edit", str(paint), "-o", str(out), *order)
        assert status == 0, err
        (material,) = open_materials([str(out)])
        # Grey (a* = b* = 0 for equal channels) tinted by (10, 10), read back from the file.
        _, a, b = material.colour()
        assert a == pytest.approx(10.0, abs=1.0) and b == pytest.approx(10.0, abs=1.0)
