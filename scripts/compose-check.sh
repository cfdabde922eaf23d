#!/usr/bin/env bash
# Validates docker-compose.yml with `docker compose config --quiet`, which
# needs no engine. The compose plugin is built once from the Go module proxy
# (about 4 minutes on 2 cores) and cached at ~/.docker/cli-plugins/docker-compose;
# later runs only validate (about a second).
set -euo pipefail
cd "$(dirname "$0")/.."
version=v2.40.3
plugin="$HOME/.docker/cli-plugins/docker-compose"
if [ ! -x "$plugin" ]; then
  command -v go >/dev/null || { echo "error: go is needed to build docker compose $version (or install the compose plugin at $plugin)" >&2; exit 1; }
  echo "==> building docker compose $version into $plugin (once)"
  dir=$(go mod download -json "github.com/docker/compose/v2@$version" | sed -n 's/^\s*"Dir": "\(.*\)",\?$/\1/p')
  [ -d "$dir" ] || { echo "error: go mod download gave no module folder for compose $version" >&2; exit 1; }
  mkdir -p "$(dirname "$plugin")"
  (cd "$dir" && go build -o "$plugin.partial" ./cmd) && mv "$plugin.partial" "$plugin"
fi
# The plugin binary also runs on its own, so no docker client is needed.
# The gateway listens on all addresses: no token, no cluster; nor without
# the Redis users' passwords and their hashes.
export TROMPE_TOKEN=compose-check-0123456789 TROMPE_REDIS_GATEWAY_PASSWORD=compose-check-gw TROMPE_REDIS_WORKER_PASSWORD=compose-check-wk
export TROMPE_REDIS_GATEWAY_PASSWORD_SHA256=$(printf %s "$TROMPE_REDIS_GATEWAY_PASSWORD" | sha256sum | cut -d' ' -f1)
export TROMPE_REDIS_WORKER_PASSWORD_SHA256=$(printf %s "$TROMPE_REDIS_WORKER_PASSWORD" | sha256sum | cut -d' ' -f1)
for secret in TROMPE_TOKEN TROMPE_REDIS_GATEWAY_PASSWORD TROMPE_REDIS_WORKER_PASSWORD TROMPE_REDIS_GATEWAY_PASSWORD_SHA256 TROMPE_REDIS_WORKER_PASSWORD_SHA256; do
  if env "$secret=" "$plugin" -f docker-compose.yml config --quiet 2>/dev/null; then
    echo "error: docker-compose.yml is valid without $secret" >&2
    exit 1
  fi
done
"$plugin" -f docker-compose.yml config --quiet
echo "docker-compose.yml is valid, and refused without TROMPE_TOKEN or a Redis password or its hash"
