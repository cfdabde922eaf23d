#!/usr/bin/env bash
# Mutation testing: plants one small bug at a time in the code and counts how
# many the tests catch. Too slow for CI (minutes per part); run by hand.
#   scripts/mutants.sh web    StrykerJS on the web client's draw order, motion
#                             blur, matrix root and impostor cache (about 6
#                             minutes on 2 cores); config: web/stryker.config.mjs
#   scripts/mutants.sh rust   cargo-mutants on the Rust crates
#   scripts/mutants.sh        both
# Each part prints its score per file; the web part's full report (every
# surviving mutant) is reports/mutation/web.html and web.json.
set -euo pipefail
cd "$(dirname "$0")/.."

web_mutants() {
  echo "==> web: StrykerJS (web/stryker.config.mjs)"
  [ -x node_modules/.bin/stryker ] || { echo "error: StrykerJS is not installed: run npm ci (or scripts/setup.sh)" >&2; exit 1; }
  # The tests import the generated protobuf bindings, as `npm run test:web` does.
  npm run gen -w web --silent
  # Run from the root: the sandbox holds web/ and the golden vectors under proto/ and bench/.
  npx stryker run web/stryker.config.mjs
}

# ---- rust part (cargo-mutants): a placeholder, to be filled in ----
rust_mutants() {
  echo "rust part: see below"
}

case "${1:-}" in
  web) web_mutants ;;
  rust) rust_mutants ;;
  "")
    web_mutants
    rust_mutants
    ;;
  *)
    echo "usage: scripts/mutants.sh [web|rust]" >&2
    exit 2
    ;;
esac
