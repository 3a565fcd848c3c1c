"""``--plots DIR`` of ``analysis`` and ``functionals report --model``: the overwrite rule
before the work, all-or-nothing writes, and a missing DIR created."""

from __future__ import annotations

import errno
import subprocess
from pathlib import Path

import pytest

from brdfedit.commands import analysis as analysis_command
from brdfedit.commands import analytic_report
from cli_helpers import run_cli

PNG = b"\x89PNG\r\n\x1a\n"
FIG14 = [f"fig14-ggx-blue-fabric-{a}.png" for a in analytic_report.PLOT_ATTRIBUTES]


def _refused(proc: subprocess.CompletedProcess[str], needle: str) -> None:
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert proc.stdout == ""


def test_functionals_plots_refuse_a_symlink_to_an_input_like_file(tmp_path: Path) -> None:
    victim = tmp_path / "victim.binary"
    victim.write_bytes(b"precious")
    plots = tmp_path / "figs"
    plots.mkdir()
    (plots / FIG14[2]).symlink_to(victim)
    _refused(run_cli("functionals", "report", "--model", "ggx", "--plots", str(plots)), "--force")
    assert victim.read_bytes() == b"precious"
    assert sorted(p.name for p in plots.iterdir()) == [FIG14[2]]  # nothing else written


def test_functionals_plots_need_force_to_overwrite(tmp_path: Path) -> None:
    (tmp_path / FIG14[0]).write_bytes(b"old")
    proc = run_cli("functionals", "report", "--model", "ggx", "--plots", str(tmp_path))
    _refused(proc, "file exists (use --force to overwrite)")
    assert (tmp_path / FIG14[0]).read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == [FIG14[0]]
    proc = run_cli("functionals", "report", "--model", "ggx", "--plots", str(tmp_path), "--force")
    assert proc.returncode == 0, proc.stderr
    assert all((tmp_path / n).read_bytes()[:8] == PNG for n in FIG14)


def test_functionals_plots_create_a_missing_folder(tmp_path: Path) -> None:
    args = ("functionals", "report", "--model", "ggx", "--plots", "figs/deeper/")
    proc = run_cli(*args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (tmp_path / "figs" / "deeper").iterdir()) == sorted(FIG14)


@pytest.mark.parametrize("command", [("analysis",), ("functionals", "report", "--model", "ggx")])
def test_plots_folder_that_is_a_file(tmp_path: Path, command: tuple[str, ...]) -> None:
    (tmp_path / "figs").write_text("a file")
    _refused(run_cli(*command, "--plots", str(tmp_path / "figs")), "not a folder")
    _refused(run_cli(*command, "--plots", str(tmp_path / "figs" / "sub")), "not a folder")


def test_analysis_plots_all_or_nothing_on_a_full_disk(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from matplotlib.figure import Figure

    from brdfedit import cli

    real = Figure.savefig
    calls = []

    def fifth_fails(self: Figure, fname: object, *args: object, **kwargs: object) -> None:
        calls.append(fname)
        if len(calls) == 5:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", fifth_fails)
    assert cli.main(["analysis", "--plots", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err and len(err.strip().splitlines()) == 1
    assert len(calls) == 5
    assert list(tmp_path.iterdir()) == []  # none of the 9 figures, no temporary file


def test_analysis_plots_create_a_missing_folder(tmp_path: Path) -> None:
    proc = run_cli("analysis", "--plots", "figs/", "--cluster", "acrylic", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == sorted(["fig7-acrylic.png", *analysis_command.PLOT_FILES])
    assert all((tmp_path / "figs" / n).read_bytes()[:8] == PNG for n in names)
    _refused(
        run_cli("analysis", "--plots", "figs", "--cluster", "acrylic", cwd=tmp_path), "--force"
    )


def test_analysis_cluster_named_twice(tmp_path: Path) -> None:
    proc = run_cli("analysis", "--cluster", "acrylic", "--cluster", "acrylic")
    _refused(proc, "--cluster acrylic: named more than once")
