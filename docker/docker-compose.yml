# The fusion-nav service. From the repository root:
#
#   cp docker/.env.example docker/.env      (then set the token in it)
#   docker compose -f docker/docker-compose.yml up --build -d
#
# Needs compose v2 (`docker compose`): the top-level `name` keeps the project, and so the
# volume's name, the same whatever folder the file is used from.
#
# Uploaded maps live in the named volume `fusion-nav-data` and survive `down`/`up`;
# `down -v` deletes them. FUSION_NAV_API_TOKEN (from the shell, or docker/.env: see
# .env.example) requires a bearer token on /v1 and the WebSocket; unset, the service runs
# without auth. Any other flag of `fusion-nav serve --help` has a FUSION_NAV_* variable to
# add below. With docker/docker-compose.metrics.yml as a second -f, Prometheus scrapes it.
name: fusion-nav

services:
  fusion-nav:
    image: fusion-nav:0.1.0
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve"]
    ports:
      - "${FUSION_NAV_PORT:-8080}:8080"
    environment:
      FUSION_NAV_ADDR: "0.0.0.0:8080"
      FUSION_NAV_DATA_DIR: /data
      FUSION_NAV_MAPS_DIR: /app/maps
      FUSION_NAV_LOG_FORMAT: json
      # Passed through from the shell or docker/.env only when set there.
      FUSION_NAV_API_TOKEN:
      RUST_LOG: ${RUST_LOG:-info}
    volumes:
      - fusion-nav-data:/data
    healthcheck:
      test: ["CMD", "/usr/local/bin/fusion-nav", "healthcheck", "--url", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 3s
      retries: 3
      start_period: 5s
    restart: unless-stopped
    # Longer than the service's shutdown grace (FUSION_NAV_SHUTDOWN_GRACE_MS, 10 s).
    stop_grace_period: 15s
    # What one instance may use. Planning runs on FUSION_NAV_PLAN_WORKERS (2) threads;
    # memory is mostly the maps (1 byte a cell) and each search's per-cell state.
    deploy:
      resources:
        limits:
          cpus: "${FUSION_NAV_CPUS:-2}"
          memory: ${FUSION_NAV_MEMORY:-1g}
    read_only: true
    cap_drop: [ALL]
    security_opt:
      - no-new-privileges:true
    # One descriptor per robot session and request: room for FUSION_NAV_MAX_SESSIONS (2000)
    # and more. Not above the engine's own hard limit (`ulimit -Hn` of dockerd), or the
    # container does not start ("error setting rlimit type 7").
    ulimits:
      nofile:
        soft: ${FUSION_NAV_NOFILE:-65536}
        hard: ${FUSION_NAV_NOFILE:-65536}

volumes:
  fusion-nav-data:
