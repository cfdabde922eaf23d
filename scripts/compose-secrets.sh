#!/usr/bin/env bash
# Writes the secrets docker-compose.yml needs into .env (which compose reads
# by itself), readable by its owner only: the page's token, and a password
# per Redis user with its SHA-256. Redis is given the hashes only, so its
# container's command line (which every user of the machine can read) shows
# no password; the gateway and the workers have theirs in their environment.
#   scripts/compose-secrets.sh           writes .env unless it exists
#   scripts/compose-secrets.sh --force   replaces it
set -euo pipefail
cd "$(dirname "$0")/.."
env_file=.env
if [ -e "$env_file" ] && [ "${1:-}" != --force ]; then
  echo "$env_file exists (scripts/compose-secrets.sh --force replaces it)" >&2
  exit 0
fi
command -v openssl >/dev/null || { echo "error: openssl is needed for random secrets" >&2; exit 1; }
command -v sha256sum >/dev/null || { echo "error: sha256sum (coreutils) is needed" >&2; exit 1; }
sha256() { printf '%s' "$1" | sha256sum | cut -d' ' -f1; }
token=$(openssl rand -hex 16)
gateway=$(openssl rand -hex 16)
worker=$(openssl rand -hex 16)
umask 077
cat >"$env_file.partial" <<ENV
TROMPE_TOKEN=$token
TROMPE_REDIS_GATEWAY_PASSWORD=$gateway
TROMPE_REDIS_GATEWAY_PASSWORD_SHA256=$(sha256 "$gateway")
TROMPE_REDIS_WORKER_PASSWORD=$worker
TROMPE_REDIS_WORKER_PASSWORD_SHA256=$(sha256 "$worker")
ENV
mv "$env_file.partial" "$env_file"
echo "wrote $env_file; after docker compose up, open http://127.0.0.1:${TROMPE_PORT:-8080}/?token=$token"
