"""Running the ``brdfedit`` command as a subprocess, for the CLI tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

__all__ = ["brdfedit_command", "run_cli"]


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
