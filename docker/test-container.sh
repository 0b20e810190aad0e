#!/usr/bin/env bash
# Builds the image with podman, runs it, and checks it as a user would: /healthz, the image's
# HEALTHCHECK, gRPC health, one Fit over HTTP, one over gRPC and one with the image's own CLI (same
# biases, and the vector's least-squares optimum), a non-root process, and SIGTERM ending it with
# exit 0. Then the TLS deployment of the README: certificate, key and tokens mounted read-only and
# readable by the image's user only, HTTPS and the CLI's gRPC over TLS with a token (the same answer),
# a 401 without one, plaintext refused, and the HEALTHCHECK on the metrics port.
#
#   bash docker/test-container.sh [VECTOR.json]     (default ../shared/vectors/fit_noisy_raw.json)
#
# Exit 77 (ctest's SKIP_RETURN_CODE) when podman or the other tools are missing or not root.
# The container runs with --network none: its own network namespace with only loopback, where the
# image's defaults (0.0.0.0:8080, 0.0.0.0:50051) apply unchanged, no port of this machine is taken and
# no traffic leaves loopback. The host's curl and Python reach it by entering that namespace (nsenter).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
vector=${1:-$repo/../shared/vectors/fit_noisy_raw.json}
image=${RADALIGN_TEST_IMAGE:-localhost/radalign-server:test}
runtime=${RADALIGN_TEST_RUNTIME:-/usr/sbin/runc}
skip=77

skip_because() { echo "SKIP: $*"; exit "$skip"; }
fail() { echo "FAIL: $*" >&2; exit 1; }
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f s", b - a }'; }

command -v podman >/dev/null || skip_because "podman is not installed"
[ "$(id -u)" -eq 0 ] || skip_because "needs root (rootful podman with runc, and nsenter)"
[ -x "$runtime" ] || skip_because "no OCI runtime at $runtime"
for tool in nsenter curl protoc /usr/bin/grpc_python_plugin openssl; do
  command -v "$tool" >/dev/null || skip_because "$tool is not installed"
done
/usr/bin/python3 -c 'import grpc, google.protobuf' 2>/dev/null || skip_because "no python3-grpcio"
[ -f "$vector" ] || fail "no vector file $vector"

