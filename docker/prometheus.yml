# Prometheus configuration for docker/docker-compose.metrics.yml: scrapes the fusion-nav
# service by its compose service name on the compose network.
global:
  scrape_interval: 15s
  evaluation_interval: 15s

scrape_configs:
  - job_name: fusion-nav
    scrape_interval: 5s
    metrics_path: /metrics
    static_configs:
      - targets: ["fusion-nav:8080"]
