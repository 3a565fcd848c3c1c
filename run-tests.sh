#!/usr/bin/env bash
# Set up (first time only), then run the linters and the whole test suite, the GUI tests
# included (under a virtual screen when there is no display). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/bootstrap.sh --test
# Without a GL context the rendering tests fail instead of skipping quietly.
export BRDFEDIT_REQUIRE_GL=1
.venv/bin/ruff check app tests benchmarks
.venv/bin/ruff format --check app tests benchmarks scripts
.venv/bin/mypy
if [ -z "${DISPLAY:-}" ] && command -v xvfb-run >/dev/null; then
  exec xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python -m pytest "$@"
fi
exec .venv/bin/python -m pytest "$@"
