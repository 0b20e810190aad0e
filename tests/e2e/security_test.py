#!/usr/bin/env python3
"""End-to-end tests of radalign-server's security (issue 11, "Security"; README "Security").

TLS on both API listeners, mutual TLS, bearer tokens, the separate metrics listener, the CLI over
TLS with a token, and what a client that gets it wrong sees. The certificates are made here, at
test time, with openssl: a CA, a server certificate for 127.0.0.1 and localhost (subjectAltName),
a client certificate, and a second CA that the server does not trust. Debian packages only
(python3-grpcio, openssl, curl); run with /usr/bin/python3.

usage: security_test.py --server BIN --cli BIN --vectors DIR --proto DIR [unittest options]
"""
import argparse
import json
import os
import re
import shutil
import signal
import socket
import ssl
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import grpc
from google.protobuf import json_format

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import e2e_test  # noqa: E402 (the stubs, curl and the vectors, shared with the main suite)

ARGS = None
PB = None
CERTS = None  # the directory of the certificates (make_certificates)
START_TIMEOUT_S = 30
CALL_TIMEOUT_S = 60
REFUSAL_TIMEOUT_S = 5  # a refused connection answers within this, or it hangs
TOKENS = ("first-token-Qx7", "second-token-Jp2")  # the server's tokens file
WRONG_TOKEN = "wrong-token-Zk9"
LISTEN = re.compile(r"^(grpc|http|metrics) listening on (\S+):(\d+)\s*$")


def openssl(*args):
    subprocess.run(["openssl", *args], check=True, capture_output=True, timeout=60)


def make_key_and_csr(name, subject):
    key, csr = os.path.join(CERTS, f"{name}.key"), os.path.join(CERTS, f"{name}.csr")
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", key, "-out", csr, "-subj", subject)
    return csr


def make_ca(name):
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
            "-keyout", os.path.join(CERTS, f"{name}.key"), "-out", os.path.join(CERTS, f"{name}.pem"),
            "-days", "2", "-subj", f"/CN=radalign test {name}")


def sign(name, ca, extensions, serial):
    ext = os.path.join(CERTS, f"{name}.ext")
    with open(ext, "w", encoding="utf-8") as f:
        f.write(extensions)
    openssl("x509", "-req", "-in", os.path.join(CERTS, f"{name}.csr"),
            "-CA", os.path.join(CERTS, f"{ca}.pem"), "-CAkey", os.path.join(CERTS, f"{ca}.key"),
            "-set_serial", str(serial), "-out", os.path.join(CERTS, f"{name}.pem"), "-days", "2",
            "-extfile", ext)


SERVER_EXT = "subjectAltName=IP:127.0.0.1,DNS:localhost\nextendedKeyUsage=serverAuth\n"
CLIENT_EXT = "extendedKeyUsage=clientAuth\n"


def make_certificates():
    make_ca("ca")
    make_ca("rogue-ca")  # a CA that the server does not trust
    make_key_and_csr("server", "/CN=localhost")
    sign("server", "ca", SERVER_EXT, 1001)
    make_key_and_csr("client", "/CN=radalign test client")
    sign("client", "ca", CLIENT_EXT, 1002)
    make_key_and_csr("rogue-client", "/CN=radalign rogue client")
    sign("rogue-client", "rogue-ca", CLIENT_EXT, 1003)
    with open(os.path.join(CERTS, "tokens"), "w", encoding="utf-8") as f:
        f.write(f"# the operators' tokens\n\n{TOKENS[0]}\n  {TOKENS[1]}  \n")


def cert(name):
    return os.path.join(CERTS, name)


def read(path):
    with open(path, "rb") as f:
        return f.read()


