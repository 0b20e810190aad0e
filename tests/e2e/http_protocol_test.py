#!/usr/bin/env python3
"""The HTTP server against broken and hostile framing (issue 11, "Protocol details"), over raw
sockets: each row is the bytes sent and the status expected (None: a clean close), which must come
within a second, after which the server answers the next request. Also: what the request log makes
of a long URL with bytes that are not UTF-8.

usage: http_protocol_test.py --server BIN [unittest options]
"""
import argparse
import os
import socket
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from raw_server import RawServer, healthz, read_head, send_quietly  # noqa: E402

ARGS = None
SERVER = None
ANSWER_WITHIN_S = 1.0
READ_TIMEOUT_S = 0.3  # the server's, so that the slow body's 408 comes within the second

FIT = b"POST /v1/alignment:fit HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
TLS_CLIENT_HELLO = bytes.fromhex(
    "16030100a5010000a10303" + "00" * 32 + "000004c02f00ff01000074000b000403000102000a000a0008"
    "001d001700190018002300000016000000170000000d0020001e060106020603050105020503040104020403"
    "030103020303020102020203")

# (what, bytes, status or None for a clean close)
ROWS = [
    ("a chunk size that is not hex", FIT + b"Transfer-Encoding: chunked\r\n\r\nzz\r\n{}\r\n", 400),
    ("a chunk size past 64 bits", FIT + b"Transfer-Encoding: chunked\r\n\r\n" + b"f" * 40 + b"\r\n",
     400),
    ("a chunk without its CRLF", FIT + b"Transfer-Encoding: chunked\r\n\r\n2\r\n{}XX\r\n0\r\n\r\n",
     400),
    ("a chunk size over the body limit", FIT + b"Transfer-Encoding: chunked\r\n\r\n7fffffff\r\n",
     413),
    ("an unknown coding before chunked", FIT + b"Transfer-Encoding: gzip, chunked\r\n\r\n0\r\n\r\n",
     501),
    ("a coding other than chunked last", FIT + b"Transfer-Encoding: chunked, gzip\r\n\r\n", 400),
    ("a coding alone, without chunked", FIT + b"Transfer-Encoding: gzip\r\n\r\n{}", 400),
    ("Content-Length with Transfer-Encoding (smuggling)",
     FIT + b"Content-Length: 4\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n", 400),
    ("two different Content-Lengths",
     FIT + b"Content-Length: 2\r\nContent-Length: 3\r\n\r\n{}", 400),
    ("a negative Content-Length", FIT + b"Content-Length: -1\r\n\r\n", 400),
    ("HTTP/1.1 without Host", b"GET /healthz HTTP/1.1\r\n\r\n", 400),
    ("two Host fields", b"GET /healthz HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n", 400),
    ("a 1 MB URL", b"GET /" + b"a" * (1 << 20) + b" HTTP/1.1\r\nHost: t\r\n\r\n", 414),
    ("64 KB of one header field", b"GET /healthz HTTP/1.1\r\nHost: t\r\nX-A: " + b"a" * 65536
     + b"\r\n\r\n", 431),
    ("5,000 header fields", b"GET /healthz HTTP/1.1\r\nHost: t\r\n"
     + b"".join(b"X-%d: 1\r\n" % i for i in range(5000)) + b"\r\n", 431),
    ("a TLS ClientHello on the plain port", TLS_CLIENT_HELLO, 400),
    ("HTTP/0.9", b"GET /healthz\r\n", 400),
    ("CONNECT", b"CONNECT example.com:443 HTTP/1.1\r\nHost: example.com:443\r\n\r\n", 404),
    ("a body slower than the read timeout", FIT + b"Content-Length: 100\r\n\r\n{", 408),
    ("only garbage", b"\x00\xff\xfe\r\n\r\n", 400),
    ("HTTP/1.0 without Host is fine", b"GET /healthz HTTP/1.0\r\n\r\n", 200),
]


class HttpProtocolTest(unittest.TestCase):
    def test_each_row_is_answered_within_a_second_and_the_next_request_served(self):
        for what, data, expected in ROWS:
            with self.subTest(what):
                with SERVER.connect() as sock:
                    start = time.monotonic()
                    send_quietly(sock, data)
                    status, head = read_head(sock, ANSWER_WITHIN_S + READ_TIMEOUT_S)
                    self.assertEqual(status, expected, head[:300])
                    self.assertLess(time.monotonic() - start, ANSWER_WITHIN_S + READ_TIMEOUT_S)
                self.assertEqual(healthz(SERVER, ANSWER_WITHIN_S), 200, "the next request")

    def test_a_refused_framing_closes_the_connection(self):
        # The body's end is unknown: whatever follows must not be read as a request (smuggling).
        with SERVER.connect() as sock:
            sock.sendall(FIT + b"Content-Length: 4\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n"
                         b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n")
            status, head = read_head(sock, ANSWER_WITHIN_S)
            self.assertEqual(status, 400)
            self.assertIn(b"Connection: close", head)
            sock.settimeout(ANSWER_WITHIN_S + 2)  # the server lingers for 2 s reading
            rest = b""
            try:
                while chunk := sock.recv(65536):
                    rest += chunk
            except ConnectionResetError:
                pass
            self.assertNotIn(b"HTTP/1.1 200", rest)

    def test_the_log_escapes_and_cuts_client_strings(self):
        # The 415's message quotes the content type: 9 KB, under the header limit, not UTF-8.
        content_type = b"text/" + b"\xff\xfe\xc3" * 3000
        with SERVER.connect() as sock:
            sock.sendall(b"POST /v1/alignment:fit HTTP/1.1\r\nHost: t\r\nContent-Type: "
                         + content_type + b"\r\nContent-Length: 2\r\n\r\n{}")
            self.assertEqual(read_head(sock, ANSWER_WITHIN_S)[0], 415)
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline:
            lines = [line for line in SERVER.stderr_bytes().split(b"\n") if b"status=415" in line]
            if lines:
                break
            time.sleep(0.05)
        self.assertTrue(lines, SERVER.stderr())
        line = lines[-1]
        self.assertNotIn(b"\xff", line)
        self.assertNotIn(b"\xfe", line)
        self.assertIn(b"\\xff\\xfe\\xc3", line)
        self.assertIn(b"bytes)", line)  # cut, with its length
        self.assertLess(len(line), 1500)
        line.decode("utf-8")  # raises if not UTF-8


def main():
    global ARGS, SERVER
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", required=True)
    ARGS, rest = parser.parse_known_args()
    SERVER = RawServer(ARGS.server, "--read-timeout-s", str(READ_TIMEOUT_S),
                       "--max-message-bytes", str(1 << 20))
    try:
        program = unittest.main(argv=[sys.argv[0], *rest], exit=False)
    finally:
        SERVER.stop()
    sys.exit(0 if program.result.wasSuccessful() else 1)


if __name__ == "__main__":
    main()
