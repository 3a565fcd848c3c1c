"""Entry point of the standalone app (PyInstaller): the ``brdfedit`` command line."""

from __future__ import annotations

import multiprocessing
import sys

from brdfedit.cli import main

if __name__ == "__main__":
    multiprocessing.freeze_support()  # no-op except in frozen Windows builds
    sys.exit(main())
