#!/usr/bin/env bash
# Idempotent set-up: Debian libraries for headless rendering and open3d, a .venv with the pinned
# CPU torch, then the project in editable mode with its dev extras (BINPICK_EXTRAS=dev,ray adds Ray), every
# package at the version in scripts/constraints.txt (the environment the README's figures come from;
# BINPICK_CONSTRAINTS=none installs the newest versions pyproject.toml allows instead).
# A second run with nothing to do finishes in seconds.
set -euo pipefail
cd "$(dirname "$0")/.."

DEBIAN_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libusb-1.0-0 libgomp1)
TORCH_PIN="torch==2.13.0"
EXTRAS="${BINPICK_EXTRAS:-dev}"  # CI adds ray: BINPICK_EXTRAS=dev,ray
CONSTRAINTS="${BINPICK_CONSTRAINTS:-scripts/constraints.txt}"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3

missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for pkg in "${DEBIAN_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $PYTHON"
  "$PYTHON" -m venv .venv
fi

stamp=.venv/.binpick-setup-stamp
constraint_args=()
if [ "$CONSTRAINTS" != "none" ]; then
  [ -f "$CONSTRAINTS" ] || { echo "[setup] no constraints file '$CONSTRAINTS' (BINPICK_CONSTRAINTS=none for none)" >&2; exit 1; }
  constraint_args=(-c "$CONSTRAINTS")
fi
want=$( (cat pyproject.toml scripts/setup.sh; [ "$CONSTRAINTS" != "none" ] && cat "$CONSTRAINTS"; echo "$TORCH_PIN $EXTRAS $CONSTRAINTS") | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi

if ! .venv/bin/python -c "import torch, sys; sys.exit(0 if torch.__version__.startswith('2.13.0') else 1)" 2>/dev/null; then
  echo "[setup] installing $TORCH_PIN (CPU build)"
  .venv/bin/pip install -q "$TORCH_PIN"
fi
echo "[setup] installing binpick (editable, with extras: $EXTRAS; constraints: $CONSTRAINTS)"
.venv/bin/pip install -q "${constraint_args[@]}" -e ".[$EXTRAS]"
echo "$want" > "$stamp"
echo "[setup] done"
