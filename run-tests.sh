#!/usr/bin/env bash
# Set up (first time only, exactly as requirements-lock.txt says), then run the linters and
# the whole test suite, the GUI tests included (each test process starts a private Xvfb),
# on every core (pytest-xdist). Nothing may be skipped here: BRDFEDIT_REQUIRE_ALL=1 makes
# a missing display, Xvfb, EGL, compute shader, glTF validator, Mitsuba or MaterialX a
# failure that names it. Extra arguments go to pytest (e.g. -n 0 for one process).
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/bootstrap.sh --test
export BRDFEDIT_REQUIRE_GL=1 BRDFEDIT_REQUIRE_ALL=1
.venv/bin/ruff check app tests benchmarks scripts
.venv/bin/ruff format --check app tests benchmarks scripts
.venv/bin/mypy
# --dist loadfile: a module runs in one process, so its module-scoped fixtures (fits,
# renders, solvers) are made once, not once per worker.
exec .venv/bin/python -m pytest -n auto --dist loadfile --durations=15 "$@"
