#!/usr/bin/env python3
"""End-to-end tests of radalign-server over its real transports (issue 3, "Tests / End-to-end").

Starts the built server on free loopback ports and talks to it the way users do: a grpcio client
with stubs that protoc generates here at test time, curl for HTTP/JSON, the `radalign` CLI,
promtool and a real Prometheus server. Debian packages only (python3-grpcio, grpc-proto,
protobuf-compiler-grpc, curl, prometheus); run with /usr/bin/python3.

usage: e2e_test.py --server BIN --cli BIN --vectors DIR --proto DIR [unittest options]
"""
import argparse
import collections
import glob
import json
import math
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import urllib.parse
import urllib.request

import grpc
from google.protobuf import descriptor_pb2, json_format

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from slow_build import TIME_SCALE, sanitizers  # noqa: E402

ARGS = None  # the command line: binaries and directories
PB = None  # the generated modules (generate_stubs)
SERVER = None  # the server that every test class except ShutdownTest shares

ARCSEC_PER_RAD = 648000.0 / math.pi
NOISELESS_TOL_ARCSEC = 1e-3  # vectors/README.md
NOISY_TOL_ARCSEC = 1e-2
RMS_REL_TOL = 1e-6
RMS_ABS_TOL_M = 1e-3
GRPC_PROTO_DIR = "/usr/share/grpc-proto"  # Debian grpc-proto: health and reflection definitions
# Debian golang-github-gogo-googleapis-dev: google.rpc.Status and BadRequest (error details).
GOOGLEAPIS_DIR = "/usr/share/gocode/src/github.com/gogo/googleapis"
SERVICE = "radalign.v1.AlignmentService"
START_TIMEOUT_S = 30 * TIME_SCALE  # to the "listening on" lines
CALL_TIMEOUT_S = 60 * TIME_SCALE  # any one gRPC call or HTTP exchange
EXIT_TIMEOUT_S = 60 * TIME_SCALE  # from SIGTERM to exit, drain included
PROMETHEUS_TIMEOUT_S = 60  # from start to the target being up with the counters
BIAS_KEYS = ("epsilonRad", "tauRad", "betaARad")
GRPC_CODE = {c.name: int(c.value[0]) for c in grpc.StatusCode}  # "INVALID_ARGUMENT" -> 3
CURL_COULDNT_CONNECT = 7
# No cost cap and no budget, for the tests whose studies must run for minutes.
UNCAPPED = ("--max-request-cpu-s", "0", "--budget-cpu-s", "0")


def go_code(name):
    """The grpc_code label of go-grpc-prometheus: Go's codes.Code names ("InvalidArgument")."""
    if name in ("OK", "CANCELLED"):
        return {"OK": "OK", "CANCELLED": "Canceled"}[name]
    return "".join(word.capitalize() for word in name.split("_"))



def generate_stubs(out_dir):
    """protoc + grpc_python_plugin for radalign.v1, the standard health and reflection, and the
    google.rpc error details."""
    protos = ["radalign/v1/alignment.proto", "grpc/health/v1/health.proto",
              "grpc/reflection/v1alpha/reflection.proto", "google/rpc/status.proto",
              "google/rpc/error_details.proto"]
    subprocess.run(["protoc", f"-I{ARGS.proto}", f"-I{GRPC_PROTO_DIR}", f"-I{GOOGLEAPIS_DIR}",
                    f"--python_out={out_dir}",
                    f"--grpc_python_out={out_dir}",
                    "--plugin=protoc-gen-grpc_python=/usr/bin/grpc_python_plugin", *protos],
                   check=True, timeout=60)
    sys.path.insert(0, out_dir)
    # The standard definitions live in package grpc.*, which grpcio's own package `grpc` owns:
    # let it find the generated grpc/health and grpc/reflection beside its modules.
    grpc.__path__.append(os.path.join(out_dir, "grpc"))
    from radalign.v1 import alignment_pb2, alignment_pb2_grpc  # noqa: E402
    from grpc.health.v1 import health_pb2, health_pb2_grpc  # noqa: E402
    from grpc.reflection.v1alpha import reflection_pb2, reflection_pb2_grpc  # noqa: E402
    from google.rpc import error_details_pb2, status_pb2  # noqa: E402 (namespace package)
    return argparse.Namespace(alignment=alignment_pb2, alignment_grpc=alignment_pb2_grpc,
                              rpc_status=status_pb2, rpc_details=error_details_pb2,
                              health=health_pb2, health_grpc=health_pb2_grpc,
                              reflection=reflection_pb2, reflection_grpc=reflection_pb2_grpc)


