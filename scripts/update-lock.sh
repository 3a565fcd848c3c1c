#!/usr/bin/env bash
# Move the lock forward: resolve pyproject.toml's ranges (with the test, export, plots,
# cluster and app extras) to the newest versions for every platform and Python >= 3.10, pinned with
# hashes, into requirements-lock.txt. Review the diff, then run ./run-tests.sh (which
# installs the new lock) before committing: a new lock is a change like any other.
#   scripts/update-lock.sh                 re-resolve, keeping current pins where possible
#   scripts/update-lock.sh --upgrade       take the newest versions of everything
#   scripts/update-lock.sh --upgrade-package numpy   move one package
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/uv ] || bash scripts/bootstrap.sh
.venv/bin/uv pip compile pyproject.toml --universal --python-version 3.10 \
  --generate-hashes --no-header --extra test --extra export --extra plots --extra cluster --extra app \
  -o requirements-lock.txt -q "$@"
echo "update-lock: wrote requirements-lock.txt; run ./run-tests.sh before committing" >&2
