#!/usr/bin/env bash
# Installs what a fresh Debian machine lacks and builds Trompe.
#   scripts/setup.sh          what serving needs (Embree, protoc, npm modules), then builds
#   scripts/setup.sh --test   also what the tests need (Chromium; redis-server for the cluster tests; podman, runc, netavark,
#                             aardvark-dns and iptables for the compose cluster test; the Python oracles, pyproj, pvlib and scipy,
#                             and the fixture tools in .venv)
#   scripts/setup.sh --test --no-build
#                             all that, but no Rust build: scripts/test.sh's `cargo test --release` builds the binaries
#                             with the tests' features, so that the workspace is compiled once, not twice
set -euo pipefail
cd "$(dirname "$0")/.."
build=1
[ "${2:-}" = "--no-build" ] && build=0

# mesa-vulkan-drivers and libvulkan1: lavapipe, the Vulkan device `trompe bench` composites with where there is no GPU.
# libproj-dev and proj-data: PROJ and its database for the importer's coordinate systems (Debian bookworm's PROJ 9.1;
# proj-sys generates its bindings to it with libclang, from libclang-dev).
packages=(libembree-dev protobuf-compiler pkg-config mesa-vulkan-drivers libvulkan1 libproj-dev proj-data libclang-dev)
[ "${1:-}" = "--test" ] && packages+=(chromium python3-venv redis-server podman runc netavark aardvark-dns iptables)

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

command -v cargo >/dev/null || { echo "error: Rust's cargo is not on PATH (install it from https://rustup.rs)" >&2; exit 1; }
command -v npm >/dev/null || { echo "error: npm is not on PATH (Node.js 20 or newer is needed)" >&2; exit 1; }

# Python oracles (pyproj for the importer, pvlib for the sun), in a virtual environment
# so the system Python stays untouched; reinstalled when the list changes.
if [ "${1:-}" = "--test" ]; then
  req=cluster/tests/oracles/requirements.txt
  if [ ! -f .venv/.installed ] || [ $req -nt .venv/.installed ]; then
    echo "==> Python oracles (.venv: $(grep -v '^#' $req | tr '\n' ' '))"
    python3 -m venv .venv
    .venv/bin/pip install -q -r $req
    touch .venv/.installed
  fi
fi

# npm modules: reinstall when the lock file is newer than the install.
if [ ! -f node_modules/.package-lock.json ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  echo "==> npm ci"
  npm ci --no-audit --no-fund
fi

echo "==> building the web client"
npm run build:web --silent
if [ $build = 1 ]; then
  echo "==> building trompe and trompe-bench (release)"
  cargo build --release --locked -p trompe-gateway -p trompe-bench
fi
