#!/usr/bin/env bash
# Sets up what is missing, builds, and serves the campus on the embedded
# default (one process). Extra arguments go to `trompe serve`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec target/release/trompe serve --web-dir web/dist "$@"