def load_vector(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


# The real-reference vectors use the names of issue 13 (a WGS-84 site, references on their own clock,
# another radar), which the schema does not have yet: the CLI test checks that they are refused.
REAL_REFERENCE_VECTORS = ("fit_geodetic_reference.json", "fit_reference_radar.json")


def fit_vectors():
    files = sorted(f for f in glob.glob(os.path.join(ARGS.vectors, "fit_*.json"))
                   if os.path.basename(f) not in REAL_REFERENCE_VECTORS)
    if len(files) < 2:
        raise AssertionError(f"expected the shared fit vectors in {ARGS.vectors}")
    return files


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """radalign-server on free loopback ports; its output is kept for failure messages."""

    LISTEN = re.compile(r"^(grpc|http) listening on (\S+):(\d+)\s*$")

    def __init__(self, *extra_args, env=None):
        """Listens on free ports given by flags, or by `env` (RADALIGN_*_LISTEN) when given."""
        self.log_dir = tempfile.TemporaryDirectory(prefix="radalign_e2e_server_")
        self.stderr_path = os.path.join(self.log_dir.name, "stderr")
        self.stdout_lines = []
        self.ports = {}
        ready = threading.Event()
        with open(self.stderr_path, "wb") as stderr:
            listen = [] if env else ["--grpc-listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0"]
            self.proc = subprocess.Popen(
                [ARGS.server, *listen, *extra_args], stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=stderr, text=True, bufsize=1,
                env=None if env is None else dict(os.environ, **env))

        def drain():  # always read stdout, so that request logs can never fill the pipe
            for line in self.proc.stdout:
                self.stdout_lines.append(line)
                match = self.LISTEN.match(line)
                if match:
                    self.ports[match.group(1)] = (match.group(2), int(match.group(3)))
                    if len(self.ports) == 2:
                        ready.set()
            ready.set()  # end of output: the process is gone

        self.reader = threading.Thread(target=drain, daemon=True)
        self.reader.start()
        if not ready.wait(START_TIMEOUT_S) or len(self.ports) < 2:
            output = self.output()
            self.kill()
            raise AssertionError(f"server did not print both listening lines within "
                                 f"{START_TIMEOUT_S} s; output:\n{output}")
        host, port = self.ports["grpc"]
        self.grpc_address = f"{host}:{port}"
        host, port = self.ports["http"]
        self.http_port = port
        self.http_url = f"http://{host}:{port}"
        self.channel = grpc.insecure_channel(
            self.grpc_address, options=[("grpc.max_receive_message_length", -1)])
        self.alignment = PB.alignment_grpc.AlignmentServiceStub(self.channel)
        self.health = PB.health_grpc.HealthStub(self.channel)

    def stderr(self):
        try:
            with open(self.stderr_path, encoding="utf-8", errors="replace") as f:
                return f.read()
        except OSError:
            return ""

    def output(self):
        stderr = self.stderr()
        return "stdout:\n" + "".join(self.stdout_lines)[-4000:] + "\nstderr:\n" + stderr[-4000:]

    def terminate(self, timeout_s=EXIT_TIMEOUT_S):
        """SIGTERM and wait; the exit status, or None if it had to be killed."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            return None
        finally:
            self.channel.close()

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.reader.join(5)
        self.proc.stdout.close()

    def close(self):
        self.kill()
        self.log_dir.cleanup()


class CurlError(AssertionError):
    def __init__(self, message, returncode):
        super().__init__(message)
        self.returncode = returncode


class HttpReply:
    def __init__(self, status, content_type, body):
        self.status, self.content_type, self.body = status, content_type, body

    def json(self):
        return json.loads(self.body)


def curl(url, method="GET", body=None, content_type="application/json", timeout_s=CALL_TIMEOUT_S,
         headers=("Expect:",)):
    """One exchange with curl; raises when curl itself fails (no connection, timeout)."""
    with tempfile.TemporaryDirectory(prefix="radalign_e2e_curl_") as tmp:
        out = os.path.join(tmp, "body")
        cmd = ["curl", "-sS", "--max-time", str(timeout_s), "-o", out,
               "-w", "%{http_code}\\n%{content_type}", "-X", method, url]
        if body is not None:
            data = os.path.join(tmp, "request")
            with open(data, "wb") as f:
                f.write(body if isinstance(body, bytes) else body.encode())
            cmd += ["--data-binary", f"@{data}"]
            for header in headers:
                cmd += ["-H", header]
            if content_type is not None:
                cmd += ["-H", f"content-type: {content_type}"]
        result = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s + 10,
                                check=False)
        if result.returncode != 0:
            raise CurlError(f"curl {method} {url}: exit {result.returncode}: {result.stderr}",
                            result.returncode)
        status, _, ctype = result.stdout.partition("\n")
        with open(out, "rb") as f:
            return HttpReply(int(status), ctype, f.read().decode())


def parse_metrics(text):
    """Prometheus text format -> [(name, {label: value}, float)]."""
    samples = []
    label = re.compile(r'\s*([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"\s*,?')
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        match = re.match(r"([a-zA-Z_:][a-zA-Z0-9_:]*)(\{.*\})?\s+(\S+)", line)
        if not match:
            raise AssertionError(f"not a sample line: {line!r}")
        labels = dict(label.findall(match.group(2)[1:-1])) if match.group(2) else {}
        samples.append((match.group(1), labels, float(match.group(3))))
    return samples


def metric_value(samples, name, **labels):
    """The sum over the samples of `name` whose labels include `labels`."""
    return sum(v for n, l, v in samples
               if n == name and all(l.get(k) == str(x) for k, x in labels.items()))


def paper_simulate_request(runs, include_tracks=True):
    """The paper's scenario as the CLI prints it, so that all transports send the same."""
    result = subprocess.run([ARGS.cli, "simulate", "--paper", "--runs", str(runs),
                             "--print-request"], capture_output=True, text=True, timeout=60,
                            check=True)
    request = json.loads(result.stdout)
    if not include_tracks:
        request.pop("includeTracks", None)
    return request


class ServerTestCase(unittest.TestCase):
    def setUp(self):
        if SERVER is None or SERVER.proc.poll() is not None:
            self.fail("the shared server is not running" +
                      ("" if SERVER is None else "; output:\n" + SERVER.output()))
        self.server = SERVER

    def grpc_fit(self, request_json):
        request = json_format.ParseDict(request_json, PB.alignment.FitRequest())
        return self.server.alignment.Fit(request, timeout=CALL_TIMEOUT_S)

    def http_post(self, route, body, **kwargs):
        if not isinstance(body, (str, bytes)):
            body = json.dumps(body)
        return curl(self.server.http_url + route, "POST", body, **kwargs)

    def assert_grpc_error(self, call, code, *fragments):
        with self.assertRaises(grpc.RpcError) as raised:
            call()
        error = raised.exception
        self.assertEqual(error.code(), code, error.details())
        for fragment in fragments:
            self.assertIn(fragment, error.details())
        return error.details()

    def assert_http_error(self, reply, status, code, *fragments):
        """The HTTP error contract: the status and {"code", "message", "details"}."""
        self.assertEqual(reply.status, status, reply.body)
        self.assertTrue(reply.content_type.startswith("application/json"), reply.content_type)
        body = reply.json()
        self.assertEqual(body["code"], GRPC_CODE[code], body)
        self.assertIsInstance(body["message"], str)
        self.assertIsInstance(body["details"], list)
        for fragment in fragments:
            self.assertIn(fragment, body["message"])
        return body["message"]


class FitTest(ServerTestCase):
    def test_grpc_fit_reaches_every_vectors_answer(self):
        for path in fit_vectors():
            with self.subTest(vector=os.path.basename(path)):
                case = load_vector(path)
                expected = case["expected"]
                response = self.grpc_fit(case["request"])
                tol = NOISELESS_TOL_ARCSEC if "noiseless" in path else NOISY_TOL_ARCSEC
                got = json_format.MessageToDict(response.bias)
                for key in BIAS_KEYS:
                    error_arcsec = abs(got.get(key, 0.0) - expected["biasRad"][key])
                    self.assertLess(error_arcsec * ARCSEC_PER_RAD, tol, key)
                self.assertEqual(response.samples, expected["samples"])
                self.assertAlmostEqual(response.rms_before_m, expected["rmsBeforeM"],
                                       delta=RMS_REL_TOL * expected["rmsBeforeM"])
                self.assertAlmostEqual(response.rms_after_m, expected["rmsAfterM"],
                                       delta=RMS_REL_TOL * expected["rmsAfterM"] + RMS_ABS_TOL_M)
                self.assertEqual(len(response.tracks), len(case["request"]["tracks"]))

    def test_http_gives_the_same_answers_as_grpc(self):
        for path in fit_vectors():
            with self.subTest(vector=os.path.basename(path)):
                request = load_vector(path)["request"]
                over_grpc = self.grpc_fit(request)
                reply = self.http_post("/v1/alignment:fit", request)
                self.assertEqual(reply.status, 200, reply.body)
                self.assertTrue(reply.content_type.startswith("application/json"),
                                reply.content_type)
                body = reply.json()
                for key in BIAS_KEYS:  # identical, not merely close: the same computation
                    self.assertEqual(body["bias"].get(key, 0.0),
                                     json_format.MessageToDict(over_grpc.bias).get(key, 0.0), key)
                over_http = json_format.Parse(reply.body, PB.alignment.FitResponse())
                self.assertEqual(over_http, over_grpc)

    def test_snake_case_names_are_accepted_over_http(self):
        request = load_vector(os.path.join(ARGS.vectors, "fit_noiseless.json"))["request"]
        snake = json_format.MessageToDict(json_format.ParseDict(request, PB.alignment.FitRequest()),
                                          preserving_proto_field_name=True)
        self.assertIn("range_m", snake["tracks"][0])
        reply = self.http_post("/v1/alignment:fit", snake)
        self.assertEqual(reply.status, 200, reply.body)
        self.assertEqual(json_format.Parse(reply.body, PB.alignment.FitResponse()),
                         self.grpc_fit(request))


class SimulateTest(ServerTestCase):
    def test_simulate_over_both_transports(self):
        request_json = paper_simulate_request(runs=4)
        request = json_format.ParseDict(request_json, PB.alignment.SimulateRequest())
        over_grpc = self.server.alignment.Simulate(request, timeout=CALL_TIMEOUT_S)
        self.assertEqual(len(over_grpc.rms_vs_time), len(request.report_times_s))
        self.assertEqual([p.time_s for p in over_grpc.rms_vs_time], list(request.report_times_s))
        self.assertEqual(len(over_grpc.targets), 4)
        self.assertEqual(len(over_grpc.tracks), 4)  # include_tracks
        self.assertEqual(len(over_grpc.fit_request.tracks), 4)

        reply = self.http_post("/v1/scenarios:simulate", request_json)
        self.assertEqual(reply.status, 200, reply.body[:500])
        over_http = json_format.Parse(reply.body, PB.alignment.SimulateResponse())
        self.assertEqual(over_http, over_grpc)  # seeded: the same runs on either transport

        # Run 0's tracks, sent back to Fit, give the bias the data was made with, to within
        # what the noise allows: the paper's floor of half the misalignment.
        fit = self.server.alignment.Fit(over_grpc.fit_request, timeout=CALL_TIMEOUT_S)
        truth = request.true_bias
        error = math.hypot(fit.bias.epsilon_rad - truth.epsilon_rad,
                           fit.bias.tau_rad - truth.tau_rad, fit.bias.beta_a_rad - truth.beta_a_rad)
        misalignment = math.hypot(truth.epsilon_rad, truth.tau_rad, truth.beta_a_rad)
        self.assertLess(error, misalignment / 2)
        # The fit_request declares Simulate's own smoother and noise, so its stddev is the
        # propagated one, of the size the runs reported on average over the whole duration.
        self.assertEqual(fit.uncertainty, PB.alignment.SMOOTHER_PROPAGATION)
        mean = over_grpc.rms_vs_time[-1].mean_reported_stddev
        for key in ("epsilon_rad", "tau_rad", "beta_a_rad"):
            ratio = getattr(fit.bias_stddev, key) / getattr(mean, key)
            self.assertTrue(0.5 < ratio < 2.0, (key, ratio))


# The warning of a Fit of smoothed tracks whose smoother is not declared (api/convert.cc), exactly.
UNDECLARED_SMOOTHER_WARNING = (
    "bias_stddev: not reported: the tracks are smoothed (options.input SMOOTHED) and "
    "options.tracks_smoothed_by does not say by what; a smoothed track's errors are correlated "
    "along it, so the residuals do not give the estimate's uncertainty. Declare "
    "options.tracks_smoothed_by and options.noise (the raw plots' noise), or send raw plots with "
    "options.input RAW")


class UncertaintyTest(ServerTestCase):
    """The reported stddev is calibrated or absent (issue 12), alike over both transports."""

    def request(self, options=None):
        request = load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"]
        if options is not None:
            request["options"] = options
        return request

    def both(self, request):
        """The gRPC answer and the HTTP body (as JSON), checked to be the same message."""
        over_grpc = self.grpc_fit(request)
        reply = self.http_post("/v1/alignment:fit", request)
        self.assertEqual(reply.status, 200, reply.body)
        self.assertEqual(json_format.Parse(reply.body, PB.alignment.FitResponse()), over_grpc)
        return over_grpc, reply.json()

    def test_smoothed_input_with_no_declared_smoother_gives_no_stddev_and_the_warning(self):
        over_grpc, body = self.both(self.request())
        self.assertFalse(over_grpc.HasField("bias_stddev"))
        self.assertEqual(over_grpc.uncertainty, PB.alignment.UNCERTAINTY_NONE)
        self.assertEqual(list(over_grpc.warnings), [UNDECLARED_SMOOTHER_WARNING])
        self.assertNotIn("biasStddev", body)
        self.assertNotIn("uncertainty", body)  # UNCERTAINTY_NONE is the enum's zero
        self.assertEqual(body["warnings"], [UNDECLARED_SMOOTHER_WARNING])

    def test_a_declared_smoother_and_its_noise_give_the_propagated_stddev(self):
        noise = load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["expected"]["noise"]
        undeclared, _ = self.both(self.request())
        for smoother in ("SMOOTHER_FORWARD_FILTER", "SMOOTHER_RTS"):
            with self.subTest(smoother=smoother):
                over_grpc, body = self.both(self.request(
                    {"tracksSmoothedBy": smoother, "processNoiseM2PerS3": 1e-6, "noise": noise}))
                self.assertEqual(over_grpc.uncertainty, PB.alignment.SMOOTHER_PROPAGATION)
                self.assertTrue(over_grpc.HasField("bias_stddev"))
                self.assertEqual(list(over_grpc.warnings), [])
                self.assertEqual(body["uncertainty"], "SMOOTHER_PROPAGATION")
                for key in BIAS_KEYS:
                    self.assertGreater(body["biasStddev"][key], 0.0, key)
                # Only the stddev depends on the declaration.
                self.assertEqual(over_grpc.bias, undeclared.bias)

    def test_raw_plots_declared_smoothed_are_refused_on_both_transports(self):
        request = self.request({"input": "RAW", "tracksSmoothedBy": "SMOOTHER_RTS"})
        fragments = ("options.tracks_smoothed_by: ", "raw plots (options.input RAW) are not "
                     "smoothed")
        self.assert_grpc_error(lambda: self.grpc_fit(request), grpc.StatusCode.INVALID_ARGUMENT,
                               *fragments)
        self.assert_http_error(self.http_post("/v1/alignment:fit", request), 400,
                               "INVALID_ARGUMENT", *fragments)


class OperationsTest(ServerTestCase):
    def test_grpc_health_is_serving(self):
        response = self.server.health.Check(PB.health.HealthCheckRequest(service=""),
                                            timeout=CALL_TIMEOUT_S)
        self.assertEqual(response.status, PB.health.HealthCheckResponse.SERVING)

    def test_http_probes_answer_200(self):
        for route in ("/healthz", "/readyz"):
            with self.subTest(route=route):
                self.assertEqual(curl(self.server.http_url + route).status, 200)

    def test_http_keeps_the_connection_alive(self):
        url = self.server.http_url + "/healthz"
        result = subprocess.run(["curl", "-sS", "--max-time", "30", "-o", "/dev/null", "-o",
                                 "/dev/null", "-w", "%{http_code} %{num_connects}\\n", url, url],
                                capture_output=True, text=True, timeout=40, check=False)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertEqual(result.stdout.split("\n")[:2], ["200 1", "200 0"])  # one connection

    def test_one_log_line_per_request(self):
        request = load_vector(os.path.join(ARGS.vectors, "fit_noiseless.json"))["request"]
        before = self.server.stderr().count("\n")
        self.grpc_fit(request)
        self.assertEqual(self.http_post("/v1/alignment:fit", request).status, 200)
        deadline = time.monotonic() + 10
        while True:
            lines = self.server.stderr().splitlines()[before:]
            if len(lines) >= 2 or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        fits = [dict(re.findall(r'(\w+)=("(?:[^"\\]|\\.)*"|\S*)', line)) for line in lines]
        self.assertEqual(len(fits), 2, lines)
        for fields, transport in zip(fits, ("grpc", "http")):
            self.assertEqual(fields.get("transport"), transport, fields)
            self.assertEqual(fields.get("samples"), "1200", fields)
            self.assertEqual(fields.get("code"), "OK", fields)
            self.assertGreater(float(fields.get("duration_ms", "-1")), 0, fields)

    def reflect(self, **request_fields):
        stub = PB.reflection_grpc.ServerReflectionStub(self.server.channel)
        request = PB.reflection.ServerReflectionRequest(**request_fields)
        responses = list(stub.ServerReflectionInfo(iter([request]), timeout=CALL_TIMEOUT_S))
        self.assertEqual(len(responses), 1)
        return responses[0]

    def test_reflection_lists_and_describes_the_service(self):
        listed = self.reflect(list_services="")
        names = {s.name for s in listed.list_services_response.service}
        self.assertIn(SERVICE, names)
        self.assertIn("grpc.health.v1.Health", names)

        described = self.reflect(file_containing_symbol=SERVICE)
        files = [descriptor_pb2.FileDescriptorProto.FromString(b)
                 for b in described.file_descriptor_response.file_descriptor_proto]
        services = {f"{f.package}.{s.name}": {m.name for m in s.method}
                    for f in files for s in f.service}
        self.assertEqual(services.get(SERVICE), {"Fit", "Simulate"}, services)


def bad_fit_requests():
    """(name, request JSON, fragments the message must hold) for the validation rules."""
    base = load_vector(os.path.join(ARGS.vectors, "fit_noiseless.json"))["request"]

    def variant(change):
        request = json.loads(json.dumps(base))
        change(request)
        return request

    def sin_over_one(r):
        r["tracks"][2]["sinPhiB"][17] = 1.5

    def negative_range(r):
        r["tracks"][0]["rangeM"][3] = -1.0

    def short_array(r):
        del r["tracks"][1]["sinPhiB"][5]

    def time_backwards(r):
        r["tracks"][3]["timeS"][10] = r["tracks"][3]["timeS"][9] - 1.0

    return [
        ("|sin| > 1", variant(sin_over_one), ["tracks[2].sin_phi_b[17]"]),
        ("range <= 0", variant(negative_range), ["tracks[0].range_m[3]"]),
        ("unequal lengths", variant(short_array), ["tracks[1].sin_phi_b"]),
        ("time decreasing", variant(time_backwards), ["tracks[3].time_s[10]"]),
    ]


class ErrorTest(ServerTestCase):
    def test_bad_fit_requests_name_the_field_on_both_transports(self):
        for name, request, fragments in bad_fit_requests():
            with self.subTest(case=name):
                grpc_message = self.assert_grpc_error(lambda: self.grpc_fit(request),
                                                      grpc.StatusCode.INVALID_ARGUMENT, *fragments)
                reply = self.http_post("/v1/alignment:fit", request)
                http_message = self.assert_http_error(reply, 400, "INVALID_ARGUMENT", *fragments)
                self.assertEqual(http_message, grpc_message)  # one error, mapped per transport

    def test_field_violations_in_the_details_of_both_transports(self):
        name, request, (field,) = bad_fit_requests()[0]
        with self.assertRaises(grpc.RpcError) as raised:
            self.grpc_fit(request)
        trailers = dict(raised.exception.trailing_metadata() or ())
        self.assertIn("grpc-status-details-bin", trailers, name)
        status = PB.rpc_status.Status.FromString(trailers["grpc-status-details-bin"])
        self.assertEqual(status.code, GRPC_CODE["INVALID_ARGUMENT"])
        self.assertEqual(status.message, raised.exception.details())
        self.assertEqual(len(status.details), 1)
        bad_request = PB.rpc_details.BadRequest()
        self.assertTrue(status.details[0].Unpack(bad_request), status.details[0].type_url)
        self.assertEqual([v.field for v in bad_request.field_violations], [field])
        self.assertEqual(bad_request.field_violations[0].description, "|value| > 1")

        body = self.http_post("/v1/alignment:fit", request).json()
        self.assertEqual(len(body["details"]), 1)
        detail = dict(body["details"][0])
        self.assertEqual(detail.pop("@type"), "type.googleapis.com/google.rpc.BadRequest")
        self.assertEqual(detail, json_format.MessageToDict(bad_request))

    def test_over_a_request_limit_is_resource_exhausted(self):
        request_json = paper_simulate_request(runs=1)
        request_json["monteCarloRuns"] = 1_000_000
        request = json_format.ParseDict(request_json, PB.alignment.SimulateRequest())
        self.assert_grpc_error(lambda: self.server.alignment.Simulate(request,
                                                                      timeout=CALL_TIMEOUT_S),
                               grpc.StatusCode.RESOURCE_EXHAUSTED, "monte_carlo_runs")
        reply = self.http_post("/v1/scenarios:simulate", request_json)
        self.assert_http_error(reply, 429, "RESOURCE_EXHAUSTED", "monte_carlo_runs")

    def test_http_body_errors(self):
        request = load_vector(os.path.join(ARGS.vectors, "fit_noiseless.json"))["request"]
        unknown = json.loads(json.dumps(request))
        unknown["tracks"][2]["rangeMeters"] = []
        self.assert_http_error(self.http_post("/v1/alignment:fit", unknown), 400,
                               "INVALID_ARGUMENT", "rangeMeters")
        self.assert_http_error(self.http_post("/v1/alignment:fit", '{"tracks": ['), 400,
                               "INVALID_ARGUMENT")
        self.assert_http_error(self.http_post("/v1/alignment:fit", '{"options": {"solver": "X"}}'),
                               400, "INVALID_ARGUMENT", "options.solver")
        # A key given twice (here both names of one field): two parsers could read it differently.
        self.assert_http_error(
            self.http_post("/v1/alignment:fit", '{"nominal": {"tauRad": 0.1, "tau_rad": 0.2}}'),
            400, "INVALID_ARGUMENT", "nominal.tau_rad: given twice")
        reply = self.http_post("/v1/alignment:fit", json.dumps(request), content_type="text/plain")
        self.assertEqual(reply.status, 415, reply.body)
        self.assertEqual(reply.json()["code"], GRPC_CODE["INVALID_ARGUMENT"], reply.body)

    def test_http_routes_and_methods(self):
        self.assert_http_error(curl(self.server.http_url + "/v1/nothing:here", "POST", "{}"), 404,
                               "NOT_FOUND")
        self.assert_http_error(curl(self.server.http_url + "/nothing"), 404, "NOT_FOUND")
        reply = curl(self.server.http_url + "/v1/alignment:fit")  # GET
        self.assertEqual(reply.status, 405, reply.body)
        self.assertIn("code", reply.json())
        reply = curl(self.server.http_url + "/metrics", "POST", "{}")
        self.assertEqual(reply.status, 405, reply.body)

    def test_every_way_of_sending_a_body_gives_the_same_answer(self):
        # A Content-Length body is read straight into the request; a chunked one goes through
        # beast's parser; Expect: 100-continue gets its interim answer first; and two requests
        # written at once must not lose the second's bytes, read together with the first's body.
        request = json.dumps(load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"])
        plain = self.http_post("/v1/alignment:fit", request)
        self.assertEqual(plain.status, 200, plain.body)
        for headers in (("Transfer-Encoding: chunked", "Expect:"), ("Expect: 100-continue",)):
            with self.subTest(headers=headers):
                reply = self.http_post("/v1/alignment:fit", request, headers=headers)
                self.assertEqual(reply.status, 200, reply.body)
                self.assertEqual(reply.json()["bias"], plain.json()["bias"])
        host, port = urllib.parse.urlsplit(self.server.http_url).netloc.rsplit(":", 1)
        one = (f"POST /v1/alignment:fit HTTP/1.1\r\nHost: {host}\r\n"
               f"Content-Type: application/json\r\nContent-Length: {len(request)}\r\n\r\n"
               f"{request}").encode()
        answers, received = [], b""
        with socket.create_connection((host, int(port)), timeout=CALL_TIMEOUT_S) as conn:
            conn.sendall(one + one)
            while len(answers) < 2:
                head_end = received.find(b"\r\n\r\n")
                length = re.search(rb"(?i)content-length: *(\d+)", received[:max(head_end, 0)])
                if head_end >= 0 and length and len(received) >= head_end + 4 + int(length[1]):
                    body_end = head_end + 4 + int(length[1])
                    self.assertTrue(received.startswith(b"HTTP/1.1 200"), received[:300])
                    answers.append(json.loads(received[head_end + 4:body_end]))
                    received = received[body_end:]
                    continue
                chunk = conn.recv(1 << 16)
                self.assertTrue(chunk, f"connection closed after {len(answers)} answers")
                received += chunk
        self.assertEqual([a["bias"] for a in answers], [plain.json()["bias"]] * 2)
        reply = self.http_post("/v1/alignment:fit", b" " * ((64 << 20) + 1) + b"{}",
                               headers=("Transfer-Encoding: chunked", "Expect:"))
        self.assert_http_error(reply, 413, "RESOURCE_EXHAUSTED")

    def test_over_the_size_limit(self):
        # The default limit is 64 MiB on both transports (issue 3); one byte more of a body.
        limit = 64 << 20
        reply = self.http_post("/v1/alignment:fit", b" " * (limit + 1) + b"{}")
        self.assert_http_error(reply, 413, "RESOURCE_EXHAUSTED")
        # gRPC: a payload over the receive limit is refused before it is parsed.
        raw = self.server.channel.unary_unary(f"/{SERVICE}/Fit",
                                              request_serializer=lambda b: b,
                                              response_deserializer=lambda b: b)
        self.assert_grpc_error(lambda: raw(b"\0" * (limit + 1), timeout=CALL_TIMEOUT_S),
                               grpc.StatusCode.RESOURCE_EXHAUSTED)


class MetricsTest(ServerTestCase):
    def scrape(self):
        reply = curl(self.server.http_url + "/metrics")
        self.assertEqual(reply.status, 200)
        self.assertTrue(reply.content_type.startswith("text/plain"), reply.content_type)
        self.assertIn("version=0.0.4", reply.content_type)
        return reply.body

    def test_promtool_passes_and_counters_count(self):
        request = load_vector(os.path.join(ARGS.vectors, "fit_noiseless.json"))["request"]
        before = parse_metrics(self.scrape())
        for _ in range(2):
            self.grpc_fit(request)
        self.assert_grpc_error(lambda: self.grpc_fit(bad_fit_requests()[0][1]),
                               grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(self.http_post("/v1/alignment:fit", request).status, 200)
        self.assertEqual(self.http_post("/v1/alignment:fit", "{").status, 400)
        text = self.scrape()
        after = parse_metrics(text)

        check = subprocess.run(["promtool", "check", "metrics"], input=text, capture_output=True,
                               text=True, timeout=60, check=False)
        self.assertEqual(check.returncode, 0, check.stdout + check.stderr)

        def delta(name, **labels):
            return metric_value(after, name, **labels) - metric_value(before, name, **labels)

        fit = {"grpc_service": SERVICE, "grpc_method": "Fit", "grpc_type": "unary"}
        self.assertEqual(delta("grpc_server_started_total", **fit), 3)
        self.assertEqual(delta("grpc_server_handled_total", grpc_code="OK", **fit), 2)
        self.assertEqual(
            delta("grpc_server_handled_total", grpc_code=go_code("INVALID_ARGUMENT"), **fit), 1)
        self.assertEqual(delta("grpc_server_handling_seconds_count", **fit), 3)
        route = {"method": "POST", "route": "/v1/alignment:fit"}
        self.assertEqual(delta("http_requests_total", code="200", **route), 1)
        self.assertEqual(delta("http_requests_total", code="400", **route), 1)
        self.assertEqual(delta("http_request_duration_seconds_count", **route), 2)
        # Label sets are resolved at start-up: a method not yet called is already there at 0.
        names = {(n, l.get("grpc_method"), l.get("grpc_code")) for n, l, _ in after}
        self.assertIn(("grpc_server_handled_total", "Simulate", go_code("DEADLINE_EXCEEDED")),
                      names)

    def test_prometheus_scrapes_the_service(self):
        self.grpc_fit(load_vector(os.path.join(ARGS.vectors, "fit_noiseless.json"))["request"])
        with tempfile.TemporaryDirectory(prefix="radalign_e2e_prometheus_") as tmp:
            config = os.path.join(tmp, "prometheus.yml")
            with open(config, "w", encoding="utf-8") as f:
                f.write("global:\n  scrape_interval: 1s\n  scrape_timeout: 1s\n"
                        "scrape_configs:\n  - job_name: radalign\n    static_configs:\n"
                        f"      - targets: ['127.0.0.1:{self.server.http_port}']\n")
            port = free_port()
            with open(os.path.join(tmp, "log"), "wb") as log:
                prometheus = subprocess.Popen(
                    ["prometheus", f"--config.file={config}",
                     f"--storage.tsdb.path={os.path.join(tmp, 'data')}",
                     f"--web.listen-address=127.0.0.1:{port}"],
                    stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
            try:
                api = f"http://127.0.0.1:{port}/api/v1/"
                target = self.poll(lambda: self.target_up(api), "the radalign target up")
                self.assertEqual(target["scrapeUrl"],
                                 f"http://127.0.0.1:{self.server.http_port}/metrics")
                query = ('grpc_server_handled_total{job="radalign",grpc_method="Fit",'
                         'grpc_code="OK"}')
                result = self.poll(lambda: self.query(api, query), "the Fit counter in a query")
                self.assertGreaterEqual(float(result[0]["value"][1]), 1)
                http = self.poll(lambda: self.query(api, 'http_requests_total{job="radalign"}'),
                                 "the HTTP counter in a query")
                self.assertIn("/metrics", {r["metric"].get("route") for r in http})
            except AssertionError:
                with open(os.path.join(tmp, "log"), encoding="utf-8", errors="replace") as f:
                    sys.stderr.write("prometheus log:\n" + f.read()[-3000:])
                raise
            finally:
                prometheus.terminate()
                try:
                    prometheus.wait(20)
                except subprocess.TimeoutExpired:
                    prometheus.kill()
                    prometheus.wait(10)

    @staticmethod
    def poll(get, what):
        deadline = time.monotonic() + PROMETHEUS_TIMEOUT_S
        last_error = None
        while time.monotonic() < deadline:
            try:
                value = get()
                if value:
                    return value
            except OSError as error:  # not listening yet
                last_error = error
            time.sleep(0.5)
        raise AssertionError(f"no {what} within {PROMETHEUS_TIMEOUT_S} s ({last_error})")

    @staticmethod
    def get_json(url):
        with urllib.request.urlopen(url, timeout=10) as reply:
            body = json.load(reply)
        if body.get("status") != "success":
            raise AssertionError(body)
        return body["data"]

    def target_up(self, api):
        for target in self.get_json(api + "targets")["activeTargets"]:
            if target["labels"].get("job") == "radalign" and target["health"] == "up":
                return target
        return None

    def query(self, api, expression):
        return self.get_json(api + "query?" + urllib.parse.urlencode({"query": expression}))[
            "result"]


class CliTest(ServerTestCase):
    def cli(self, *args, timeout=CALL_TIMEOUT_S):
        return subprocess.run([ARGS.cli, *args], capture_output=True, text=True,
                              timeout=timeout, check=False)

    def transports(self):
        return [["--local"], ["--grpc", self.server.grpc_address], ["--http", self.server.http_url]]

    def test_the_same_json_over_every_transport(self):
        with tempfile.TemporaryDirectory(prefix="radalign_e2e_cli_") as tmp:
            fit = os.path.join(tmp, "fit.json")
            with open(fit, "w", encoding="utf-8") as f:
                json.dump(load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"],
                          f)
            outputs = {}
            for transport in self.transports():
                result = self.cli("fit", *transport, fit)
                self.assertEqual(result.returncode, 0, result.stderr)
                outputs[transport[0]] = result.stdout
            # Smoothed input (the default) by an undeclared smoother: no stddev, the warning.
            self.assertNotIn("biasStddev", outputs["--local"])
            self.assertIn("bias_stddev: not reported", outputs["--local"])
            self.assertEqual(outputs["--grpc"], outputs["--local"])
            self.assertEqual(outputs["--http"], outputs["--local"])

            simulate = os.path.join(tmp, "simulate.json")
            with open(simulate, "w", encoding="utf-8") as f:
                json.dump(paper_simulate_request(runs=3), f)
            outputs = {}
            for transport in self.transports():
                result = self.cli("simulate", *transport, simulate)
                self.assertEqual(result.returncode, 0, result.stderr)
                outputs[transport[0]] = result.stdout
            self.assertIn("rmsVsTime", outputs["--local"])
            self.assertEqual(outputs["--grpc"], outputs["--local"])
            self.assertEqual(outputs["--http"], outputs["--local"])

    def test_bad_input_reads_the_same_over_every_transport(self):
        with tempfile.TemporaryDirectory(prefix="radalign_e2e_cli_") as tmp:
            bad = os.path.join(tmp, "bad.json")
            with open(bad, "w", encoding="utf-8") as f:
                json.dump(bad_fit_requests()[0][1], f)
            lines = {}
            for transport in self.transports():
                result = self.cli("fit", *transport, bad)
                self.assertEqual(result.returncode, 2, result.stderr)
                self.assertEqual(result.stdout, "")
                lines[transport[0]] = result.stderr
            self.assertIn("tracks[2].sin_phi_b[17]", lines["--local"])
            self.assertEqual(len(lines["--local"].splitlines()), 1)
            self.assertEqual(lines["--grpc"], lines["--local"])
            self.assertEqual(lines["--http"], lines["--local"])

    def test_health_command(self):
        for transport in self.transports()[1:]:
            with self.subTest(transport=transport[0]):
                result = self.cli("health", *transport)
                self.assertEqual(result.returncode, 0, result.stderr)
                self.assertIn("SERVING", result.stdout)
                self.assertNotIn("NOT_SERVING", result.stdout)

    def test_ctrl_c_cancels_a_remote_simulate(self):
        with tempfile.TemporaryDirectory(prefix="radalign_e2e_cli_") as tmp:
            long_run = os.path.join(tmp, "simulate.json")
            with open(long_run, "w", encoding="utf-8") as f:  # minutes of Monte Carlo
                # Under the default cost cap (30 s of CPU estimated: 25 s with the reported
                # stddev's prefix sums), still many seconds.
                json.dump(paper_simulate_request(runs=1_000, include_tracks=False), f)
            for transport in self.transports()[1:]:
                with self.subTest(transport=transport[0]):
                    self.interrupt_simulate(transport, long_run)

    def interrupt_simulate(self, transport, request_path):
        server = self.server
        before = parse_metrics(curl(server.http_url + "/metrics").body)
        proc = subprocess.Popen([ARGS.cli, "simulate", *transport, request_path],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            wait_for_in_flight(server, **{transport[0][2:]: 1})
            proc.send_signal(signal.SIGINT)
            stdout, stderr = proc.communicate(timeout=CALL_TIMEOUT_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=10)
        self.assertEqual(proc.returncode, 130, stderr)
        self.assertIn("interrupted", stderr)
        self.assertEqual(stdout, "")
        # The server stops the Monte Carlo (else the other tests would queue behind 1,500 runs):
        # nothing stays in flight.
        wait_for_in_flight(server, grpc=0, http=0)
        if transport[0] == "--grpc":
            after = parse_metrics(curl(server.http_url + "/metrics").body)
            simulate = {"grpc_method": "Simulate", "grpc_code": go_code("CANCELLED")}
            self.assertEqual(metric_value(after, "grpc_server_handled_total", **simulate) -
                             metric_value(before, "grpc_server_handled_total", **simulate), 1)


def wait_for_in_flight(server, **want):
    """Until radalign_requests_in_flight{transport=T} equals want[T] for each T given."""
    deadline = time.monotonic() + CALL_TIMEOUT_S
    while True:
        samples = parse_metrics(curl(server.http_url + "/metrics").body)
        now = {t: metric_value(samples, "radalign_requests_in_flight", transport=t) for t in want}
        if now == want:
            return
        if time.monotonic() > deadline:
            raise AssertionError(f"requests in flight {now}, not {want}, after {CALL_TIMEOUT_S} s")
        time.sleep(0.05)


class StartupTest(unittest.TestCase):
    def test_environment_sets_the_listen_addresses(self):
        server = Server(env={"RADALIGN_GRPC_LISTEN": "127.0.0.1:0",
                             "RADALIGN_HTTP_LISTEN": "127.0.0.1:0"})
        self.addCleanup(server.close)
        self.assertEqual(curl(server.http_url + "/healthz").status, 200)
        response = server.health.Check(PB.health.HealthCheckRequest(), timeout=CALL_TIMEOUT_S)
        self.assertEqual(response.status, PB.health.HealthCheckResponse.SERVING)
        self.assertEqual(server.terminate(), 0, server.output())

    def test_threads_run_as_sched_other_unless_told_batch(self):
        # Field 41 of /proc/PID/task/TID/stat is the policy: 3 is SCHED_BATCH, 0 SCHED_OTHER.
        def policies(server):
            out = set()
            for task in glob.glob(f"/proc/{server.proc.pid}/task/*/stat"):
                with open(task) as f:
                    out.add(int(f.read().rsplit(")", 1)[1].split()[38]))
            return out

        for args, want in (((), {0}), (("--scheduling", "batch"), {3}),
                           (("--scheduling", "normal"), {0})):
            server = Server(*args)
            self.addCleanup(server.close)
            self.assertEqual(curl(server.http_url + "/healthz").status, 200)
            self.assertEqual(policies(server), want, args)
            self.assertEqual(server.terminate(), 0, server.output())

    def test_help_lists_every_setting(self):
        result = subprocess.run([ARGS.server, "--help"], capture_output=True, text=True,
                                timeout=30, check=False)
        self.assertEqual(result.returncode, 0, result.stderr)
        for name in ("--grpc-listen", "--http-listen", "RADALIGN_GRPC_LISTEN",
                     "RADALIGN_HTTP_LISTEN", "127.0.0.1:50051", "127.0.0.1:8080"):
            self.assertIn(name, result.stdout)


class ShutdownTest(unittest.TestCase):
    """SIGTERM: NOT_SERVING, stop accepting, drain what is in flight, exit 0 (its own server)."""

    def start(self, *args):
        self.server = Server(*args)
        self.addCleanup(self.server.close)
        return self.server

    def test_sigterm_during_a_long_simulate_drains_and_exits_0(self):
        server = self.start()
        if "asan" in sanitizers(server.proc.pid):
            self.skipTest("200 runs under ASan (over 2 min) outlast any drain a test can wait for")
        # Long enough to be in flight when SIGTERM comes (seconds here), short enough to finish
        # within the drain deadline.
        request, over_grpc, over_http = self.simulate_in_flight(server, runs=200)

        server.proc.send_signal(signal.SIGTERM)
        self.wait_not_serving()
        # `radalign health` says so too (exit 1: not serving, or no longer reachable).
        for transport in (["--grpc", server.grpc_address], ["--http", server.http_url]):
            result = subprocess.run([ARGS.cli, "health", *transport, "--deadline-s", "5"],
                                    capture_output=True, text=True, timeout=30, check=False)
            self.assertEqual(result.returncode, 1, transport[0] + ": " + result.stdout)

        # Both calls in flight complete, in full.
        response = over_grpc.result(timeout=CALL_TIMEOUT_S)
        self.assertEqual(len(response.rms_vs_time), len(request.report_times_s))
        self.assertEqual(response.monte_carlo_runs, 200)
        reply = over_http.get(timeout=CALL_TIMEOUT_S)
        self.assertIsInstance(reply, HttpReply, reply)
        self.assertEqual(reply.status, 200, reply.body[:500])
        self.assertEqual(json_format.Parse(reply.body, PB.alignment.SimulateResponse()), response)

        code = server.terminate()
        self.assertEqual(code, 0, server.output())
        # And nothing listens any more.
        with self.assertRaises(CurlError) as raised:
            curl(server.http_url + "/healthz", timeout_s=5)
        self.assertEqual(raised.exception.returncode, CURL_COULDNT_CONNECT)

    def test_past_the_drain_deadline_calls_end_cleanly_and_it_exits_0(self):
        # Without the cost cap and the budget, which would refuse these studies at once.
        server = self.start("--drain-timeout-s", "0.5", *UNCAPPED)
        # Minutes of Monte Carlo: the server exits in time only if the drain deadline cancels it.
        request, over_grpc, over_http = self.simulate_in_flight(server, runs=100_000)

        server.proc.send_signal(signal.SIGTERM)
        self.wait_not_serving()
        with self.assertRaises(grpc.RpcError) as raised:
            over_grpc.result(timeout=CALL_TIMEOUT_S)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.UNAVAILABLE,
                         raised.exception.details())
        reply = over_http.get(timeout=CALL_TIMEOUT_S)
        self.assertIsInstance(reply, HttpReply, reply)  # an answer, not a dropped connection
        self.assert_http_unavailable(reply)
        self.assertEqual(reply.json()["code"], GRPC_CODE["UNAVAILABLE"], reply.body)
        code = server.terminate()
        self.assertEqual(code, 0, server.output())

    def test_sigterm_at_full_load_answers_every_admitted_call_within_the_drain(self):
        drain_s = 3.0
        server = self.start("--drain-timeout-s", str(drain_s), *UNCAPPED)
        # Every worker busy: a study that outlives the drain on each transport, and fits that
        # keep arriving over both until the listeners close.
        _, over_grpc, over_http = self.simulate_in_flight(server, runs=100_000)
        fit_json = load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"]
        fit = json_format.ParseDict(fit_json, PB.alignment.FitRequest())
        outcomes, stop = queue.Queue(), threading.Event()

        def fits(transport):
            for _ in range(2000):  # bounded in count, and by the exit
                if stop.is_set():
                    return
                try:
                    if transport == "grpc":
                        server.alignment.Fit(fit, timeout=CALL_TIMEOUT_S)
                        outcomes.put(("grpc", "OK"))
                    else:
                        reply = curl(server.http_url + "/v1/alignment:fit", "POST",
                                     json.dumps(fit_json), timeout_s=CALL_TIMEOUT_S)
                        outcomes.put(("http", reply.status))
                except grpc.RpcError as error:
                    outcomes.put(("grpc", error.code().name))
                except CurlError as error:  # no connection: the listener has closed
                    outcomes.put(("http", f"curl exit {error.returncode}"))
                    return
        loaders = [threading.Thread(target=fits, args=(t,), daemon=True) for t in ("grpc", "http")]
        for loader in loaders:
            loader.start()
        time.sleep(0.5)
        start = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)
        code = server.proc.wait(EXIT_TIMEOUT_S)
        exit_s = time.monotonic() - start
        stop.set()
        for loader in loaders:
            loader.join(CALL_TIMEOUT_S)
        self.assertEqual(code, 0, server.output())
        # Not a benchmark: the drain timeout bounds the exit, with a margin for the machine.
        self.assertLess(exit_s, drain_s + 1.5 * TIME_SCALE, server.output())
        with self.assertRaises(grpc.RpcError) as raised:
            over_grpc.result(timeout=CALL_TIMEOUT_S)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.UNAVAILABLE)
        reply = over_http.get(timeout=CALL_TIMEOUT_S)
        self.assertIsInstance(reply, HttpReply, reply)
        self.assertEqual(reply.json()["code"], GRPC_CODE["UNAVAILABLE"], reply.body)
        seen = collections.Counter()
        while not outcomes.empty():
            seen[outcomes.get()] += 1
        self.assertIn(("grpc", "OK"), seen)
        self.assertIn(("http", 200), seen)
        # Every call the server admitted got an answer or a clean UNAVAILABLE: its own log.
        codes = collections.Counter(re.findall(r"transport=(grpc|http) .*?\bcode=(\w+)",
                                               server.stderr()))
        self.assertLessEqual(set(codes), {("grpc", "OK"), ("grpc", "UNAVAILABLE"),
                                          ("http", "OK"), ("http", "UNAVAILABLE")}, codes)
        self.assertIn(("grpc", "UNAVAILABLE"), codes)  # the studies, stopped by the drain
        # And what the clients saw: no INTERNAL, no dropped call, no other code. gRPC itself
        # refuses the calls that arrive once it shuts down (UNAVAILABLE), and cancels the few it
        # had received but not yet handed to the service (CANCELLED: never admitted, not in the
        # log). A curl that finds no listener (7) or one that closes as it connects (52, 56) was
        # not admitted either.
        allowed = {("grpc", "OK"), ("grpc", "UNAVAILABLE"), ("grpc", "CANCELLED"),
                   ("http", 200), ("http", 503)}
        allowed |= {("http", f"curl exit {n}") for n in (CURL_COULDNT_CONNECT, 52, 56)}
        self.assertLessEqual(set(seen), allowed, seen)

    def test_a_fit_that_outlives_the_drain_gets_unavailable_and_it_exits_in_time(self):
        drain_s = 1.0
        server = self.start("--drain-timeout-s", str(drain_s))
        # A Nelder-Mead fit of eight parameters with a robust loss walks its 96,000 samples in
        # every evaluation: about 5 s of work on a quiet core (the three angles alone take 1.4 s,
        # too close to the drain), which the drain's cancel stops within a block of samples.
        case = load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"]
        parameters = ["EPSILON", "TAU", "BETA_A", "RANGE_BIAS", "RANGE_GAIN", "SITE_NORTH",
                      "SITE_UP", "SITE_EAST"]
        fit_json = dict(case, tracks=case["tracks"] * 80,
                        options={"loss": "HUBER", "parameters": parameters})
        fit = json_format.ParseDict(fit_json, PB.alignment.FitRequest())
        over_grpc = server.alignment.Fit.future(fit, timeout=CALL_TIMEOUT_S)
        over_http = queue.Queue()
        threading.Thread(target=lambda: over_http.put(self.post_catching(
            fit_json, "/v1/alignment:fit")), daemon=True).start()
        wait_for_in_flight(server, grpc=1, http=1)
        time.sleep(0.5)  # both decoded and fitting
        start = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)
        code = server.proc.wait(EXIT_TIMEOUT_S)
        self.assertEqual(code, 0, server.output())
        self.assertLess(time.monotonic() - start, drain_s + 1.5 * TIME_SCALE, server.output())
        # Answered before the connections closed, not cut off by the exit.
        with self.assertRaises(grpc.RpcError) as raised:
            over_grpc.result(timeout=CALL_TIMEOUT_S)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.UNAVAILABLE)
        self.assertIn("shutting down", raised.exception.details())
        reply = over_http.get(timeout=CALL_TIMEOUT_S)
        self.assertIsInstance(reply, HttpReply, reply)
        self.assert_http_unavailable(reply)
        self.assertEqual(reply.json()["code"], GRPC_CODE["UNAVAILABLE"], reply.body)

    def assert_http_unavailable(self, reply):
        """503 with the error body; the code says why: UNAVAILABLE, or CANCELLED (API.md leaves
        CANCELLED's status open; the server maps it to 503, since an HTTP client cannot cancel)."""
        self.assertEqual(reply.status, 503, reply.body)
        body = reply.json()
        self.assertIn(body["code"], (GRPC_CODE["UNAVAILABLE"], GRPC_CODE["CANCELLED"]), body)
        self.assertTrue(body["message"], body)
        self.assertIsInstance(body["details"], list)

    def wait_not_serving(self):
        """Health turns away from SERVING: NOT_SERVING, or the listener is already closed."""
        health = PB.health_grpc.HealthStub(self.server.channel)
        deadline = time.monotonic() + 10
        while True:
            try:
                status = health.Check(PB.health.HealthCheckRequest(), timeout=2).status
            except grpc.RpcError as error:
                status = error.code()
            if status != PB.health.HealthCheckResponse.SERVING:
                return status
            self.assertLess(time.monotonic(), deadline, "still SERVING 10 s after SIGTERM")
            time.sleep(0.05)

    def simulate_in_flight(self, server, runs):
        """One paper Simulate of `runs` runs over each transport, both in flight on return: the
        request, the gRPC future and a queue that gets the HTTP reply (or its error)."""
        request_json = paper_simulate_request(runs=runs, include_tracks=False)
        request = json_format.ParseDict(request_json, PB.alignment.SimulateRequest())
        over_grpc = server.alignment.Simulate.future(request, timeout=CALL_TIMEOUT_S)
        over_http = queue.Queue()
        threading.Thread(target=lambda: over_http.put(self.post_catching(request_json)),
                         daemon=True).start()
        wait_for_in_flight(server, grpc=1, http=1)
        return request, over_grpc, over_http

    def post_catching(self, request_json, route="/v1/scenarios:simulate"):
        try:
            return curl(self.server.http_url + route, "POST", json.dumps(request_json))
        except AssertionError as error:
            return error


