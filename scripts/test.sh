#!/usr/bin/env bash
# Sets up what is missing and runs every test: formatting and lints (rustfmt,
# clippy, eslint, prettier, function length), Rust (unit and integration),
# the sun against pvlib, the blur's matrix root against scipy, the bench's smoke run and numerics table, web unit tests,
# the end-to-end frame tests in Chromium, and docker-compose.yml, validated and brought up for real
# through podman with a headless client.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --test --no-build
echo "==> formatting and lints: rustfmt, clippy, eslint and prettier, function length"
cargo fmt --all --check
# In the release profile, so that the build scripts and proc macros it compiles are the test build's.
cargo clippy --release --locked --workspace --all-targets -- -D warnings
npm run lint --silent
python3 scripts/long-functions.py
echo "==> Rust tests (and the release binaries the later steps run)"
cargo test --release --locked --workspace
echo "==> the sun against pvlib (NREL SPA)"
.venv/bin/python cluster/tests/oracles/sun_pvlib.py --bin "$PWD/target/release/trompe"
echo "==> the motion blur's matrix root against scipy"
.venv/bin/python cluster/tests/oracles/matrix_root_scipy.py
echo "==> bench smoke run (every part of trompe bench on a tiny budget)"
rm -rf target/bench/smoke
target/release/trompe bench --smoke --out target/bench/smoke
python3 bench/check-summary.py target/bench/smoke
echo "==> numerics table (trompe bench numerics: the suite cargo test ran, written as Markdown and JSON)"
target/release/trompe bench numerics --out target/bench/numerics
echo "==> web unit tests"
npm run test:web --silent
echo "==> docker-compose.yml up through podman, a headless client against its gateway"
scripts/compose-e2e.sh
echo "==> end-to-end tests"
TROMPE_BIN="$PWD/target/release/trompe" npm run test:e2e --silent
echo "==> all tests passed"
