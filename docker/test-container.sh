#!/usr/bin/env bash
# Builds the image with podman, runs it, and checks it as a user would: /healthz, the image's
# HEALTHCHECK, gRPC health, one Fit over HTTP, one over gRPC and one with the image's own CLI (same
# biases, and the vector's least-squares optimum), a non-root process, and SIGTERM ending it with
# exit 0.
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
for tool in nsenter curl protoc /usr/bin/grpc_python_plugin; do
  command -v "$tool" >/dev/null || skip_because "$tool is not installed"
done
/usr/bin/python3 -c 'import grpc, google.protobuf' 2>/dev/null || skip_because "no python3-grpcio"
[ -f "$vector" ] || fail "no vector file $vector"

work=$(mktemp -d)
container=radalign-test-$$
cleanup() {
  podman rm -f --time 0 "$container" >/dev/null 2>&1 || true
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

ready=""
for _ in $(seq 1 100); do
  if in_container_net curl -fsS --max-time 1 -o /dev/null http://127.0.0.1:8080/healthz 2>/dev/null; then
    ready=yes
    break
  fi
  [ "$(podman inspect -f '{{.State.Running}}' "$container")" = true ] ||
    fail "server exited: $(podman logs "$container" 2>&1)"
  sleep 0.1
done
[ -n "$ready" ] || fail "/healthz did not answer within 10 s: $(podman logs "$container" 2>&1)"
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
echo "container test passed in $(elapsed "$t0")"
