# Adds Prometheus, scraping the service's /metrics. Use it as a second file:
#
#   docker compose -f docker/docker-compose.yml -f docker/docker-compose.metrics.yml up -d
#
# Prometheus's UI and API: http://127.0.0.1:${FUSION_NAV_PROMETHEUS_PORT:-9090}. Its data
# lives in the volume `prometheus-data` (`down -v` deletes it). /metrics is outside /v1, so
# the scrape needs no token.
services:
  prometheus:
    image: prom/prometheus:v3.5.0
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
      - --storage.tsdb.retention.time=15d
    ports:
      - "127.0.0.1:${FUSION_NAV_PROMETHEUS_PORT:-9090}:9090"
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/prometheus
    depends_on:
      fusion-nav:
        condition: service_healthy
    restart: unless-stopped
    read_only: true
    cap_drop: [ALL]
    security_opt:
      - no-new-privileges:true
    deploy:
      resources:
        limits:
          cpus: "0.5"
          memory: 512m

volumes:
  prometheus-data:
