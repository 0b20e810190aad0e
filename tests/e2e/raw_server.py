"""radalign-server started for the raw-socket tests (http_protocol_test, connections_test,
bad_input_test): free loopback ports, an optional descriptor limit, its stderr kept, its CPU time
and memory readable; reading an answer off a raw socket within a deadline."""
import os
import re
import resource
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest

START_TIMEOUT_S = 30
EXIT_TIMEOUT_S = 30
LISTEN = re.compile(r"^(grpc|http) listening on (\S+):(\d+)\s*$")
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


class RawServer:
    def __init__(self, binary, *args, nofile=None):
        """`nofile`: (soft, hard) RLIMIT_NOFILE of the server, as `prlimit --nofile` would set."""
        self.log_dir = tempfile.TemporaryDirectory(prefix="radalign_raw_server_")
        self.stderr_path = os.path.join(self.log_dir.name, "stderr")

        def limit():
            if nofile is not None:
                resource.setrlimit(resource.RLIMIT_NOFILE, nofile)

        with open(self.stderr_path, "wb") as stderr:
            self.proc = subprocess.Popen(
                [binary, "--grpc-listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0", *args],
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=stderr, text=True,
                preexec_fn=limit)
        ports = {}
        ready = threading.Event()

        def drain():
            for line in self.proc.stdout:
                match = LISTEN.match(line)
                if match:
                    ports[match.group(1)] = int(match.group(3))
                    if len(ports) == 2:
                        ready.set()
            ready.set()

        threading.Thread(target=drain, daemon=True).start()
        if not ready.wait(START_TIMEOUT_S) or len(ports) < 2:
            self.stop()
            raise AssertionError(f"server did not start; stderr:\n{self.stderr()}")
        self.http_port = ports["http"]
        self.grpc_port = ports["grpc"]

    def stderr(self):
        with open(self.stderr_path, "rb") as f:
            return f.read().decode("utf-8", "backslashreplace")

    def stderr_bytes(self):
        with open(self.stderr_path, "rb") as f:
            return f.read()

    def cpu_seconds(self):
        with open(f"/proc/{self.proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime + stime

    def rss_bytes(self):
        with open(f"/proc/{self.proc.pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
        raise AssertionError("no VmRSS")

    def connect(self, timeout=1.0):
        return socket.create_connection(("127.0.0.1", self.http_port), timeout=timeout)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(EXIT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc.stdout.close()
        self.log_dir.cleanup()


def receive_by(sock, end, deadline_s, got):
    """One recv that returns by the monotonic time `end`: b"" for a close or a reset; past the
    deadline an AssertionError that shows what came (`got`)."""
    left = end - time.monotonic()
    try:
        if left <= 0:
            raise socket.timeout
        sock.settimeout(left)
        return sock.recv(65536)
    except ConnectionResetError:
        return b""
    except socket.timeout:
        raise AssertionError(f"no answer within {deadline_s} s; got {got[:200]!r}") from None


def read_head(sock, deadline_s=1.0):
    """The response's head (to its blank line) within the deadline: (status or None for a close,
    head bytes). A reset or a close before any byte is a close."""
    end = time.monotonic() + deadline_s
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = receive_by(sock, end, deadline_s, data)
        if not chunk:
            if data:
                raise AssertionError(f"closed within the head: {data[:200]!r}")
            return None, b""
        data += chunk
    status = int(data.split(b" ", 2)[1])
    return status, data


def read_response(sock, deadline_s=1.0):
    """The whole response within the deadline: (status or None for a close, head, body). The
    body is the Content-Length's bytes after the head (every answer of the server has one)."""
    end = time.monotonic() + deadline_s
    status, data = read_head(sock, deadline_s)
    if status is None:
        return None, b"", b""
    head, _, body = data.partition(b"\r\n\r\n")
    length = re.search(rb"(?im)^content-length: *(\d+)\r?$", head)
    if not length:
        raise AssertionError(f"no Content-Length in {head[:300]!r}")
    while len(body) < int(length[1]):
        chunk = receive_by(sock, end, deadline_s, data + body)
        if not chunk:
            raise AssertionError(f"closed within the body: {body[:200]!r}")
        body += chunk
    return status, head, body[:int(length[1])]


def send_quietly(sock, data):
    """Sends what the server takes; it may close before the end (a 414 for a 1 MB URL)."""
    try:
        sock.sendall(data)
    except (BrokenPipeError, ConnectionResetError):
        pass


def healthz(server, deadline_s=1.0):
    """The status of GET /healthz on a new connection, answered within the deadline."""
    with server.connect(deadline_s) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
        return read_head(sock, deadline_s)[0]


def run_tests(server, argv):
    """unittest.main over `argv` (the command line left to it), then the server stopped; exits 0
    if every test passed."""
    try:
        program = unittest.main(argv=argv, exit=False)
    finally:
        server.stop()
    sys.exit(0 if program.result.wasSuccessful() else 1)
