# Multi-stage build of the `trompe` binary and the web client.
#   docker build -t trompe .      (or: podman build -t trompe .)
FROM rust:1-bookworm AS build
# libproj-dev: PROJ for the importer's coordinate systems (proj-sys finds it with pkg-config and
# generates its bindings with libclang).
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      libembree-dev protobuf-compiler pkg-config nodejs npm libproj-dev proj-data libclang-dev && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN npm ci --no-audit --no-fund && npm run build:web --silent
RUN cargo build --release --locked -p trompe-gateway

FROM debian:bookworm-slim
# libproj25 and proj-data (its database, proj.db, and datum grids): `trompe import`'s coordinate systems.
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      libembree3-3 libproj25 proj-data && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/trompe /usr/local/bin/trompe
COPY --from=build /src/web/dist /srv/trompe/web
# Runs unprivileged (docker-compose.yml also makes the root filesystem read-only
# and drops every capability): trompe writes nothing at run time but its output.
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin trompe
USER 10001:10001
EXPOSE 8080
ENTRYPOINT ["trompe"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8080", "--web-dir", "/srv/trompe/web"]
