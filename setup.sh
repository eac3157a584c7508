#!/usr/bin/env bash
# One-command set-up of ecflow_opt on a fresh Debian/Ubuntu machine (idempotent).
#   1. system libraries for headless MuJoCo rendering (OSMesa),
#   2. a virtual environment at .venv in the repository root,
#   3. torch==2.13.0 first (a bare `torch` requirement would pull a multi-GB CUDA build),
#   4. pip install -e ".[all]",
#   5. robosuite 1.5.2 without its pins (see pyproject.toml's robosuite extra).
# A second run checks each step and skips it when already satisfied.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

PYTHON=${PYTHON:-python3}
SUDO=""
if [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1; then SUDO="sudo"; fi

echo "[setup] system packages"
if ! ldconfig -p 2>/dev/null | grep -q "libOSMesa.so"; then
  if command -v apt-get >/dev/null 2>&1; then
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libosmesa6 >/dev/null
  else
    echo "[setup] warning: libOSMesa not found and apt-get unavailable; install OSMesa for headless rendering" >&2
  fi
fi

echo "[setup] virtual environment .venv"
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
VPY=.venv/bin/python

if ! "$VPY" -c "import torch, sys; sys.exit(0 if torch.__version__.startswith('2.13.0') else 1)" 2>/dev/null; then
  echo "[setup] torch==2.13.0 (CPU)"
  "$VPY" -m pip install -q --upgrade pip
  "$VPY" -m pip install -q "torch==2.13.0"
fi

stamp=.venv/.ecflow-opt-installed
want=$(cat pyproject.toml | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! "$VPY" -c "import ecflow_opt" 2>/dev/null; then
  echo "[setup] pip install -e .[all]"
  "$VPY" -m pip install -q -e ".[all]"
  echo "$want" > "$stamp"
fi
if ! "$VPY" -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('robosuite') is None)"; then
  echo "[setup] robosuite==1.5.2 (--no-deps)"
  "$VPY" -m pip install -q --no-deps "robosuite==1.5.2"
fi
echo "[setup] done: $("$VPY" -c 'import ecflow_opt; print("ecflow_opt", ecflow_opt.__version__)')"
