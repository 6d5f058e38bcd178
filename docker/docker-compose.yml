# The fusion-nav service. From the repository root:
#
#   docker compose -f docker/docker-compose.yml up --build
#
# Uploaded maps live in the named volume `fusion-nav-data` and survive restarts.
# Set FUSION_NAV_API_TOKEN in the shell (or an .env file next to this one) to require a
# bearer token on /v1 and the WebSocket; unset, the service runs without auth. Any other
# flag of `fusion-nav serve --help` has a FUSION_NAV_* variable to add below.
name: fusion-nav

services:
  fusion-nav:
    image: fusion-nav:0.1.0
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve"]
    ports:
      - "8080:8080"
    environment:
      FUSION_NAV_ADDR: "0.0.0.0:8080"
      FUSION_NAV_DATA_DIR: /data
      FUSION_NAV_MAPS_DIR: /app/maps
      FUSION_NAV_LOG_FORMAT: json
      # Passed through from the shell only when set there.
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
    read_only: true
    cap_drop: [ALL]
    security_opt:
      - no-new-privileges:true
    ulimits:
      nofile:
        soft: 65536
        hard: 65536

volumes:
  fusion-nav-data:
