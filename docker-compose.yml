# A local Trompe cluster: Redis, one gateway (`trompe serve --redis`) and
# render workers (`trompe worker`), each its own container.
#   scripts/compose-secrets.sh                 writes the secrets below into .env (read by compose)
#   docker compose up --build                  then open http://127.0.0.1:8080/?token=$TROMPE_TOKEN
#   docker compose up --build --scale worker=4 more workers; they join and leave at any time
# TROMPE_TOKEN, the page's secret of 16 characters or more, is required.
# The gateway is published on 127.0.0.1 only; TROMPE_BIND=0.0.0.0 serves other machines too.
# Redis is reached on the compose network only (no published port), with
# the default user off and one user per role, each with its own password
# (required, like the token) and only the commands and keys it needs.
# Redis is given each password's SHA-256 (TROMPE_REDIS_*_PASSWORD_SHA256,
# lowercase hex), never the password, so its command line shows none; the
# gateway and the workers have their passwords in the environment.
# The rules are GATEWAY_ACL and WORKER_ACL of cluster/queue/src/redis_queue/mod.rs
# (its tests check that this file has them).
# Without a registry (podman, offline): scripts/compose-e2e.sh builds the
# images from the local build and sets TROMPE_IMAGE and TROMPE_REDIS_IMAGE.
# Every container runs as an unprivileged user, with a read-only root
# filesystem, no Linux capabilities and no way to gain privileges.
x-hardened: &hardened
  read_only: true
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
services:
  redis:
    image: ${TROMPE_REDIS_IMAGE:-redis:7-bookworm}
    <<: *hardened
    # The image's redis user; saving is off, so nothing is written.
    user: "999:999"
    command: [
      "redis-server", "--save", "", "--appendonly", "no",
      "--user", "default", "off", "resetpass", "-@all",
      "--user", "gateway", "on", "#${TROMPE_REDIS_GATEWAY_PASSWORD_SHA256:?set TROMPE_REDIS_GATEWAY_PASSWORD_SHA256 (scripts/compose-secrets.sh)}",
      "~trompe:*", "resetchannels", "-@all", "+info", "+ping", "+evalsha", "+script|load", "+set", "+hset",
      "+hget", "+hdel", "+hgetall", "+hmget", "+hincrby", "+sadd", "+srem", "+sismember", "+smembers",
      "+zadd", "+zrem", "+zscore", "+zrange", "+zrangebyscore", "+zcard", "+rpush", "+lpush", "+ltrim",
      "+lrem", "+lrange", "+del", "+exists", "+time", "+xadd", "+xread", "+xdel", "+pexpire",
      "--user", "worker", "on", "#${TROMPE_REDIS_WORKER_PASSWORD_SHA256:?set TROMPE_REDIS_WORKER_PASSWORD_SHA256 (scripts/compose-secrets.sh)}",
      "~trompe:*", "resetchannels", "-@all", "+info", "+ping", "+evalsha", "+script|load", "+hgetall",
      "+scan", "+blpop", "+hget", "+hset", "+hdel", "+hincrby", "+incr", "+sadd", "+srem", "+sismember",
      "+smembers", "+zadd", "+zrem", "+zscore", "+zrange", "+zrangebyscore", "+zcard", "+zpopmax", "+llen",
      "+lmove", "+lpush", "+rpush", "+ltrim", "+lrem", "+del", "+exists", "+time", "+xadd", "+pexpire"
    ]
  gateway:
    build: .
    image: ${TROMPE_IMAGE:-trompe:latest}
    <<: *hardened
    user: "10001:10001"
    command: ["serve", "--redis", "redis://gateway@redis:6379", "--host", "0.0.0.0", "--port", "8080", "--web-dir", "/srv/trompe/web"]
    environment:
      TROMPE_REDIS_PASSWORD: "${TROMPE_REDIS_GATEWAY_PASSWORD:?set TROMPE_REDIS_GATEWAY_PASSWORD (scripts/compose-secrets.sh)}"
      TROMPE_TOKEN: "${TROMPE_TOKEN:?set TROMPE_TOKEN to a secret of 16 characters or more (scripts/compose-secrets.sh)}"
      RUST_LOG: info
    ports:
      - "${TROMPE_BIND:-127.0.0.1}:${TROMPE_PORT:-8080}:8080"
    depends_on:
      - redis
  worker:
    image: ${TROMPE_IMAGE:-trompe:latest}
    <<: *hardened
    user: "10001:10001"
    command: ["worker", "--redis", "redis://worker@redis:6379"]
    environment:
      TROMPE_REDIS_PASSWORD: "${TROMPE_REDIS_WORKER_PASSWORD:?set TROMPE_REDIS_WORKER_PASSWORD (scripts/compose-secrets.sh)}"
      RUST_LOG: info
    deploy:
      replicas: 2
    depends_on:
      - redis
      - gateway
