#!/usr/bin/env bash
# Mutation testing: plants one small bug at a time in the code and counts how
# many the tests catch. Too slow for CI (minutes per part); run by hand.
#   scripts/mutants.sh web    StrykerJS on the web client's draw order, motion
#                             blur, matrix root and impostor cache (about 6
#                             minutes on 2 cores); config: web/stryker.config.mjs
#   scripts/mutants.sh rust   cargo-mutants on the director, near field, impostor
#                             planes, penumbra, sky light and sky model (an
#                             hour or more on 2 cores: narrow it with --re)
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

# The Rust functions where a wrong number still renders a plausible picture:
# the director (priority, eq. 3/4, prediction, the cut), the near field,
# impostor planes and key points, the penumbra profile and sky light, the sky
# model. Each mutant is one function body or operator changed.
RUST_FILES=(
  cluster/director/src/lib.rs
  cluster/director/src/nearfield.rs
  cluster/core/src/impostor.rs
  cluster/render/src/penumbra.rs
  cluster/render/src/skylight.rs
  cluster/core/src/sky/atmosphere.rs
)
# The crates those files are in, whose library unit tests judge the mutants.
RUST_PACKAGES=(trompe-core trompe-render trompe-director)

# cargo-mutants on a commit (MUTANTS_REV, default HEAD), in a disposable
# clone under target/mutants (its build is kept there, so later runs rebuild
# only what a mutant touches), running those crates' library unit
# tests in the release profile whose names match MUTANTS_TESTS (default: all
# of them). Extra arguments go to cargo-mutants, e.g.
#   MUTANTS_TESTS="director nearfield penumbra light" scripts/mutants.sh rust --re '(disk_fraction|is_near)( ->|$)'
rust_mutants() {
  echo "==> rust: cargo-mutants (${RUST_FILES[*]})"
  command -v cargo-mutants >/dev/null || cargo install --locked cargo-mutants
  local tree=target/mutants/tree outdir="$PWD/target/mutants"
  local rev
  rev=$(git rev-parse "${MUTANTS_REV:-HEAD}")
  [ -d "$tree/.git" ] || { rm -rf "$tree" && git clone -q --no-hardlinks "$PWD" "$tree"; }
  git -C "$tree" fetch -q "$PWD" && git -C "$tree" reset -q --hard "$rev"
  echo "    at $(git -C "$tree" log --oneline -1)"
  # The Sky.js port's test reads three.js from node_modules.
  [ -e "$tree/node_modules" ] || ln -s "$PWD/node_modules" "$tree/node_modules"
  local files=() packages=()
  for f in "${RUST_FILES[@]}"; do files+=(--file "$f"); done
  for p in "${RUST_PACKAGES[@]}"; do packages+=(--package "$p"); done
  (cd "$tree" && cargo mutants --in-place "${packages[@]}" "${files[@]}" \
      --profile release --timeout-multiplier 4 --minimum-test-timeout 120 --output "$outdir" "$@" \
      -- --lib -- ${MUTANTS_TESTS:-}) || true
  local out=target/mutants/mutants.out
  echo "==> rust: mutation score ($out)"
  python3 - "$out" <<'PY'
import json, pathlib, sys
out = pathlib.Path(sys.argv[1])
outcomes = json.loads((out / "outcomes.json").read_text())
by_file = {}
for o in outcomes["outcomes"]:
    scen = o["scenario"]
    if not isinstance(scen, dict) or "Mutant" not in scen:
        continue
    m = scen["Mutant"]
    f = m["file"]
    summary = o["summary"]
    by_file.setdefault(f, {}).setdefault(summary, 0)
    by_file[f][summary] += 1
for f, c in sorted(by_file.items()):
    caught = c.get("CaughtMutant", 0)
    missed = c.get("MissedMutant", 0)
    timeout = c.get("Timeout", 0)
    unviable = c.get("Unviable", 0)
    tested = caught + missed + timeout
    score = 100.0 * (caught + timeout) / tested if tested else 0.0
    print(f"{f}: {score:.1f}% ({caught} caught, {timeout} timed out, {missed} missed, {unviable} unviable)")
print(f"missed mutants: {out / 'missed.txt'}")
PY
}

case "${1:-}" in
  web) web_mutants ;;
  rust) shift; rust_mutants "$@" ;;
  "")
    web_mutants
    rust_mutants
    ;;
  *)
    echo "usage: scripts/mutants.sh [web|rust]" >&2
    exit 2
    ;;
esac
