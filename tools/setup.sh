#!/usr/bin/env bash
# One-shot set-up for a fresh machine: system library for Open3D, virtual environment,
# torch 2.13.0 (CPU build from local disk) first, then this package with its dev extra.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PYTHON=${PYTHON:-python3}

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "[setup] installing libusb-1.0-0 (needed by Open3D)"
        apt-get install -y -qq libusb-1.0-0 >/dev/null 2>&1 || { apt-get update -qq >/dev/null && apt-get install -y -qq libusb-1.0-0 >/dev/null; }
    else
        echo "[setup] Open3D needs the system library libusb-1.0-0; install it with:" >&2
        echo "        sudo apt-get install -y libusb-1.0-0" >&2
        exit 1
    fi
fi

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null
# torch first, pinned: a range would pull a multi-GB CUDA build from the index.
"$VENV/bin/python" -c "import torch" 2>/dev/null || "$VENV/bin/pip" install -q --disable-pip-version-check torch==2.13.0
"$VENV/bin/pip" install -q --disable-pip-version-check -e ".[dev]"
touch "$VENV/.installed"
echo "[setup] ready: $VENV (source $VENV/bin/activate for m3d2 / bsg, or call $VENV/bin/m3d2, $VENV/bin/bsg)"
