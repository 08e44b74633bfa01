#!/usr/bin/env bash
# Idempotent setup for a fresh machine: Debian libraries, a virtual environment in .venv,
# pwtf installed in editable mode with its pinned dependencies. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")"
VENV="${PWTF_VENV:-.venv}"

# open3d needs libusb and libgomp; video I/O via ffmpeg comes with imageio-ffmpeg; the report's
# browser test uses Debian's chromium (PWTF_NO_BROWSER=1 skips it).
need=()
for lib in libusb-1.0.so.0 libgomp.so.1 libGL.so.1; do
  ldconfig -p | grep -q "$lib" || need+=("$lib")
done
pkgs=(libusb-1.0-0 libgomp1 libgl1)
if [ -z "${PWTF_NO_BROWSER:-}" ] && ! command -v chromium >/dev/null 2>&1; then
  need+=(chromium); pkgs+=(chromium)
fi
if [ ${#need[@]} -gt 0 ]; then
  echo "[setup] installing Debian packages for: ${need[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${pkgs[@]}" >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV"
  python3 -m venv "$VENV"
fi
stamp="$VENV/.pwtf-installed"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  echo "[setup] installing pwtf and its pinned dependencies (a few minutes the first time)"
  # (the local package mirror prints one harmless warning per package: filtered)
  set +e
  "$VENV/bin/python" -m pip install -q -e ".[dev]" 2>&1 | grep -v "is ignored: it is neither"
  rc=${PIPESTATUS[0]}
  set -e
  [ "$rc" -eq 0 ] || { echo "[setup] pip install failed ($rc)" >&2; exit "$rc"; }
  touch "$stamp"
fi
# DVC needs a git repository; a copy without one still runs its stages.
git rev-parse --git-dir >/dev/null 2>&1 || git init -q
echo "[setup] ready: $VENV/bin/python $("$VENV/bin/python" -c 'import pwtf; print(pwtf.__version__)')"
