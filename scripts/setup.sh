#!/usr/bin/env bash
# Idempotent set-up for `make test` and `make demo` on Debian/Ubuntu:
#   1. system libraries: libLLVM >= 19 for Dr.Jit (Sionna RT) and libusb-1.0 for open3d,
#      installed with apt-get when running as root (or with passwordless sudo), otherwise
#      the exact command to run is printed and the script fails;
#   2. a virtual environment in .venv;
#   3. `pip install -e .[dev,e2e]`, repeated only when pyproject.toml changed.
# Quick (well under a second) when everything is already in place.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
if ! command -v "$PY" >/dev/null 2>&1; then
    echo "setup: $PY not found; install Python 3.10 or newer (e.g. apt-get install python3 python3-venv)" >&2
    exit 1
fi
if ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)'; then
    echo "setup: meshtwin needs Python >= 3.10, $PY is $("$PY" -V 2>&1)" >&2
    exit 1
fi

# --- 1. system libraries ------------------------------------------------------------------------
missing=()
if ! "$PY" meshtwin/_llvm.py >/dev/null 2>&1; then
    missing+=(libllvm19)
fi
if ! { ldconfig -p 2>/dev/null || /sbin/ldconfig -p 2>/dev/null; } | grep -q 'libusb-1\.0\.so\.0'; then
    missing+=(libusb-1.0-0)
fi
if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ]; then SUDO=(); elif sudo -n true 2>/dev/null; then SUDO=(sudo -n); else SUDO=(none); fi
    if [ "${SUDO[*]-}" = none ] || ! command -v apt-get >/dev/null 2>&1; then
        echo "setup: missing system packages: ${missing[*]}" >&2
        echo "setup: install them with:  sudo apt-get install -y ${missing[*]}" >&2
        echo "setup: (or set DRJIT_LIBLLVM_PATH to a libLLVM of version 19 or newer)" >&2
        exit 1
    fi
    echo "setup: installing system packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    if ! "${SUDO[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null; then
        "${SUDO[@]}" apt-get update -q >/dev/null
        "${SUDO[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null
    fi
    if ! "$PY" meshtwin/_llvm.py >/dev/null; then
        echo "setup: libLLVM >= 19 is still not found after installing ${missing[*]}" >&2
        exit 1
    fi
fi

# --- 2. virtual environment ---------------------------------------------------------------------
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv"
    "$PY" -m venv .venv
fi

# --- 3. Python packages -------------------------------------------------------------------------
stamp=.venv/.meshtwin-install-stamp
want=$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "setup: installing meshtwin and its dependencies into .venv (a few minutes the first time)"
    .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip
    .venv/bin/python -m pip install -q --disable-pip-version-check -e '.[dev,e2e]'
    echo "$want" > "$stamp"
fi
