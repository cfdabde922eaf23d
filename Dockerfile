# Multi-stage build of the `trompe` binary and the web client.
#   docker build -t trompe .      (or: podman build -t trompe .)
FROM rust:1-bookworm AS build
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      libembree-dev protobuf-compiler pkg-config nodejs npm && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN npm ci --no-audit --no-fund && npm run build:web --silent
RUN cargo build --release --locked -p trompe-gateway

FROM debian:bookworm-slim
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      libembree3-3 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/trompe /usr/local/bin/trompe
COPY --from=build /src/web/dist /srv/trompe/web
EXPOSE 8080
ENTRYPOINT ["trompe"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8080", "--web-dir", "/srv/trompe/web"]
