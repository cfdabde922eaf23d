# A local Trompe cluster. Today: the gateway with its embedded in-process
# render workers, and the Redis broker the multi-machine cluster will use.
#   docker compose up --build      then open the URL the gateway prints
services:
  redis:
    image: redis:7-bookworm
    command: ["redis-server", "--save", "", "--appendonly", "no"]
  gateway:
    build: .
    image: trompe:latest
    command: ["serve", "--host", "0.0.0.0", "--port", "8080", "--web-dir", "/srv/trompe/web"]
    environment:
      TROMPE_TOKEN: ${TROMPE_TOKEN:-change-me}
      RUST_LOG: info
    ports:
      - "8080:8080"
    depends_on:
      - redis