work=$(mktemp -d)
container=radalign-test-$$
tls_container=radalign-test-tls-$$
cleanup() {
  podman rm -f --time 0 "$container" >/dev/null 2>&1 || true
  podman rm -f --time 0 "$tls_container" >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT

# Run a command and show its log only when it fails (podman build prints thousands of lines).
quiet() {
  local log=$1
  shift
  if ! "$@" >"$log" 2>&1; then
    tail -n 60 "$log" >&2
    fail "$* (log above)"
  fi
}

t0=$(now)
if ! podman image exists docker.io/library/debian:bookworm-slim ||
  ! podman image exists docker.io/library/debian:bookworm; then
  command -v mmdebstrap >/dev/null || skip_because "no base images and no mmdebstrap to make them"
  t=$(now)
  quiet "$work/base.log" bash "$repo/docker/base-images.sh"
  echo "base images: $(elapsed "$t")"
fi

t=$(now)
# Run by image ID: another checkout's test may be tagging the same name at the same time.
quiet "$work/build.log" podman build --format docker --isolation=chroot \
  --iidfile "$work/image-id" -f "$repo/docker/Dockerfile" -t "$image" "$repo"
image_id=$(cat "$work/image-id")
size_mb=$(podman image inspect -f '{{.Size}}' "$image_id" | awk '{ printf "%.1f", $1 / 1e6 }')
echo "image build: $(elapsed "$t"), $image is $size_mb MB"

t=$(now)
# --read-only and --cap-drop=ALL: the securityContext of docker/k8s/deployment.yaml.
# Without systemd podman logs that it cannot schedule the HEALTHCHECK timer; it is run by hand below.
podman --runtime "$runtime" run -d --name "$container" \
  --ulimit nofile=20000:20000 --ulimit nproc=1000:1000 \
  --network none --read-only --cap-drop=ALL --security-opt=no-new-privileges \
  "$image_id" >/dev/null 2>"$work/run.log" || fail "podman run: $(cat "$work/run.log")"
pid=$(podman inspect -f '{{.State.Pid}}' "$container")
[ "$pid" -gt 0 ] || fail "container did not start: $(podman logs "$container" 2>&1)"
in_container_net() { nsenter --target "$pid" --net "$@"; }

# Waits up to 10 s for URL to answer inside CONTAINER's network; fails naming LABEL if the server
# exits or does not answer.
wait_for() {
  local container=$1 url=$2 label=$3
  for _ in $(seq 1 100); do
    in_container_net curl -fsS --max-time 1 -o /dev/null "$url" 2>/dev/null && return 0
    [ "$(podman inspect -f '{{.State.Running}}' "$container")" = true ] ||
      fail "${label}server exited: $(podman logs "$container" 2>&1)"
    sleep 0.1
  done
  fail "${label}$url did not answer within 10 s: $(podman logs "$container" 2>&1)"
}

wait_for "$container" http://127.0.0.1:8080/healthz ""
logs=$(podman logs "$container" 2>&1)
grep -q 'grpc listening on 0.0.0.0:50051' <<<"$logs" || fail "no 'grpc listening' line: $logs"
grep -q 'http listening on 0.0.0.0:8080' <<<"$logs" || fail "no 'http listening' line: $logs"
grep -q 'metrics listening on 0.0.0.0:8081' <<<"$logs" || fail "no 'metrics listening' line: $logs"
in_container_net curl -fsS --max-time 5 -o /dev/null http://127.0.0.1:8081/metrics ||
  fail "/metrics does not answer on the metrics port"
echo "started, /healthz answers: $(elapsed "$t")"

# The image's own HEALTHCHECK command, run by podman inside the container.
podman healthcheck run "$container" >/dev/null || fail "the image's HEALTHCHECK reports unhealthy"
# ... and it can fail: the same command against a closed port.
health_cmd=$(podman inspect -f '{{index .Config.Healthcheck.Test 1}}' "$container")
if podman exec -e RADALIGN_METRICS_LISTEN=0.0.0.0:1 "$container" sh -c "$health_cmd" >/dev/null 2>&1; then
  fail "HEALTHCHECK passes on a closed port"
fi
echo "HEALTHCHECK: healthy (and unhealthy on a closed port)"

uid_inside=$(podman exec "$container" id -u)
uid_host=$(awk '/^Uid:/ { print $2 }' "/proc/$pid/status")
[ "$uid_inside" != 0 ] && [ "$uid_host" != 0 ] ||
  fail "server runs as root (uid $uid_inside inside, $uid_host on the host)"
echo "runs as uid $uid_inside"

/usr/bin/python3 - "$vector" "$work/request.json" <<'EOF'
import json, sys
json.dump(json.load(open(sys.argv[1]))["request"], open(sys.argv[2], "w"))
EOF
in_container_net curl -fsS --max-time 30 -X POST -H 'content-type: application/json' \
  --data-binary @"$work/request.json" -o "$work/http.json" \
  http://127.0.0.1:8080/v1/alignment:fit || fail "HTTP Fit failed"
# The image's own CLI over gRPC, from inside the container.
podman exec -i "$container" radalign fit --grpc 127.0.0.1:50051 --deadline-s 30 - \
  <"$work/request.json" >"$work/cli.json" || fail "radalign fit --grpc inside the container failed"

protoc -I "$repo/proto" --python_out="$work" --grpc_python_out="$work" \
  --plugin=protoc-gen-grpc_python=/usr/bin/grpc_python_plugin "$repo/proto/radalign/v1/alignment.proto"
cat >"$work/grpc_check.py" <<'EOF'
# gRPC health and Fit against the container; compares with the HTTP answer and the vector.
import json, math, sys
import grpc
from google.protobuf import json_format
from radalign.v1 import alignment_pb2, alignment_pb2_grpc

vector_path, http_path, cli_path = sys.argv[1:4]
channel = grpc.insecure_channel("127.0.0.1:50051")
# grpc.health.v1.Health/Check with service "": an empty request; SERVING is field 1 = 1 (b"\x08\x01").
check = channel.unary_unary("/grpc.health.v1.Health/Check")
status = check(b"", timeout=5)
if status != b"\x08\x01":
    sys.exit(f"gRPC health: expected SERVING, got {status!r}")
print("gRPC health: SERVING")

vector = json.load(open(vector_path))
request = json_format.ParseDict(vector["request"], alignment_pb2.FitRequest())
reply = alignment_pb2_grpc.AlignmentServiceStub(channel).Fit(request, timeout=30)
grpc_bias = json_format.MessageToDict(reply.bias)
http_bias = json.load(open(http_path))["bias"]
cli_bias = json.load(open(cli_path))["bias"]
expected = vector["expected"]["biasRad"]
arcsec = 180 * 3600 / math.pi
worst_transport = worst_expected = 0.0
for name, want in expected.items():
    g = grpc_bias.get(name, 0.0)
    for other in (http_bias, cli_bias):
        worst_transport = max(worst_transport, abs(g - other.get(name, 0.0)) * arcsec)
    worst_expected = max(worst_expected, abs(g - want) * arcsec)
print(f"Fit: gRPC {grpc_bias}, HTTP {http_bias}, CLI {cli_bias}")
# Same server, same deterministic fit: the clients must agree to rounding; the vector's optimum
# is met by Nelder-Mead to 0.01 arcsec (../shared/vectors/README.md).
if worst_transport > 1e-9:
    sys.exit(f"gRPC, HTTP and CLI biases differ by up to {worst_transport:.3g} arcsec")
if worst_expected > 0.01:
    sys.exit(f"bias is {worst_expected:.3g} arcsec from the vector's optimum")
print(f"gRPC = HTTP = CLI to {worst_transport:.1e} arcsec; {worst_expected:.1e} arcsec from the optimum")
EOF
PYTHONPATH="$work" in_container_net /usr/bin/python3 "$work/grpc_check.py" "$vector" "$work/http.json" \
  "$work/cli.json" ||
  fail "gRPC checks failed"

# podman stop sends the image's STOPSIGNAL (SIGTERM); the server must drain and exit 0 before the
# stop timeout's SIGKILL (exit 137).
t=$(now)
podman stop --time 30 "$container" >/dev/null 2>&1 || fail "podman stop failed"
code=$(podman inspect -f '{{.State.ExitCode}}' "$container")
[ "$code" = 0 ] || fail "exit code $code after podman stop: $(podman logs --tail 20 "$container" 2>&1)"
echo "podman stop (SIGTERM): exit 0 after $(elapsed "$t")"

# --- TLS and tokens, the files mounted read-only (README "Security") ----------------------------
t=$(now)
tls=$work/tls
auth=$work/auth
mkdir -p "$tls" "$auth"
quiet "$work/openssl.log" openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
  -keyout "$work/ca.key" -out "$work/ca.pem" -days 2 -subj "/CN=radalign container test CA"
quiet "$work/openssl.log" openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
  -keyout "$tls/tls.key" -out "$work/server.csr" -subj "/CN=localhost"
printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\n' >"$work/san.ext"
quiet "$work/openssl.log" openssl x509 -req -in "$work/server.csr" -CA "$work/ca.pem" \
  -CAkey "$work/ca.key" -CAcreateserial -out "$tls/tls.crt" -days 2 -extfile "$work/san.ext"
cp "$work/ca.pem" "$tls/ca.crt"
token=container-test-token-$$
printf '# test\n%s\n' "$token" >"$auth/tokens"
# Readable by the image's user only, as the Deployment's Secrets are (mode 0440, group 10001).
chown -R 10001:10001 "$tls" "$auth"
chmod 0440 "$tls/tls.key" "$tls/tls.crt" "$tls/ca.crt" "$auth/tokens"
podman --runtime "$runtime" run -d --name "$tls_container" \
  --ulimit nofile=20000:20000 --ulimit nproc=1000:1000 \
  --network none --read-only --cap-drop=ALL --security-opt=no-new-privileges \
  -v "$tls:/etc/radalign/tls:ro" -v "$auth:/etc/radalign/auth:ro" \
  -e RADALIGN_TLS_CERT=/etc/radalign/tls/tls.crt -e RADALIGN_TLS_KEY=/etc/radalign/tls/tls.key \
  -e RADALIGN_AUTH_TOKENS_FILE=/etc/radalign/auth/tokens \
  "$image_id" >/dev/null 2>"$work/run-tls.log" || fail "podman run (TLS): $(cat "$work/run-tls.log")"
pid=$(podman inspect -f '{{.State.Pid}}' "$tls_container")
[ "$pid" -gt 0 ] || fail "TLS container did not start: $(podman logs "$tls_container" 2>&1)"
wait_for "$tls_container" http://127.0.0.1:8081/readyz "TLS: "
podman healthcheck run "$tls_container" >/dev/null || fail "TLS: the HEALTHCHECK reports unhealthy"
https_fit() {
  in_container_net curl -sS --max-time 30 --cacert "$work/ca.pem" -o "$work/https.json" \
    -w '%{http_code}' -X POST -H 'content-type: application/json' "$@" \
    --data-binary @"$work/request.json" https://127.0.0.1:8080/v1/alignment:fit
}
status=$(https_fit -H "authorization: Bearer $token") || fail "TLS: HTTPS Fit failed"
[ "$status" = 200 ] || fail "TLS: HTTPS Fit with the token: $status $(cat "$work/https.json")"
cp "$work/https.json" "$work/https-ok.json"
status=$(https_fit) || fail "TLS: HTTPS Fit without a token failed"
[ "$status" = 401 ] || fail "TLS: HTTPS Fit without a token: $status, want 401"
if in_container_net curl -sS --max-time 5 -o /dev/null http://127.0.0.1:8080/healthz 2>/dev/null; then
  fail "TLS: plaintext HTTP on the TLS port was answered"
fi
# The image's CLI over gRPC with TLS and the token, trusting the CA from the read-only mount.
podman exec -i -e RADALIGN_TOKEN="$token" "$tls_container" radalign fit --grpc 127.0.0.1:50051 \
  --tls-ca /etc/radalign/tls/ca.crt --deadline-s 30 - <"$work/request.json" \
  >"$work/cli-tls.json" || fail "TLS: radalign fit --grpc --tls-ca inside the container failed"
/usr/bin/python3 - "$work/http.json" "$work/https-ok.json" "$work/cli-tls.json" <<'PY'
import json, sys
plain, *tls = (json.load(open(p))["bias"] for p in sys.argv[1:])
if any(bias != plain for bias in tls):
    sys.exit(f"TLS: biases {tls} differ from the plaintext answer {plain}")
PY
podman stop --time 30 "$tls_container" >/dev/null 2>&1 || fail "podman stop (TLS) failed"
code=$(podman inspect -f '{{.State.ExitCode}}' "$tls_container")
[ "$code" = 0 ] || fail "TLS: exit code $code after podman stop"
echo "TLS: HTTPS and gRPC (CLI) Fit with the token = the plaintext answer, 401 without," \
  "plaintext refused, HEALTHCHECK healthy; files read-only as uid 10001: $(elapsed "$t")"
echo "container test passed in $(elapsed "$t0")"