def http_exchange(url, path, body, headers=None, timeout_s=CALL_TIMEOUT_S):
    """One POST with http.client: (status, headers as a dict with lower-case names, body)."""
    import http.client
    parsed = urllib.parse.urlsplit(url)
    connection = http.client.HTTPConnection(parsed.hostname, parsed.port, timeout=timeout_s)
    try:
        connection.request("POST", path, body=json.dumps(body),
                           headers={"content-type": "application/json", **(headers or {})})
        response = connection.getresponse()
        return (response.status, {k.lower(): v for k, v in response.getheaders()},
                response.read().decode())
    finally:
        connection.close()


def vm_rss_bytes(pid):
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


class OverloadTest(unittest.TestCase):
    """README "Overload": the cost caps, admission by the budget, deadlines and memory (own servers)."""

    COSTLY = ({"monteCarloRuns": 100000}, "--max-request-cpu-s")  # 430 s of a worker before
    HUGE_ANSWER = ({"randomTargets": 2, "rateHz": 10000}, "--max-response-bytes")  # 243 MB

    def start(self, *args):
        server = Server(*args)
        self.addCleanup(server.close)
        return server

    def assert_refused_at_once(self, server, request_json, cap):
        request = json_format.ParseDict(request_json, PB.alignment.SimulateRequest())
        start = time.monotonic()
        with self.assertRaises(grpc.RpcError) as raised:
            server.alignment.Simulate(request, timeout=CALL_TIMEOUT_S)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.RESOURCE_EXHAUSTED)
        self.assertIn(cap, raised.exception.details())
        status, headers, body = http_exchange(server.http_url, "/v1/scenarios:simulate",
                                              request_json)
        self.assertEqual(status, 429, body)
        self.assertIn(cap, json.loads(body)["message"])
        self.assertNotIn("retry-after", headers)  # over a cap: retrying will not help
        # Refused before any work: hundreds of seconds, or gigabytes, otherwise.
        self.assertLess(time.monotonic() - start, 10)

    def test_costly_requests_are_refused_at_once_naming_the_cap_and_the_figure(self):
        server = self.start()
        self.assert_refused_at_once(server, *self.COSTLY)
        self.assert_refused_at_once(server, *self.HUGE_ANSWER)
        message = self.assert_grpc_message(server, self.COSTLY[0])
        self.assertRegex(message, r"an estimated \d+(\.\d)? s of CPU")
        # Ordinary requests still run.
        request = json_format.ParseDict(paper_simulate_request(runs=4),
                                        PB.alignment.SimulateRequest())
        self.assertEqual(server.alignment.Simulate(request, timeout=CALL_TIMEOUT_S)
                         .monte_carlo_runs, 4)
        self.assertEqual(server.terminate(), 0, server.output())

    def assert_grpc_message(self, server, request_json):
        request = json_format.ParseDict(request_json, PB.alignment.SimulateRequest())
        with self.assertRaises(grpc.RpcError) as raised:
            server.alignment.Simulate(request, timeout=CALL_TIMEOUT_S)
        return raised.exception.details()

    def test_past_the_budget_429_with_retry_after_and_fits_still_run(self):
        # Two workers, one kept for fits; a budget of 5 s of CPU, so that one long study fills
        # the studies' share.
        server = self.start("--workers", "2", "--fit-workers", "1", "--budget-cpu-s", "5",
                            "--max-request-cpu-s", "0")
        long_study = paper_simulate_request(runs=1_500, include_tracks=False)  # ~38 s estimated
        request = json_format.ParseDict(long_study, PB.alignment.SimulateRequest())
        first = server.alignment.Simulate.future(request, timeout=CALL_TIMEOUT_S)
        wait_for_in_flight(server, grpc=1)

        status, headers, body = http_exchange(server.http_url, "/v1/scenarios:simulate",
                                              long_study)
        self.assertEqual(status, 429, body)
        self.assertIn("--budget-cpu-s", json.loads(body)["message"])
        self.assertGreaterEqual(int(headers["retry-after"]), 1)
        with self.assertRaises(grpc.RpcError) as raised:
            server.alignment.Simulate(request, timeout=CALL_TIMEOUT_S)
        self.assertEqual(raised.exception.code(), grpc.StatusCode.RESOURCE_EXHAUSTED)
        pushback = dict(raised.exception.trailing_metadata() or ())
        self.assertGreaterEqual(int(pushback["grpc-retry-pushback-ms"]), 1000)

        # Fits are not locked out by the study: the worker kept for them answers.
        fit_json = load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"]
        fit = json_format.ParseDict(fit_json, PB.alignment.FitRequest())
        self.assertGreater(server.alignment.Fit(fit, timeout=10).samples, 0)
        self.assertEqual(curl(server.http_url + "/v1/alignment:fit", "POST",
                              json.dumps(fit_json), timeout_s=10).status, 200)

        # A caller that has gone frees its share: the next study is admitted.
        first.cancel()
        wait_for_in_flight(server, grpc=0)
        second = server.alignment.Simulate.future(request, timeout=CALL_TIMEOUT_S)
        wait_for_in_flight(server, grpc=1)
        second.cancel()
        wait_for_in_flight(server, grpc=0)
        self.assertEqual(server.terminate(), 0, server.output())

    def test_http_grpc_timeout_bounds_the_call(self):
        server = self.start(*UNCAPPED)
        long_study = paper_simulate_request(runs=20_000, include_tracks=False)
        start = time.monotonic()
        status, _, body = http_exchange(server.http_url, "/v1/scenarios:simulate", long_study,
                                        headers={"grpc-timeout": "300m"})
        self.assertEqual(status, 504, body)
        self.assertEqual(json.loads(body)["code"], GRPC_CODE["DEADLINE_EXCEEDED"], body)
        self.assertLess(time.monotonic() - start, 30)  # minutes without the deadline
        wait_for_in_flight(server, http=0)  # and the work stopped with it
        for bad in ("soon", "5", "1.5S", "123456789S"):
            status, _, body = http_exchange(server.http_url, "/v1/alignment:fit", {},
                                            headers={"grpc-timeout": bad})
            self.assertEqual(status, 400, bad)
            self.assertIn("grpc-timeout", json.loads(body)["message"], bad)
        self.assertEqual(server.terminate(), 0, server.output())

    def test_a_fit_stops_when_its_deadline_passes_or_its_caller_goes(self):
        server = self.start(*UNCAPPED)
        # Nelder-Mead with a robust loss walks the 48,000 samples in every evaluation: seconds.
        case = load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"]
        fit_json = dict(case, tracks=case["tracks"] * 40,
                        options={"loss": "HUBER", "parameters": ["EPSILON", "TAU", "BETA_A",
                                                                 "RANGE_BIAS", "RANGE_GAIN"]})
        fit = json_format.ParseDict(fit_json, PB.alignment.FitRequest())

        def compute_s(transport):
            """Seconds of the compute stage so far, over the transport's finished calls."""
            samples = parse_metrics(curl(server.http_url + "/metrics").body)
            return metric_value(samples, "radalign_request_stage_seconds_sum",
                                transport=transport, stage="compute")

        def compute_of(transport, call):
            before = compute_s(transport)
            call()
            wait_for_in_flight(server, **{transport: 0})  # the work has stopped
            return compute_s(transport) - before

        full_s = compute_of("grpc", lambda: server.alignment.Fit(fit, timeout=CALL_TIMEOUT_S))
        self.assertGreater(full_s, 1.0, "the fit is too small to tell a stop from its end")

        def http_deadline():
            status, _, body = http_exchange(server.http_url, "/v1/alignment:fit", fit_json,
                                            headers={"grpc-timeout": "200m"})
            self.assertEqual(status, 504, body)

        def http_caller_gone():
            host, port = server.http_url.split("//")[1].split(":")
            body = json.dumps(fit_json).encode()
            with socket.create_connection((host, int(port))) as sock:
                sock.sendall(b"POST /v1/alignment:fit HTTP/1.1\r\nHost: t\r\nContent-Type: "
                             b"application/json\r\nContent-Length: %d\r\n\r\n" % len(body)
                             + body)
                wait_for_in_flight(server, http=1)
                time.sleep(0.2)

        def grpc_deadline():
            with self.assertRaises(grpc.RpcError) as raised:
                server.alignment.Fit(fit, timeout=0.2)
            self.assertEqual(raised.exception.code(), grpc.StatusCode.DEADLINE_EXCEEDED)

        def grpc_cancelled():
            call = server.alignment.Fit.future(fit, timeout=CALL_TIMEOUT_S)
            wait_for_in_flight(server, grpc=1)
            time.sleep(0.2)
            call.cancel()

        for what, transport, call in (("HTTP grpc-timeout", "http", http_deadline),
                                      ("HTTP client hung up", "http", http_caller_gone),
                                      ("gRPC deadline", "grpc", grpc_deadline),
                                      ("gRPC cancel", "grpc", grpc_cancelled)):
            with self.subTest(what):
                # Stopped within a block of samples, not after the fit's seconds.
                self.assertLess(compute_of(transport, call), full_s / 2)
        self.assertEqual(server.terminate(), 0, server.output())

    def test_memory_is_handed_back_after_a_large_request(self):
        server = self.start("--workers", "1")
        if "asan" in sanitizers(server.proc.pid):
            self.skipTest("ASan's allocator holds freed memory in quarantine; glibc's is measured")
        fit_json = load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))["request"]
        for _ in range(3):  # the caches of ordinary requests (threads, parser) are in place
            self.assertEqual(curl(server.http_url + "/v1/alignment:fit", "POST",
                                  json.dumps(fit_json)).status, 200)
        before = vm_rss_bytes(server.proc.pid)
        # 200,000 samples a run kept in full: hundreds of MB at the peak.
        large = {"randomTargets": 2, "rateHz": 1000}
        for transport in ("http", "grpc"):
            if transport == "http":
                status, _, body = http_exchange(server.http_url, "/v1/scenarios:simulate", large)
                self.assertEqual(status, 200, body[:300])
                del body
            else:
                request = json_format.ParseDict(large, PB.alignment.SimulateRequest())
                response = server.alignment.Simulate(request, timeout=CALL_TIMEOUT_S)
                self.assertEqual(len(response.fit_request.tracks), 2)
                del response
            wait_for_in_flight(server, grpc=0, http=0)
            after = vm_rss_bytes(server.proc.pid)
            self.assertLess(after, 1.1 * before,
                            f"{transport}: VmRSS {before / 1e6:.1f} MB before, "
                            f"{after / 1e6:.1f} MB after")
        self.assertEqual(server.terminate(), 0, server.output())


def setUpModule():  # noqa: N802 (unittest's name)
    global SERVER
    SERVER = Server()


def tearDownModule():  # noqa: N802
    if SERVER is None:
        return
    try:
        code = SERVER.terminate()
        if code != 0:
            raise AssertionError(f"the shared server exited {code} after SIGTERM:\n"
                                 f"{SERVER.output()}")
    finally:
        SERVER.close()


def main():
    global ARGS, PB
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", required=True)
    parser.add_argument("--cli", required=True)
    parser.add_argument("--vectors", required=True)
    parser.add_argument("--proto", required=True)
    ARGS, rest = parser.parse_known_args()
    for tool in ("protoc", "curl", "promtool", "prometheus"):
        if shutil.which(tool) is None:
            sys.exit(f"e2e_test: {tool} is not installed")
    with tempfile.TemporaryDirectory(prefix="radalign_e2e_stubs_") as stubs:
        PB = generate_stubs(stubs)
        unittest.main(argv=[sys.argv[0], "-v", *rest])


if __name__ == "__main__":
    main()
