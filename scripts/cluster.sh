#!/usr/bin/env bash
# The docker-compose topology as local processes: redis-server, N render
# workers (`trompe worker`) and one gateway (`trompe serve --redis`), all
# stopped together with Ctrl-C. Builds first, as scripts/run.sh does.
#   scripts/cluster.sh [--workers N] [--redis-port P] [trompe serve arguments...]
set -euo pipefail
cd "$(dirname "$0")/.."
workers=2
redis_port=0
while [ $# -gt 0 ]; do
  case "$1" in
    --workers) workers="$2"; shift 2 ;;
    --redis-port) redis_port="$2"; shift 2 ;;
    *) break ;;
  esac
done
[ "${TROMPE_SKIP_SETUP:-}" = 1 ] || scripts/setup.sh
command -v redis-server >/dev/null || { echo "error: redis-server is not installed (apt-get install redis-server)" >&2; exit 1; }
bin="${TROMPE_BIN:-target/release/trompe}"
if [ "$redis_port" = 0 ]; then
  redis_port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
fi
url="redis://127.0.0.1:$redis_port"
logs=$(mktemp -d -t trompe-cluster.XXXXXX)
pids=()
stop() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap stop EXIT INT TERM

redis-server --port "$redis_port" --bind 127.0.0.1 --save "" --appendonly no >"$logs/redis.log" 2>&1 &
pids+=($!)
for i in $(seq 1 "$workers"); do
  "$bin" worker --redis "$url" --threads 1 >"$logs/worker-$i.log" 2>&1 &
  pids+=($!)
done
echo "redis-server at $url, $workers workers; logs in $logs" >&2
# The gateway runs in the foreground of this script; its URL line is the last thing printed.
"$bin" serve --redis "$url" --web-dir web/dist "$@" 2> >(tee "$logs/gateway.log" >&2) &
pids+=($!)
wait "${pids[-1]}"
