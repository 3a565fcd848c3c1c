"""Running the ``brdfedit`` command, as a subprocess or in process, for the CLI tests."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

from brdfedit import cli

__all__ = ["brdfedit_command", "one_line", "run_cli", "run_main"]


def brdfedit_command() -> list[str]:
    """The installed console script next to this interpreter (else ``python -m``)."""
    script = Path(sys.executable).with_name("brdfedit")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "brdfedit.cli"]


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``brdfedit ARGS`` as a subprocess with this process's environment."""
    return subprocess.run(
        [*brdfedit_command(), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=dict(os.environ),
        timeout=600,
        check=False,
    )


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
    """The one line of a refusal (exit 2, no traceback or warning) holding ``needles``."""
    assert status == 2, (status, err)
    assert "Traceback" not in err and "Warning" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]
