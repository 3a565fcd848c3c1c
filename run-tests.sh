#!/usr/bin/env bash
# Set up (first time only), then run the linters and the whole test suite, the GUI tests
# included (under a virtual screen when there is no display). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/bootstrap.sh
# Without a GL context the rendering tests fail instead of skipping quietly.
export BRDFEDIT_REQUIRE_GL=1
.venv/bin/ruff check app tests benchmarks
.venv/bin/mypy
run_pytest() {
  if [ -z "${DISPLAY:-}" ] && command -v xvfb-run >/dev/null; then
    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python -m pytest "$@"
  else
    .venv/bin/python -m pytest "$@"
  fi
}
# The renderer's own tests run in a process of their own: in one long process, GL
# state left in the shared headless context by earlier modules (not yet tracked down)
# made every later draw fail with GL_INVALID_OPERATION.
status=0
run_pytest --ignore=tests/test_render.py "$@" || status=$?
run_pytest tests/test_render.py "$@" || status=$?
exit $status
