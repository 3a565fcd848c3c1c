#!/usr/bin/env bash
# Build the standalone one-folder app dist/brdfedit/ (run it as dist/brdfedit/brdfedit).
# Needs the project's .venv (made by scripts/bootstrap.sh if missing) with PyInstaller
# (the `app` extra, installed here if missing). The app is made from the wheel, so it
# holds exactly what an installed copy holds. Linux is tested; see brdfedit.spec for
# the untested macOS and Windows branches.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || bash scripts/bootstrap.sh
PY=${PYTHON:-.venv/bin/python}
"$PY" -c "import PyInstaller" 2>/dev/null || "$PY" -m pip install -q 'pyinstaller>=6.0'

# BRDFEDIT_BUILD_DIR / BRDFEDIT_DIST_DIR put the build's scratch and the app elsewhere
# (the packaging test builds into its own temporary folder).
work=${BRDFEDIT_BUILD_DIR:-build/pyinstaller}
dist=${BRDFEDIT_DIST_DIR:-dist}
rm -rf "$work" "$dist/brdfedit"
mkdir -p "$work"
"$PY" -m pip wheel -q --no-deps -w "$work/wheel" .
"$PY" -m pip install -q --no-deps --target "$work/pkg" "$work"/wheel/brdfedit-*.whl
case "$(uname -s)" in
  Darwin) "$PY" packaging/make_icon.py --out build/icon.png --icns ;;
  MINGW*|MSYS*|CYGWIN*) "$PY" packaging/make_icon.py --out build/icon.png --ico ;;
esac
# The wheel's copy comes first on the path, ahead of an editable install of the checkout.
pkg="$(realpath "$work/pkg")"
BRDFEDIT_PKG_DIR="$pkg" PYTHONPATH="$pkg" \
  "$PY" -m PyInstaller --noconfirm --log-level WARN \
  --distpath "$dist" --workpath "$work/work" packaging/brdfedit.spec
echo "built $dist/brdfedit/brdfedit ($(du -sh "$dist/brdfedit" | cut -f1))"
