#!/usr/bin/env bash
# Brings docker-compose.yml up for real through podman, with no registry:
# the local build (trompe, redis-server, the shared libraries they link,
# web/dist) is packed into images with `podman import`, compose talks to
# podman's Docker API socket, and the headless client of
# gateway/tests/cluster.rs receives impostors from the containers.
# Needs root, podman, runc, and netavark with aardvark-dns so containers find
# each other by service name (apt-get install podman runc netavark
# aardvark-dns, which scripts/setup.sh --test installs); scripts/test.sh runs it.
#   scripts/compose-e2e.sh [--keep]     --keep leaves the cluster running
set -euo pipefail
cd "$(dirname "$0")/.."
for c in podman runc redis-server; do
  command -v "$c" >/dev/null || { echo "error: $c is not installed" >&2; exit 1; }
done
[ -x /usr/lib/podman/netavark ] && [ -x /usr/lib/podman/aardvark-dns ] || { echo "error: netavark and aardvark-dns are not installed" >&2; exit 1; }
scripts/compose-check.sh
[ -x target/release/trompe ] && [ -f web/dist/index.html ] || TROMPE_SKIP_SETUP= scripts/setup.sh
compose="$HOME/.docker/cli-plugins/docker-compose"

work=$(mktemp -d -t trompe-compose.XXXXXX)
export CONTAINERS_CONF="$work/containers.conf"
cat >"$CONTAINERS_CONF" <<'CONF'
[containers]
default_ulimits = ["nofile=20000:20000","nproc=4096:4096"]
[engine]
runtime = "runc"
[network]
network_backend = "netavark"
CONF

echo "==> packing the local build into images (podman import)"
root="$work/rootfs"
mkdir -p "$root/usr/local/bin" "$root/srv/trompe/web" "$root/tmp" "$root/etc"
cp target/release/trompe "$(command -v redis-server)" "$root/usr/local/bin/"
for lib in $(ldd target/release/trompe "$(command -v redis-server)" | awk '/=>/ { print $3 } /ld-linux/ && !/=>/ { print $1 }' | sort -u); do
  mkdir -p "$root$(dirname "$lib")"
  cp -L "$lib" "$root$lib"
done
cp -r web/dist/. "$root/srv/trompe/web/"
echo "root:x:0:0:root:/:/usr/local/bin/trompe" >"$root/etc/passwd"
tar -C "$root" -cf "$work/rootfs.tar" .
podman import --change 'ENV PATH=/usr/local/bin' --change 'ENTRYPOINT ["/usr/local/bin/trompe"]' "$work/rootfs.tar" localhost/trompe:local >/dev/null
podman import --change 'ENV PATH=/usr/local/bin' "$work/rootfs.tar" localhost/trompe-redis:local >/dev/null

sock="$work/podman.sock"
podman system service --time=0 "unix://$sock" &
service=$!
for _ in $(seq 50); do [ -S "$sock" ] && break; sleep 0.1; done
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
export DOCKER_HOST="unix://$sock" DOCKER_BUILDKIT=0 TROMPE_IMAGE=localhost/trompe:local TROMPE_REDIS_IMAGE=localhost/trompe-redis:local TROMPE_PORT=$port TROMPE_TOKEN=open-sesame-0123456789 \
  TROMPE_REDIS_GATEWAY_PASSWORD=$(openssl rand -hex 16) TROMPE_REDIS_WORKER_PASSWORD=$(openssl rand -hex 16)
export TROMPE_REDIS_GATEWAY_PASSWORD_SHA256=$(printf %s "$TROMPE_REDIS_GATEWAY_PASSWORD" | sha256sum | cut -d' ' -f1) \
  TROMPE_REDIS_WORKER_PASSWORD_SHA256=$(printf %s "$TROMPE_REDIS_WORKER_PASSWORD" | sha256sum | cut -d' ' -f1)
# Redis's command line shows the hashes only.
project=trompe-e2e
down() {
  "$compose" -p $project -f docker-compose.yml logs --no-color >"$work/compose.log" 2>&1 || true
  [ "${1:-}" = --keep ] || "$compose" -p $project -f docker-compose.yml down -t 2 >/dev/null 2>&1 || true
  kill $service 2>/dev/null || true
  echo "compose logs: $work/compose.log"
}
trap 'down "${1:-}"' EXIT

echo "==> docker compose up (podman), gateway on port $port"
"$compose" -p $project -f docker-compose.yml up -d --no-build
for _ in $(seq 120); do
  "$compose" -p $project -f docker-compose.yml logs gateway 2>/dev/null | grep -q "Open http" && break
  sleep 1
done
"$compose" -p $project -f docker-compose.yml ps
redis_args=$(podman inspect --format '{{.Args}}' "$("$compose" -p $project -f docker-compose.yml ps -q redis)")
for pw in "$TROMPE_REDIS_GATEWAY_PASSWORD" "$TROMPE_REDIS_WORKER_PASSWORD"; do
  if grep -qF -- "$pw" <<<"$redis_args"; then
    echo "error: a Redis password is on redis-server's command line" >&2
    exit 1
  fi
done
grep -qF -- "#$TROMPE_REDIS_GATEWAY_PASSWORD_SHA256" <<<"$redis_args" || { echo "error: redis-server was not given the gateway's password hash" >&2; exit 1; }
echo "==> a headless client against the containers"
TROMPE_GATEWAY_PORT=$port cargo test --release --locked -p trompe-gateway --test cluster -- --ignored --nocapture a_compose_cluster_serves_impostors
