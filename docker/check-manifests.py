#!/usr/bin/python3
"""Checks docker/'s YAML without a cluster: every file parses, and the files agree with each other
and with the Dockerfile (ports, user, probes, selectors, grace period, scrape target, and the TLS and
token files: from Secrets mounted read-only that only the server's group can read).

kubectl and a schema validator are not available here, so field names are not checked against the
Kubernetes API; what is checked are the mistakes that a YAML parser accepts and a cluster would only
show at run time. Exit 77 (skip) without python3-yaml. Usage: docker/check-manifests.py [DOCKER_DIR]
"""
import pathlib
import re
import shutil
import subprocess
import sys

try:
    import yaml
except ImportError:
    print("SKIP: python3-yaml is not installed")
    sys.exit(77)

docker = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent)
errors = []


def check(condition, message):
    if not condition:
        errors.append(message)
    return condition


def cpu_cores(quantity):
    text = str(quantity)
    return float(text[:-1]) / 1000 if text.endswith("m") else float(text)


def memory_bytes(quantity):
    units = {"Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "K": 1e3, "M": 1e6, "G": 1e9}
    match = re.fullmatch(r"([0-9.]+)([A-Za-z]*)", str(quantity))
    return float(match.group(1)) * units.get(match.group(2), 1)


# The Dockerfile's runtime facts.
dockerfile = (docker / "Dockerfile").read_text()
exposed = {int(p) for line in re.findall(r"^EXPOSE (.+)$", dockerfile, re.M) for p in line.split()}
image_user = re.search(r"^USER (\d+)(?::(\d+))?$", dockerfile, re.M)
image_env = dict(re.findall(r"(RADALIGN_[A-Z_]+)=(\S+)", dockerfile))
check(image_user, "Dockerfile: USER must be numeric (runAsNonRoot cannot check a name)")
check(re.search(r"^HEALTHCHECK ", dockerfile, re.M), "Dockerfile: no HEALTHCHECK")
check(re.search(r"^STOPSIGNAL SIGTERM$", dockerfile, re.M), "Dockerfile: STOPSIGNAL is not SIGTERM")
listen_ports = {name: int(value.rsplit(":", 1)[1]) for name, value in image_env.items()
                if name.endswith("_LISTEN")}
check(set(listen_ports.values()) == exposed,
      f"Dockerfile: EXPOSE {sorted(exposed)} but listens on {listen_ports}")
healthcheck = re.search(r"^HEALTHCHECK [^\n]*\\\n[^\n]*", dockerfile, re.M)
if "RADALIGN_METRICS_LISTEN" in image_env and healthcheck:
    # The API ports may use TLS (or want a token); the metrics port never does.
    check("RADALIGN_METRICS_LISTEN" in healthcheck.group(0),
          "Dockerfile: HEALTHCHECK should ask the metrics port, which needs no TLS")

# Kubernetes: every file parses, the kustomization lists them all.
k8s = {}
for path in sorted((docker / "k8s").glob("*.yaml")):
    for doc in yaml.safe_load_all(path.read_text()):
        if doc is None:
            continue
        for field in ("apiVersion", "kind"):
            check(field in doc, f"{path.name}: a document without {field}")
        if doc.get("kind") != "Kustomization":
            check(doc.get("metadata", {}).get("name"), f"{path.name}: a {doc.get('kind')} without a name")
        k8s.setdefault(doc.get("kind"), []).append((path.name, doc))

kustomization = k8s["Kustomization"][0][1]
listed = set(kustomization["resources"])
present = {p.name for p in (docker / "k8s").glob("*.yaml")} - {"kustomization.yaml"}
check(listed == present, f"kustomization.yaml lists {sorted(listed)}, the folder has {sorted(present)}")

deployments = k8s.get("Deployment", [])
check(len(deployments) == 1, "want exactly one Deployment")
_, deployment = deployments[0]
check(deployment["apiVersion"] == "apps/v1", "Deployment: apiVersion is not apps/v1")
pod = deployment["spec"]["template"]
labels = pod["metadata"]["labels"]
selector = deployment["spec"]["selector"]["matchLabels"]
check(selector.items() <= labels.items(), "Deployment: selector does not match the pod labels")
spec = pod["spec"]
(container,) = spec["containers"]
ports = {p["name"]: p["containerPort"] for p in container["ports"]}
check(set(ports.values()) == exposed, f"Deployment: container ports {ports} vs EXPOSE {sorted(exposed)}")
env = {e["name"]: e for e in container.get("env", [])}
for name, port in listen_ports.items():
    value = env.get(name, {}).get("value", image_env[name])
    check(value.rsplit(":", 1)[1] == str(port) and value.startswith("0.0.0.0:"),
          f"Deployment: {name}={value}, the image listens on 0.0.0.0:{port}")

security = spec.get("securityContext", {})
check(security.get("runAsNonRoot") is True, "Deployment: runAsNonRoot is not true")
if image_user:
    check(str(security.get("runAsUser")) == image_user.group(1),
          f"Deployment: runAsUser {security.get('runAsUser')} is not the image's USER {image_user.group(1)}")
check(container.get("securityContext", {}).get("readOnlyRootFilesystem") is True,
      "Deployment: root filesystem is writable (the container test runs --read-only)")

def env_value(name):
    return env.get(name, {}).get("value", image_env.get(name))


tls = env_value("RADALIGN_TLS_CERT")
check(bool(tls) == bool(env_value("RADALIGN_TLS_KEY")),
      "Deployment: RADALIGN_TLS_CERT and RADALIGN_TLS_KEY go together")
check(not env_value("RADALIGN_TLS_CLIENT_CA") or tls,
      "Deployment: RADALIGN_TLS_CLIENT_CA needs RADALIGN_TLS_CERT")
metrics_port = listen_ports.get("RADALIGN_METRICS_LISTEN")
if env_value("RADALIGN_METRICS_LISTEN"):
    metrics_port = int(env_value("RADALIGN_METRICS_LISTEN").rsplit(":", 1)[1])
    check(ports.get("metrics") == metrics_port,
          f"Deployment: container port 'metrics' is not RADALIGN_METRICS_LISTEN's {metrics_port}")


def probe_port(port):
    return ports.get(port, port)


# The kubelet's gRPC probe cannot speak TLS: with TLS on, the probes go to the plain metrics port.
for probe, path in (("readinessProbe", "/readyz"), ("livenessProbe", "/healthz")):
    spec_probe = container.get(probe, {})
    if tls:
        http_probe = spec_probe.get("httpGet")
        if check(http_probe, f"Deployment: with TLS, {probe} should be an httpGet on the metrics port"):
            check(metrics_port and probe_port(http_probe.get("port")) == metrics_port,
                  f"Deployment: {probe} port {http_probe.get('port')} is not the metrics port {metrics_port}")
            check(http_probe.get("path") == path, f"Deployment: {probe} path is not {path}")
            check(http_probe.get("scheme", "HTTP") == "HTTP",
                  f"Deployment: {probe} scheme should be HTTP (the metrics port has no TLS)")
        continue
    grpc_probe = spec_probe.get("grpc")
    if check(grpc_probe, f"Deployment: {probe} is not a native gRPC probe"):
        check(grpc_probe.get("port") == ports.get("grpc"),
              f"Deployment: {probe} port {grpc_probe.get('port')} is not the grpc port {ports.get('grpc')}")

# Key material and tokens: files of Secrets, mounted read-only, readable by the server's group only.
volumes = {v["name"]: v for v in spec.get("volumes", [])}
mounts = container.get("volumeMounts", [])
for name in ("RADALIGN_TLS_CERT", "RADALIGN_TLS_KEY", "RADALIGN_TLS_CLIENT_CA",
             "RADALIGN_AUTH_TOKENS_FILE"):
    path = env_value(name)
    if not path:
        continue
    mount = next((m for m in mounts if path.startswith(m["mountPath"].rstrip("/") + "/")), None)
    if not check(mount, f"Deployment: {name}={path} is under no volumeMount"):
        continue
    check(mount.get("readOnly") is True, f"Deployment: the mount of {name} is not readOnly")
    secret = volumes.get(mount["name"], {}).get("secret")
    if not check(secret, f"Deployment: {name} is not from a Secret volume"):
        continue
    mode = secret.get("defaultMode", 0o644)
    check(mode & 0o007 == 0, f"Deployment: {name}'s Secret has defaultMode {mode:o}: others can read it")
    check(security.get("fsGroup") == security.get("runAsGroup"),
          f"Deployment: fsGroup {security.get('fsGroup')} is not runAsGroup, so the server cannot read {name}")
scrape_port = metrics_port or ports.get("http")
check(str(pod["metadata"].get("annotations", {}).get("prometheus.io/port")) == str(scrape_port),
      f"Deployment: prometheus.io/port is not the port of /metrics ({scrape_port})")

resources = container.get("resources", {})
for kind in ("cpu", "memory"):
    request = resources.get("requests", {}).get(kind)
    limit = resources.get("limits", {}).get(kind)
    if check(request and limit, f"Deployment: {kind} needs a request and a limit"):
        measure = cpu_cores if kind == "cpu" else memory_bytes
        check(measure(request) <= measure(limit), f"Deployment: {kind} request {request} > limit {limit}")

# The kubelet SIGKILLs at the grace period, counted from the start of preStop.
pre_stop = container.get("lifecycle", {}).get("preStop", {}).get("exec", {}).get("command", [])
pre_stop_s = float(pre_stop[1]) if pre_stop[:1] == ["sleep"] else 0.0
drain_s = float(env.get("RADALIGN_DRAIN_TIMEOUT_S", {}).get("value",
                image_env.get("RADALIGN_DRAIN_TIMEOUT_S", "nan")))
grace_s = spec.get("terminationGracePeriodSeconds", 30)
# The server exits within its drain timeout (it cancels what still runs shortly before the end),
# so the image's must fit inside the 10 s that `docker stop` and `podman stop` wait by default.
image_drain_s = float(image_env.get("RADALIGN_DRAIN_TIMEOUT_S", "nan"))
check(image_drain_s < 10, f"Dockerfile: RADALIGN_DRAIN_TIMEOUT_S {image_drain_s} is not under the 10 s of `stop`")
check(grace_s > pre_stop_s + drain_s,
      f"Deployment: terminationGracePeriodSeconds {grace_s} <= preStop {pre_stop_s} s + drain {drain_s} s")

services = {doc["metadata"]["name"]: doc for _, doc in k8s.get("Service", [])}
headless = [s for s in services.values() if s["spec"].get("clusterIP") == "None"]
check(len(headless) == 1, "want one headless Service (gRPC client-side balancing)")
for name, service in services.items():
    check(service["spec"]["selector"].items() <= labels.items(), f"Service {name}: selector matches no pod")
    for port in service["spec"]["ports"]:
        check(port["targetPort"] in ports or port["targetPort"] in ports.values(),
              f"Service {name}: targetPort {port['targetPort']} is not a container port")
for service in headless:
    check({p["targetPort"] for p in service["spec"]["ports"]} <= {"grpc", ports.get("grpc")},
          "the headless Service should carry gRPC only")

(_, hpa), = k8s.get("HorizontalPodAutoscaler", [])
check(hpa["apiVersion"] == "autoscaling/v2", "HPA: apiVersion is not autoscaling/v2")
target = hpa["spec"]["scaleTargetRef"]
check((target["kind"], target["name"]) == ("Deployment", deployment["metadata"]["name"]),
      "HPA: scaleTargetRef is not the Deployment")
check(hpa["spec"]["minReplicas"] <= hpa["spec"]["maxReplicas"], "HPA: minReplicas > maxReplicas")
check(any(m.get("resource", {}).get("name") == "cpu" for m in hpa["spec"]["metrics"]),
      "HPA: no CPU metric")

# compose.yaml and prometheus.yml.
compose = yaml.safe_load((docker / "compose.yaml").read_text())
service_names = set(compose["services"])
check({"radalign", "prometheus"} <= service_names, f"compose.yaml: services {sorted(service_names)}")
published = {int(p.rsplit(":", 1)[1]) for p in compose["services"]["radalign"].get("ports", [])}
check(published == exposed, f"compose.yaml: publishes {sorted(published)}, EXPOSE {sorted(exposed)}")
check(compose["services"]["radalign"]["build"]["dockerfile"] == "docker/Dockerfile",
      "compose.yaml: build.dockerfile is not docker/Dockerfile")
stop_s = compose["services"]["radalign"].get("stop_grace_period", "10s")
check(float(stop_s.rstrip("s")) > float(image_env.get("RADALIGN_DRAIN_TIMEOUT_S", "nan")),
      f"compose.yaml: stop_grace_period {stop_s} <= the image's drain timeout")
prometheus = yaml.safe_load((docker / "prometheus.yml").read_text())
targets = [t for job in prometheus["scrape_configs"] for sc in job.get("static_configs", [])
           for t in sc["targets"]]
check(f"radalign:{scrape_port}" in targets,
      f"prometheus.yml: targets {targets}, want radalign:{scrape_port} (where /metrics is)")
if shutil.which("promtool"):
    result = subprocess.run(["promtool", "check", "config", str(docker / "prometheus.yml")],
                            capture_output=True, text=True)
    check(result.returncode == 0, f"promtool check config: {result.stdout}{result.stderr}")

for error in errors:
    print("FAIL:", error)
if errors:
    sys.exit(1)
print(f"docker/ manifests consistent: {sum(len(v) for v in k8s.values())} Kubernetes documents, "
      f"compose with {len(service_names)} services, prometheus.yml"
      + (" (promtool passed)" if shutil.which("promtool") else ""))