class Server:
    """radalign-server on free loopback ports with the given security flags."""

    def __init__(self, *args, metrics=False):
        self.log_dir = tempfile.TemporaryDirectory(prefix="radalign_security_server_")
        self.stderr_path = os.path.join(self.log_dir.name, "stderr")
        self.ports, self.lines = {}, []
        want = 3 if metrics else 2
        ready = threading.Event()
        listen = ["--grpc-listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0"]
        if metrics:
            listen += ["--metrics-listen", "127.0.0.1:0"]
        with open(self.stderr_path, "wb") as stderr:
            self.proc = subprocess.Popen([ARGS.server, *listen, *args], stdin=subprocess.DEVNULL,
                                         stdout=subprocess.PIPE, stderr=stderr, text=True,
                                         bufsize=1)

        def drain():
            for line in self.proc.stdout:
                self.lines.append(line)
                match = LISTEN.match(line)
                if match:
                    self.ports[match.group(1)] = f"{match.group(2)}:{match.group(3)}"
                    if len(self.ports) == want:
                        ready.set()
            ready.set()

        self.reader = threading.Thread(target=drain, daemon=True)
        self.reader.start()
        if not ready.wait(START_TIMEOUT_S) or len(self.ports) < want:
            output = self.output()
            self.close()
            raise AssertionError(f"the server did not print its listening lines:\n{output}")
        self.grpc_address = self.ports["grpc"]
        self.http_address = self.ports["http"]
        self.metrics_address = self.ports.get("metrics")

    def stderr(self):
        with open(self.stderr_path, encoding="utf-8", errors="replace") as f:
            return f.read()

    def output(self):
        return "stdout:\n" + "".join(self.lines) + "\nstderr:\n" + self.stderr()[-4000:]

    def terminate(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return None

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.reader.join(5)
        self.proc.stdout.close()
        self.log_dir.cleanup()

    def stop_expecting_exit_0(self):
        """SIGTERM; an exit other than 0 fails, with the server's output."""
        try:
            code = self.terminate()
            if code != 0:
                raise AssertionError(f"exit {code} after SIGTERM:\n{self.output()}")
        finally:
            self.close()


def tls_channel(address, client=None, root="ca.pem"):
    """A gRPC channel over TLS, trusting `root`, with the client certificate `client` if given."""
    key = read(cert(f"{client}.key")) if client else None
    chain = read(cert(f"{client}.pem")) if client else None
    credentials = grpc.ssl_channel_credentials(root_certificates=read(cert(root)),
                                               private_key=key, certificate_chain=chain)
    return grpc.secure_channel(address, credentials)


def fit_request_json():
    vector = e2e_test.load_vector(os.path.join(ARGS.vectors, "fit_noisy_raw.json"))
    return vector["request"]


def write_request_file(directory, request_json):
    """The request as the CLI reads it: DIRECTORY/request.json."""
    path = os.path.join(directory, "request.json")
    with open(path, "w", encoding="utf-8") as f:
        json.dump(request_json, f)
    return path


def curl(url, *args, body=None, headers=(), timeout_s=CALL_TIMEOUT_S):
    """curl over TLS (trusting the test CA) by default: (exit status, status code, headers, body)."""
    with tempfile.TemporaryDirectory(prefix="radalign_security_curl_") as tmp:
        out, head = os.path.join(tmp, "body"), os.path.join(tmp, "headers")
        cmd = ["curl", "-sS", "--max-time", str(timeout_s), "-o", out, "-D", head,
               "-w", "%{http_code}", *args]
        if body is not None:
            data = os.path.join(tmp, "request")
            with open(data, "w", encoding="utf-8") as f:
                f.write(body)
            cmd += ["-X", "POST", "--data-binary", f"@{data}", "-H", "content-type: application/json",
                    "-H", "Expect:"]
        for header in headers:
            cmd += ["-H", header]
        result = subprocess.run([*cmd, url], capture_output=True, text=True,
                                timeout=timeout_s + 10, check=False)
        text = read(out).decode() if os.path.exists(out) else ""
        header_text = read(head).decode() if os.path.exists(head) else ""
        return result.returncode, result.stdout.strip(), header_text, text


def run_cli(*args, env=None, timeout_s=CALL_TIMEOUT_S):
    return subprocess.run([ARGS.cli, *args], capture_output=True, text=True, timeout=timeout_s,
                          env=dict(os.environ, **(env or {})), check=False)


class TlsAndTokensTest(unittest.TestCase):
    """One server: TLS on both API listeners, bearer tokens, /metrics on its own listener."""

    @classmethod
    def setUpClass(cls):
        cls.server = Server("--tls-cert", cert("server.pem"), "--tls-key", cert("server.key"),
                            "--auth-tokens-file", cert("tokens"), metrics=True)
        cls.channel = tls_channel(cls.server.grpc_address)
        cls.stub = PB.alignment_grpc.AlignmentServiceStub(cls.channel)
        cls.request_json = fit_request_json()
        cls.request = json_format.ParseDict(cls.request_json, PB.alignment.FitRequest())
        cls.https = f"https://{cls.server.http_address}"

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        cls.server.stop_expecting_exit_0()

    def grpc_fit(self, token):
        metadata = [] if token is None else [("authorization", f"Bearer {token}")]
        return self.stub.Fit(self.request, metadata=metadata, timeout=CALL_TIMEOUT_S)

    def https_fit(self, *headers):
        return curl(self.https + "/v1/alignment:fit", "--cacert", cert("ca.pem"),
                    body=json.dumps(self.request_json), headers=headers)

    def test_grpc_with_a_token_fits(self):
        for token in TOKENS:
            response = self.grpc_fit(token)
            self.assertNotEqual(response.bias.epsilon_rad, 0.0)

    def test_grpc_without_or_with_a_wrong_token_is_unauthenticated(self):
        for token, fragment in ((None, "send 'authorization: Bearer <token>'"),
                                (WRONG_TOKEN, "the token is not accepted")):
            with self.subTest(token=token):
                with self.assertRaises(grpc.RpcError) as raised:
                    self.grpc_fit(token)
                error = raised.exception
                self.assertEqual(error.code(), grpc.StatusCode.UNAUTHENTICATED, error.details())
                self.assertIn(fragment, error.details())
                self.assertIn(("www-authenticate", "Bearer"), tuple(error.trailing_metadata()))

    def test_grpc_health_stays_open(self):
        health = PB.health_grpc.HealthStub(self.channel)
        response = health.Check(PB.health.HealthCheckRequest(), timeout=CALL_TIMEOUT_S)
        self.assertEqual(response.status, PB.health.HealthCheckResponse.SERVING)

    def test_https_with_a_token_fits_as_grpc_does(self):
        code, status, _, body = self.https_fit(f"authorization: Bearer {TOKENS[1]}")
        self.assertEqual((code, status), (0, "200"), body)
        bias = json.loads(body)["bias"]
        self.assertEqual(bias["epsilonRad"], self.grpc_fit(TOKENS[0]).bias.epsilon_rad)

    def test_https_without_or_with_a_wrong_token_is_401(self):
        for headers, fragment in (((), "send 'authorization: Bearer <token>'"),
                                  ((f"authorization: Bearer {WRONG_TOKEN}",),
                                   "the token is not accepted"),
                                  ((f"authorization: Basic {TOKENS[0]}",), "send")):
            with self.subTest(headers=headers):
                code, status, head, body = self.https_fit(*headers)
                self.assertEqual((code, status), (0, "401"), body)
                self.assertRegex(head, r"(?im)^www-authenticate: Bearer\r?$")
                error = json.loads(body)
                self.assertEqual(error["code"], 16)  # UNAUTHENTICATED
                self.assertIn(fragment, error["message"])
        _, _, _, metrics = curl(f"http://{self.server.metrics_address}/metrics")
        refused = re.search(r'^http_requests_total\{code="401",method="POST",'
                            r'route="/v1/alignment:fit"\} (\S+)$', metrics, re.M)
        self.assertTrue(refused, "no 401 series for Fit")
        self.assertGreaterEqual(float(refused.group(1)), 3)

    def test_probes_stay_open_and_metrics_move_to_their_listener(self):
        for path in ("/healthz", "/readyz"):
            code, status, _, body = curl(self.https + path, "--cacert", cert("ca.pem"))
            self.assertEqual((code, status), (0, "200"), body)
            code, status, _, body = curl(f"http://{self.server.metrics_address}{path}")
            self.assertEqual((code, status), (0, "200"), body)
        code, status, _, body = curl(self.https + "/metrics", "--cacert", cert("ca.pem"))
        self.assertEqual((code, status), (0, "404"), body)
        code, status, head, body = curl(f"http://{self.server.metrics_address}/metrics")
        self.assertEqual((code, status), (0, "200"), body)
        self.assertIn("text/plain; version=0.0.4", head)
        self.assertIn("grpc_server_handled_total", body)
        code, status, _, body = curl(f"http://{self.server.metrics_address}/v1/alignment:fit",
                                     body=json.dumps(self.request_json),
                                     headers=(f"authorization: Bearer {TOKENS[0]}",))
        self.assertEqual((code, status), (0, "404"), body)
        self.assertEqual(self.server.lines[2].split()[0], "metrics", self.server.lines)

    def test_plaintext_on_a_tls_port_is_refused_at_once(self):
        start = time.monotonic()
        code, status, _, _ = curl(f"http://{self.server.http_address}/healthz",
                                  timeout_s=REFUSAL_TIMEOUT_S)
        self.assertIn(code, (52, 56), "curl: an empty reply or a reset, not a timeout (28)")
        self.assertEqual(status, "000")
        self.assertLess(time.monotonic() - start, REFUSAL_TIMEOUT_S)

        start = time.monotonic()
        with grpc.insecure_channel(self.server.grpc_address) as channel:
            stub = PB.alignment_grpc.AlignmentServiceStub(channel)
            with self.assertRaises(grpc.RpcError) as raised:
                stub.Fit(self.request, timeout=REFUSAL_TIMEOUT_S,
                         metadata=[("authorization", f"Bearer {TOKENS[0]}")])
        self.assertEqual(raised.exception.code(), grpc.StatusCode.UNAVAILABLE,
                         raised.exception.details())
        self.assertLess(time.monotonic() - start, REFUSAL_TIMEOUT_S)

    def test_the_cli_speaks_tls_with_a_token(self):
        with tempfile.TemporaryDirectory(prefix="radalign_security_cli_") as tmp:
            request = write_request_file(tmp, self.request_json)
            token_file = os.path.join(tmp, "token")
            with open(token_file, "w", encoding="utf-8") as f:
                f.write(f"# mine\n{TOKENS[1]}\n")
            outputs = []
            for transport in (["--grpc", self.server.grpc_address],
                              ["--http", self.https],
                              ["--http", f"https://localhost:{self.server.http_address.split(':')[1]}"]):
                for auth, env in ((["--token-file", token_file], {}),
                                  ([], {"RADALIGN_TOKEN": TOKENS[0]})):
                    with self.subTest(transport=transport, auth=auth, env=env):
                        result = run_cli("fit", *transport, "--tls-ca", cert("ca.pem"), *auth,
                                         request, env=env)
                        self.assertEqual(result.returncode, 0, result.stderr)
                        outputs.append(json.loads(result.stdout)["bias"])
                with self.subTest(transport=transport, token="wrong"):
                    result = run_cli("fit", *transport, "--tls-ca", cert("ca.pem"), request,
                                     env={"RADALIGN_TOKEN": WRONG_TOKEN})
                    self.assertEqual(result.returncode, 1, result.stderr)
                    self.assertIn("UNAUTHENTICATED", result.stderr)
                    self.assertNotIn(WRONG_TOKEN, result.stderr)
                with self.subTest(transport=transport, probe="health"):
                    result = run_cli("health", *transport, "--tls-ca", cert("ca.pem"))
                    self.assertEqual(result.returncode, 0, result.stderr)
            self.assertTrue(all(bias == outputs[0] for bias in outputs), outputs)
            # A server whose certificate the CLI cannot verify is a failure, not a fallback.
            result = run_cli("fit", "--http", self.https, request,
                             env={"RADALIGN_TOKEN": TOKENS[0], "SSL_CERT_FILE": cert("rogue-ca.pem"),
                                  "SSL_CERT_DIR": tmp})
            self.assertEqual(result.returncode, 1, result.stdout)
            self.assertIn("certificate verify failed", result.stderr)

    def test_the_log_holds_neither_tokens_nor_bodies(self):
        marker = 48213.90625  # a value of the body that appears nowhere else
        request_json = json.loads(json.dumps(self.request_json))
        request_json["tracks"][0]["refNorthM"][0] = marker
        body = json.dumps(request_json)
        for token in (*TOKENS, WRONG_TOKEN, None):
            headers = () if token is None else (f"authorization: Bearer {token}",)
            curl(self.https + "/v1/alignment:fit", "--cacert", cert("ca.pem"), body=body,
                 headers=headers)
            request = json_format.ParseDict(request_json, PB.alignment.FitRequest())
            metadata = [] if token is None else [("authorization", f"Bearer {token}")]
            try:
                self.stub.Fit(request, metadata=metadata, timeout=CALL_TIMEOUT_S)
            except grpc.RpcError:
                pass
        deadline = time.monotonic() + 10
        while self.server.stderr().count("UNAUTHENTICATED") < 4 and time.monotonic() < deadline:
            time.sleep(0.05)
        log = self.server.stderr()
        self.assertGreaterEqual(log.count("code=UNAUTHENTICATED"), 4, log[-2000:])
        for secret in (*TOKENS, WRONG_TOKEN, str(marker), "refNorthM", "ref_north_m"):
            self.assertNotIn(secret, log)


class MutualTlsTest(unittest.TestCase):
    """A server that requires a client certificate signed by the test CA."""

    @classmethod
    def setUpClass(cls):
        cls.server = Server("--tls-cert", cert("server.pem"), "--tls-key", cert("server.key"),
                            "--tls-client-ca", cert("ca.pem"))
        cls.request_json = fit_request_json()
        cls.request = json_format.ParseDict(cls.request_json, PB.alignment.FitRequest())
        cls.https = f"https://{cls.server.http_address}"

    @classmethod
    def tearDownClass(cls):
        cls.server.stop_expecting_exit_0()

    def test_grpc_needs_a_trusted_client_certificate(self):
        with tls_channel(self.server.grpc_address, client="client") as channel:
            stub = PB.alignment_grpc.AlignmentServiceStub(channel)
            self.assertNotEqual(stub.Fit(self.request, timeout=CALL_TIMEOUT_S).bias.tau_rad, 0.0)
        for client in (None, "rogue-client"):
            with self.subTest(client=client), tls_channel(self.server.grpc_address,
                                                          client=client) as channel:
                stub = PB.alignment_grpc.AlignmentServiceStub(channel)
                with self.assertRaises(grpc.RpcError) as raised:
                    stub.Fit(self.request, timeout=REFUSAL_TIMEOUT_S)
                self.assertEqual(raised.exception.code(), grpc.StatusCode.UNAVAILABLE)

    def test_https_needs_a_trusted_client_certificate(self):
        body = json.dumps(self.request_json)
        code, status, _, reply = curl(self.https + "/v1/alignment:fit", "--cacert", cert("ca.pem"),
                                      "--cert", cert("client.pem"), "--key", cert("client.key"),
                                      body=body)
        self.assertEqual((code, status), (0, "200"), reply)
        for client in ([], ["--cert", cert("rogue-client.pem"), "--key", cert("rogue-client.key")]):
            with self.subTest(client=client):
                start = time.monotonic()
                code, status, _, _ = curl(self.https + "/healthz", "--cacert", cert("ca.pem"),
                                          *client, timeout_s=REFUSAL_TIMEOUT_S)
                self.assertNotIn(code, (0, 28), "refused in the handshake, not answered or hung")
                self.assertEqual(status, "000")
                self.assertLess(time.monotonic() - start, REFUSAL_TIMEOUT_S)

    def test_the_cli_presents_its_certificate(self):
        with tempfile.TemporaryDirectory(prefix="radalign_security_cli_") as tmp:
            request = write_request_file(tmp, self.request_json)
            mine = ["--tls-ca", cert("ca.pem"), "--tls-cert", cert("client.pem"),
                    "--tls-key", cert("client.key")]
            for transport in (["--grpc", self.server.grpc_address], ["--http", self.https]):
                with self.subTest(transport=transport):
                    result = run_cli("fit", *transport, *mine, request)
                    self.assertEqual(result.returncode, 0, result.stderr)
                    result = run_cli("fit", *transport, "--tls-ca", cert("ca.pem"),
                                     "--deadline-s", str(REFUSAL_TIMEOUT_S), request)
                    self.assertEqual(result.returncode, 1, result.stderr)


class StartAndReloadTest(unittest.TestCase):
    def test_unusable_security_files_exit_2_naming_the_flag(self):
        with tempfile.TemporaryDirectory(prefix="radalign_security_files_") as tmp:
            empty = os.path.join(tmp, "empty")
            with open(empty, "w", encoding="utf-8") as f:
                f.write("# no token here\n\n")
            tls = ["--tls-cert", cert("server.pem"), "--tls-key", cert("server.key")]
            cases = (
                (["--auth-tokens-file", empty], "--auth-tokens-file: ", "holds no token"),
                (["--auth-tokens-file", os.path.join(tmp, "missing")], "--auth-tokens-file: ",
                 "cannot read"),
                (["--tls-cert", os.path.join(tmp, "missing"), "--tls-key", cert("server.key")],
                 "--tls-cert: ", "cannot read"),
                (["--tls-cert", cert("server.pem"), "--tls-key", cert("client.key")],
                 "--tls-key: ", ""),
                ([*tls, "--tls-client-ca", empty], "--tls-client-ca: ", "no PEM"),
                (["--tls-key", cert("server.key")], "--tls-cert and --tls-key", ""),
            )
            for args, prefix, fragment in cases:
                with self.subTest(args=args):
                    result = subprocess.run(
                        [ARGS.server, "--grpc-listen", "127.0.0.1:0", "--http-listen",
                         "127.0.0.1:0", *args], capture_output=True, text=True, timeout=30,
                        check=False)
                    self.assertEqual(result.returncode, 2, result.stderr)
                    self.assertIn(prefix, result.stderr)
                    self.assertIn(fragment, result.stderr)
                    self.assertEqual(result.stdout, "")

    def served_certificate(self, address):
        host, port = address.rsplit(":", 1)
        context = ssl.create_default_context(cafile=cert("ca.pem"))
        with socket.create_connection((host, int(port)), timeout=10) as raw:
            with context.wrap_socket(raw, server_hostname="localhost") as tls:
                return tls.getpeercert(binary_form=True)

    def test_sighup_reloads_the_https_certificate(self):
        with tempfile.TemporaryDirectory(prefix="radalign_security_reload_") as tmp:
            cert_path, key_path = os.path.join(tmp, "server.pem"), os.path.join(tmp, "server.key")
            shutil.copy(cert("server.pem"), cert_path)
            shutil.copy(cert("server.key"), key_path)
            server = Server("--tls-cert", cert_path, "--tls-key", key_path)
            try:
                before = self.served_certificate(server.http_address)
                self.assertEqual(before, ssl.PEM_cert_to_DER_cert(read(cert_path).decode()))
                # A new certificate for the same key, with another serial number.
                sign("server", "ca", SERVER_EXT, 2001)
                shutil.copy(cert("server.pem"), cert_path)
                server.proc.send_signal(signal.SIGHUP)
                deadline = time.monotonic() + 10
                while "SIGHUP" not in server.stderr() and time.monotonic() < deadline:
                    time.sleep(0.05)
                self.assertIn("SIGHUP: TLS files reloaded", server.stderr())
                after = self.served_certificate(server.http_address)
                self.assertNotEqual(after, before)
                self.assertEqual(after, ssl.PEM_cert_to_DER_cert(read(cert_path).decode()))

                # Unusable files keep the old ones in service.
                with open(cert_path, "w", encoding="utf-8") as f:
                    f.write("not a certificate\n")
                server.proc.send_signal(signal.SIGHUP)
                deadline = time.monotonic() + 10
                while "TLS files kept" not in server.stderr() and time.monotonic() < deadline:
                    time.sleep(0.05)
                self.assertIn("SIGHUP: TLS files kept: --tls-cert", server.stderr())
                self.assertEqual(self.served_certificate(server.http_address), after)
                self.assertEqual(server.terminate(), 0, server.output())
            finally:
                server.close()


def main():
    global ARGS, PB, CERTS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", required=True)
    parser.add_argument("--cli", required=True)
    parser.add_argument("--vectors", required=True)
    parser.add_argument("--proto", required=True)
    ARGS, rest = parser.parse_known_args()
    for tool in ("protoc", "curl", "openssl"):
        if shutil.which(tool) is None:
            sys.exit(f"security_test: {tool} is not installed")
    e2e_test.ARGS = ARGS
    with tempfile.TemporaryDirectory(prefix="radalign_security_") as tmp:
        CERTS = os.path.join(tmp, "certs")
        os.mkdir(CERTS)
        make_certificates()
        os.mkdir(os.path.join(tmp, "stubs"))
        PB = e2e_test.generate_stubs(os.path.join(tmp, "stubs"))
        unittest.main(argv=[sys.argv[0], "-v", *rest])


if __name__ == "__main__":
    main()
