#!/usr/bin/env bash
# Installs what a fresh Debian machine lacks and builds Trompe.
#   scripts/setup.sh          what serving needs (Embree, protoc, npm modules), then builds
#   scripts/setup.sh --test   also what the tests need (Chromium; pvlib, the sun's oracle)
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(libembree-dev protobuf-compiler pkg-config)
[ "${1:-}" = "--test" ] && packages+=(chromium)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "==> installing ${missing[*]}"
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# pvlib (NREL SPA) is the oracle of cluster/tests/oracles/sun_pvlib.py.
if [ "${1:-}" = "--test" ] && ! python3 -c "import pvlib" 2>/dev/null; then
  echo "==> pip install pvlib"
  command -v python3 >/dev/null || { echo "error: python3 is not on PATH (the sun's oracle test needs it)" >&2; exit 1; }
  python3 -m pip install --quiet --disable-pip-version-check pvlib \
    || python3 -m pip install --quiet --disable-pip-version-check --break-system-packages pvlib
fi

command -v cargo >/dev/null || { echo "error: Rust's cargo is not on PATH (install it from https://rustup.rs)" >&2; exit 1; }
command -v npm >/dev/null || { echo "error: npm is not on PATH (Node.js 20 or newer is needed)" >&2; exit 1; }

# npm modules: reinstall when the lock file is newer than the install.
if [ ! -f node_modules/.package-lock.json ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  echo "==> npm ci"
  npm ci --no-audit --no-fund
fi

echo "==> building the web client"
npm run build:web --silent
echo "==> building trompe (release)"
cargo build --release --locked -p trompe-gateway
