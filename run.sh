#!/usr/bin/env bash
# The main job: set up (first time only) and open the editor on a default material.
# Without a display it runs under a virtual screen (Xvfb). Extra arguments go to brdfedit.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/bootstrap.sh
if .venv/bin/brdfedit --help | grep -q " gui "; then
  if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ] && command -v xvfb-run >/dev/null; then
    exec xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/brdfedit gui "$@"
  fi
  exec .venv/bin/brdfedit gui "$@"
fi
# Without the editor: a demonstration of the engine.
.venv/bin/brdfedit space build
.venv/bin/brdfedit preset blue-metallic-paint2 -o blue-metallic-paint2.binary --force
.venv/bin/brdfedit info blue-metallic-paint2.binary
