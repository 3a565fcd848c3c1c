#!/usr/bin/env bash
# Install what brdfedit needs on a fresh Debian machine, exactly as locked:
#   - system GL/X libraries and a virtual screen (apt, when root);
#   - .venv in the repository root holding exactly requirements-lock.txt (pinned, hashed),
#     and brdfedit itself as an editable install;
#   - with --test: node/npm (apt, when root) and the Khronos glTF validator pinned by
#     tests/node/package-lock.json, into .node/.
# When something cannot be installed it stops with one line saying what to install.
# Safe to run again: each step is skipped when already done. The lock moves forward
# only through scripts/update-lock.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

want_test=0
for arg in "$@"; do
  case "$arg" in
    --test) want_test=1 ;;
    *) echo "bootstrap: unknown option $arg (expected --test)" >&2; exit 2 ;;
  esac
done

LOCK=requirements-lock.txt
APT_PACKAGES=(xvfb xauth libegl1 libegl-mesa0 libgl1 libglx-mesa0 libgl1-mesa-dri libgbm1
  libx11-6 libxrandr2 libxinerama1 libxcursor1 libxi6 libxxf86vm1 libxext6)

missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for pkg in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
  done
fi
PY=${PYTHON:-python3}
# Debian's Python makes venvs only with python3-venv (ensurepip) installed.
if ! "$PY" -c "import ensurepip, venv" >/dev/null 2>&1; then
  missing+=(python3-venv)
fi
if [ "$want_test" = 1 ] && ! command -v npm >/dev/null 2>&1; then
  missing+=(nodejs npm)
fi
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "bootstrap: installing system packages: ${missing[*]}" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "bootstrap: install these system packages first (as root): ${missing[*]}" >&2
    exit 1
  fi
fi

if [ ! -x .venv/bin/python ]; then
  echo "bootstrap: creating .venv" >&2
  "$PY" -m venv .venv
fi

# The stamp holds the hash of what was installed: the lock and the project's metadata.
stamp=.venv/.brdfedit-installed
want=$(cat "$LOCK" pyproject.toml | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "bootstrap: installing the locked packages into .venv" >&2
  # uv comes from the lock too (its own pinned, hashed entry), then makes the venv
  # equal to the lock: missing packages installed, others removed, versions corrected.
  uv_req=$(mktemp)
  trap 'rm -f "$uv_req"' EXIT
  awk '/^uv==/{p=1} p{print} p && !/\\$/{exit}' "$LOCK" >"$uv_req"
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps \
    --require-hashes -r "$uv_req"
  .venv/bin/uv pip sync -q --python .venv/bin/python --require-hashes "$LOCK"
  .venv/bin/uv pip install -q --python .venv/bin/python --no-deps --no-build-isolation -e .
  echo "$want" >"$stamp"
fi

# The Khronos glTF validator (npm), used by the export tests, into .node/ (ignored by git).
if [ "$want_test" = 1 ]; then
  node_lock=tests/node/package-lock.json
  if ! cmp -s "$node_lock" .node/package-lock.json 2>/dev/null \
    || [ ! -f .node/node_modules/gltf-validator/package.json ]; then
    echo "bootstrap: installing the glTF validator into .node/" >&2
    mkdir -p .node
    cp tests/node/package.json "$node_lock" .node/
    npm ci --silent --no-audit --no-fund --prefix .node >/dev/null
  fi
fi
