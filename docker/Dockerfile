# radalign-server: build on Debian 12, run on Debian 12 slim with only the shared libraries it needs.
# From the repository root:
#   podman build --format docker -f docker/Dockerfile -t radalign-server .
#   docker build -f docker/Dockerfile -t radalign-server .
# (--format docker keeps HEALTHCHECK, which the OCI image format has no field for.)

FROM docker.io/library/debian:bookworm AS build
ARG DEBIAN_FRONTEND=noninteractive
# The build dependencies of .ci/quickstart, less tests, benchmarks and Python.
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      cmake make g++ pkg-config \
      libeigen3-dev libnlopt-cxx-dev \
      protobuf-compiler libprotobuf-dev \
      libgrpc++-dev protobuf-compiler-grpc libboost-dev prometheus-cpp-dev libsimdjson-dev \
      golang-github-gogo-googleapis-dev grpc-proto libssl-dev \
 && apt-get clean && rm -rf /var/lib/apt/lists/*

# .dockerignore keeps the context to the sources, so only a source change reruns the build.
COPY . /src
ARG JOBS=2
RUN cmake -S /src -B /build -DCMAKE_BUILD_TYPE=Release \
      -DRADALIGN_BUILD_TESTS=OFF -DRADALIGN_BUILD_BENCH=OFF \
 && cmake --build /build -j"${JOBS}" --target radalign-server radalign \
 && install -D -s -m 0755 -t /out /build/server/radalign-server /build/client/radalign \
 && rm -rf /build  # the layer keeps only the two binaries

FROM docker.io/library/debian:bookworm-slim
ARG DEBIAN_FRONTEND=noninteractive
# Runtime libraries only (their own dependencies, absl, c-ares, re2, ssl, follow).
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libnlopt0 libprometheus-cpp-core1.0 libsimdjson14 \
 && apt-get clean && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --user-group --no-create-home --home-dir /nonexistent \
      --shell /usr/sbin/nologin radalign

COPY --from=build /out/ /usr/local/bin/
# Fail the build here, not at start-up, if a library is missing from the list above.
RUN if ldd /usr/local/bin/radalign-server /usr/local/bin/radalign | grep 'not found'; then exit 1; fi

# Numeric, so Kubernetes' runAsNonRoot can check it without reading /etc/passwd.
USER 10001:10001
# Inside the container listen on every interface; publish the ports to choose who can reach them.
# /metrics and the probes on their own plain-HTTP port, so that Prometheus and the health checks
# need neither a certificate nor a token when the API ports use TLS.
# Drain for 8 s on SIGTERM: the server exits within it (what still runs is cancelled shortly before
# the end and answers UNAVAILABLE), under the 10 s that `docker stop` and `podman stop` wait before
# SIGKILL.
# TLS and tokens are off here; turn them on with files mounted read-only (README "Security"):
#   -v ./tls:/etc/radalign/tls:ro -e RADALIGN_TLS_CERT=/etc/radalign/tls/tls.crt
#   -e RADALIGN_TLS_KEY=/etc/radalign/tls/tls.key [-e RADALIGN_TLS_CLIENT_CA=/etc/radalign/tls/ca.crt]
#   -v ./auth:/etc/radalign/auth:ro -e RADALIGN_AUTH_TOKENS_FILE=/etc/radalign/auth/tokens
ENV RADALIGN_GRPC_LISTEN=0.0.0.0:50051 \
    RADALIGN_HTTP_LISTEN=0.0.0.0:8080 \
    RADALIGN_METRICS_LISTEN=0.0.0.0:8081 \
    RADALIGN_DRAIN_TIMEOUT_S=8
EXPOSE 50051 8080 8081
# /healthz and /readyz on the metrics port the environment names, with the image's own CLI: the same
# check as the Kubernetes probes, with or without TLS on the API ports, and no package added (slim has
# no HTTP client; curl would bring 7.7 MB and 16 libraries, LDAP, Kerberos and SSH among them).
# Exit 1 unless both answer 200.
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD radalign health --http "http://127.0.0.1:${RADALIGN_METRICS_LISTEN##*:}" --deadline-s 2
# The server drains in-flight requests on SIGTERM and exits 0; it runs as PID 1, so it must (and does)
# handle the signal itself.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/radalign-server"]

LABEL org.opencontainers.image.title="radalign-server" \
      org.opencontainers.image.description="Radar orientation bias estimation over gRPC and HTTP/JSON"
