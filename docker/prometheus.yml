# Prometheus for compose.yaml: scrapes radalign-server's GET /metrics on the compose network, on
# its metrics listener (RADALIGN_METRICS_LISTEN).
global:
  scrape_interval: 15s
  evaluation_interval: 15s
scrape_configs:
  - job_name: radalign
    metrics_path: /metrics
    static_configs:
      - targets: ["radalign:8081"]
