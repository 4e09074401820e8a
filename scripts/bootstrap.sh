#!/usr/bin/env bash
# Set up Suction Studio in ./.venv (idempotent): Python packages, and with --test the test extras
# plus Debian's chromium for the browser tests. Safe to run again; only missing parts install.
#
#   scripts/bootstrap.sh          runtime: torch (CPU), viser, open3d, opencv, trimesh, ...
#   scripts/bootstrap.sh --test   also pytest, hypothesis, playwright, /usr/bin/chromium and the
#                                 docs extra (mkdocs, mkdocs-material, mkdocstrings)
set -euo pipefail
cd "$(dirname "$0")/.."
want_test=0
[ "${1:-}" = "--test" ] && want_test=1
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "bootstrap: creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
pip() { .venv/bin/python -m pip "$@"; }
pip install -q --upgrade pip >/dev/null
# torch first and pinned: a bare 'torch' requirement would pull a multi-GB CUDA build.
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
  echo "bootstrap: installing torch==2.13.0 (CPU build)"
  pip install -q "torch==2.13.0" 2>&1 | grep -v "^WARNING: Location" || true
fi
extras=""
[ $want_test = 1 ] && extras="[test,docs]"
echo "bootstrap: installing suction-studio$extras (editable)"
pip install -q -e ".$extras" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "import torch, viser, open3d, cv2, trimesh, rosbags, studio" || {
  echo "bootstrap: import check failed" >&2; exit 1; }
if [ $want_test = 1 ] && [ ! -x /usr/bin/chromium ]; then
  if [ "$(id -u)" = 0 ]; then
    echo "bootstrap: installing Debian's chromium for the browser tests"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    echo "bootstrap: browser tests need /usr/bin/chromium: sudo apt-get install -y chromium" >&2
    exit 1
  fi
fi
echo "bootstrap: ready ($(.venv/bin/python -c 'import torch, viser; print("torch", torch.__version__, "viser", viser.__version__)'))"
