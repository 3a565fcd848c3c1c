#!/usr/bin/env bash
# Install what brdfedit needs on a fresh Debian machine: system GL/X libraries and a
# virtual screen (apt, when root), then a .venv in the repository root with brdfedit.
# Safe to run again: each step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(xvfb xauth libegl1 libegl-mesa0 libgl1 libglx-mesa0 libgl1-mesa-dri libgbm1
  libx11-6 libxrandr2 libxinerama1 libxcursor1 libxi6 libxxf86vm1 libxext6)

missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for pkg in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "bootstrap: installing system packages: ${missing[*]}" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "bootstrap: please install these packages: ${missing[*]}" >&2
  fi
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "bootstrap: creating .venv" >&2
  "$PY" -m venv .venv
fi
stamp=.venv/.brdfedit-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  echo "bootstrap: installing brdfedit into .venv" >&2
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e '.[test]'
  touch "$stamp"
fi

# The Khronos glTF validator (npm), used by the export tests, into .node/ (ignored by git).
if command -v npm >/dev/null 2>&1; then
  if [ ! -f .node/node_modules/gltf-validator/package.json ]; then
    echo "bootstrap: installing gltf-validator into .node/" >&2
    mkdir -p .node
    npm install --silent --no-audit --no-fund --prefix .node gltf-validator@2.0.0-dev.3.10 >/dev/null
  fi
else
  echo "bootstrap: npm not found; the glTF export tests will be skipped" >&2
fi
