#!/usr/bin/env bash
# Smoke-test the built app (dist/brdfedit/brdfedit, or the path given) the way the
# packaging test checks the wheel: --version, info on a preset, datasets check, a small
# render and the editor window's screenshot under Xvfb. It runs from an empty folder
# with no Python on PATH and no PYTHONPATH, so the app must stand alone; the data come
# from $BRDFEDIT_DATASETS (default ../shared/datasets beside the checkout).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
app="$(realpath "${1:-$here/dist/brdfedit/brdfedit}")"
export BRDFEDIT_DATASETS="${BRDFEDIT_DATASETS:-$(realpath "$here/../shared/datasets")}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
run() { env -u PYTHONPATH -u VIRTUAL_ENV PATH=/usr/bin:/bin "$@"; }
step() { echo "smoke: $*" >&2; }

step "--version";        run "$app" --version
step "info";             run "$app" info blue-fabric | head -4
step "datasets check";   run "$app" datasets check
step "render";           run "$app" render blue-fabric -o sphere.png --size 64 --spp 4 --quiet
test -s sphere.png
step "gui --screenshot"
if [ -n "${DISPLAY:-}" ]; then
  run "$app" gui blue-fabric --fresh --screenshot window.png --frames 3
else
  run xvfb-run -a -s "-screen 0 1600x1000x24" "$app" gui blue-fabric --fresh \
    --screenshot window.png --frames 3
fi
test -s window.png
if [ -n "${SMOKE_KEEP:-}" ]; then cp sphere.png window.png "$SMOKE_KEEP"/; fi
echo "smoke: all passed ($app)"
