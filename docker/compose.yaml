# radalign-server and a Prometheus that scrapes it. From the repository root:
#   docker compose -f docker/compose.yaml up --build
#   podman-compose -f docker/compose.yaml up --build
# Ports are published on loopback only; Prometheus' UI is then http://127.0.0.1:9090.
name: radalign
services:
  radalign:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: localhost/radalign-server:latest
    ports:
      - "127.0.0.1:50051:50051"
      - "127.0.0.1:8080:8080"
      - "127.0.0.1:8081:8081"
    # The same limits and hardening as the container test and the Kubernetes Deployment.
    ulimits:
      nofile: {soft: 20000, hard: 20000}
      nproc: {soft: 1000, hard: 1000}
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    stop_signal: SIGTERM
    stop_grace_period: 15s
    restart: unless-stopped
  prometheus:
    image: docker.io/prom/prometheus:v2.53.4
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus"]
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/prometheus
    ports:
      - "127.0.0.1:9090:9090"
    depends_on: [radalign]
    restart: unless-stopped
volumes:
  prometheus-data: {}
