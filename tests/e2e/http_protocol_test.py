#!/usr/bin/env python3
"""The HTTP server against broken and hostile framing (issue 11, "Protocol details"), over raw
sockets: each row of ROWS is a row of docs/bad-input.md ("HTTP framing", by its ID; bad_input_test
checks that the two hold the same rows): the bytes sent, the status expected (None: a clean close)
and a part of the error's message, which must come within a second, after which the server answers
a valid Fit. Also: what the request log makes of a long URL with bytes that are not UTF-8.

usage: http_protocol_test.py --server BIN --vectors DIR [unittest options]
"""
import argparse
import collections
import json
import os
import socket
import sys
import time
import unittest

import grpc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from raw_server import (RawServer, read_head, read_response, run_tests,  # noqa: E402
                        send_quietly)

ARGS = None
SERVER = None
ANSWER_WITHIN_S = 1.0
READ_TIMEOUT_S = 0.3  # the server's, so that the slow body's 408 comes within the second
MAX_MESSAGE_BYTES = 1 << 20

POST = b"POST /v1/alignment:fit HTTP/1.1\r\nHost: t\r\n"
FIT = POST + b"Content-Type: application/json\r\n"
TLS_CLIENT_HELLO = bytes.fromhex(
    "16030100a5010000a10303" + "00" * 32 + "000004c02f00ff01000074000b000403000102000a000a0008"
    "001d001700190018002300000016000000170000000d0020001e060106020603050105020503040104020403"
    "030103020303020102020203")

# status None: a clean close; code and message: the JSON error's, by gRPC code name; eof: the
# client shuts down its side after the bytes.
Row = collections.namedtuple("Row", "id data status code message eof", defaults=(False,))
MALFORMED = "malformed HTTP request: "
BAD, OVER = "INVALID_ARGUMENT", "RESOURCE_EXHAUSTED"
OVER_THE_BODY_LIMIT = f"request body: over the limit of {MAX_MESSAGE_BYTES} bytes"
CHUNKED = FIT + b"Transfer-Encoding: chunked\r\n\r\n"
GET = b"GET /healthz HTTP/1.1\r\n"
ROWS = [
    Row("http.content_type_wrong",
        POST + b"Content-Type: text/plain\r\nContent-Length: 2\r\n\r\n{}", 415, BAD,
        "content-type: 'text/plain' is not application/json"),
    Row("http.content_type_missing", POST + b"Content-Length: 2\r\n\r\n{}", 415, BAD,
        "content-type: missing; send application/json"),
    Row("http.content_length_past_the_body", FIT + b"Content-Length: 100\r\n\r\n{", 408,
        "DEADLINE_EXCEEDED", "request body: not received within the read timeout"),
    Row("http.content_length_past_the_body_then_eof", FIT + b"Content-Length: 100\r\n\r\n{", None,
        None, None, eof=True),
    Row("http.content_length_negative", FIT + b"Content-Length: -1\r\n\r\n", 400, BAD,
        MALFORMED + "bad Content-Length"),
    Row("http.content_length_not_a_number", FIT + b"Content-Length: 2x\r\n\r\n{}", 400, BAD,
        MALFORMED + "bad Content-Length"),
    Row("http.content_length_past_64_bits",
        FIT + b"Content-Length: 18446744073709551616\r\n\r\n", 400, BAD,
        MALFORMED + "bad Content-Length"),
    Row("http.content_length_over_the_limit", FIT + b"Content-Length: 99999999999\r\n\r\n{", 413,
        OVER, OVER_THE_BODY_LIMIT),
    Row("http.content_length_twice", FIT + b"Content-Length: 2\r\nContent-Length: 3\r\n\r\n{}",
        400, BAD, MALFORMED + "bad Content-Length"),
    Row("http.content_length_with_transfer_encoding",
        FIT + b"Content-Length: 4\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n", 400, BAD,
        MALFORMED + "bad Transfer-Encoding"),
    Row("http.chunk_size_not_hex", CHUNKED + b"zz\r\n{}\r\n", 400, BAD, MALFORMED + "bad chunk"),
    Row("http.chunk_size_past_64_bits", CHUNKED + b"f" * 40 + b"\r\n", 400, BAD,
        MALFORMED + "bad chunk"),
    Row("http.chunk_without_its_crlf", CHUNKED + b"2\r\n{}XX\r\n0\r\n\r\n", 400, BAD,
        MALFORMED + "bad chunk"),
    Row("http.chunk_size_over_the_limit", CHUNKED + b"7fffffff\r\n", 413, OVER,
        OVER_THE_BODY_LIMIT),
    Row("http.transfer_coding_unknown", FIT + b"Transfer-Encoding: gzip, chunked\r\n\r\n0\r\n\r\n",
        501, "UNIMPLEMENTED", "Transfer-Encoding: 'gzip' is not implemented; "
        "send the body chunked or with Content-Length"),
    Row("http.transfer_coding_chunked_not_last", FIT + b"Transfer-Encoding: chunked, gzip\r\n\r\n",
        400, BAD, MALFORMED + "Transfer-Encoding: 'chunked, gzip' does not end in chunked once"),
    Row("http.transfer_coding_without_chunked", FIT + b"Transfer-Encoding: gzip\r\n\r\n{}", 400,
        BAD, MALFORMED + "Transfer-Encoding: 'gzip' does not end in chunked once"),
    Row("http.host_missing", GET + b"\r\n", 400, BAD,
        MALFORMED + "Host: missing (HTTP/1.1 needs it)"),
    Row("http.host_twice", GET + b"Host: a\r\nHost: b\r\n\r\n", 400, BAD,
        MALFORMED + "Host: more than one"),
    Row("http.url_1mb", b"GET /" + b"a" * (1 << 20) + b" HTTP/1.1\r\nHost: t\r\n\r\n", 414, OVER,
        "request line: over the header limit of 16384 bytes"),
    Row("http.header_64kb", GET + b"Host: t\r\nX-A: " + b"a" * 65536 + b"\r\n\r\n", 431, OVER,
        "request header: over the limit of 16384 bytes"),
    Row("http.headers_5000",
        GET + b"Host: t\r\n" + b"".join(b"X-%d: 1\r\n" % i for i in range(5000)) + b"\r\n",
        431, OVER, "request header: over the limit of 16384 bytes"),
    Row("http.tls_client_hello", TLS_CLIENT_HELLO, 400, BAD, MALFORMED + "bad method"),
    Row("http.http_0_9", b"GET /healthz\r\n", 400, BAD, MALFORMED + "bad target"),
    Row("http.connect", b"CONNECT example.com:443 HTTP/1.1\r\nHost: example.com:443\r\n\r\n", 404,
        "NOT_FOUND", "no route for CONNECT example.com:443"),
    Row("http.not_http", b"\x00\xff\xfe\r\n\r\n", 400, BAD, MALFORMED + "bad method"),
]


def valid_fit():
    with open(os.path.join(ARGS.vectors, "fit_noiseless.json"), encoding="utf-8") as f:
        body = json.dumps(json.load(f)["request"]).encode()
    return FIT + b"Content-Length: %d\r\nConnection: close\r\n\r\n" % len(body) + body


class HttpProtocolTest(unittest.TestCase):
    def test_each_row_is_answered_within_a_second_and_a_fit_served_next(self):
        fit = valid_fit()
        for row in ROWS:
            with self.subTest(row.id):
                with SERVER.connect() as sock:
                    start = time.monotonic()
                    send_quietly(sock, row.data)
                    if row.eof:
                        sock.shutdown(socket.SHUT_WR)
                    status, head, body = read_response(sock, ANSWER_WITHIN_S)
                    self.assertLess(time.monotonic() - start, ANSWER_WITHIN_S)
                    self.assertEqual(status, row.status, head[:300])
                    if row.status is not None:
                        error = json.loads(body)
                        self.assertEqual(error["code"], grpc.StatusCode[row.code].value[0])
                        self.assertEqual(error["message"], row.message)
                with SERVER.connect(ANSWER_WITHIN_S) as sock:
                    sock.sendall(fit)
                    status, head, body = read_response(sock, ANSWER_WITHIN_S)
                    self.assertEqual(status, 200, body[:300])
                    self.assertIn("bias", json.loads(body))

    def test_http_1_0_without_host_is_served(self):
        # Host is required from HTTP/1.1 on (RFC 9112 3.2): the refusal above must not reach 1.0.
        with SERVER.connect() as sock:
            sock.sendall(b"GET /healthz HTTP/1.0\r\n\r\n")
            self.assertEqual(read_head(sock, ANSWER_WITHIN_S)[0], 200)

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
            # This request's line: the rows' 415s are logged too.
            lines = [line for line in SERVER.stderr_bytes().split(b"\n")
                     if b"status=415" in line and b"'text/" in line and b"'text/plain'" not in line]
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
    parser.add_argument("--vectors", required=True)
    ARGS, rest = parser.parse_known_args()
    SERVER = RawServer(ARGS.server, "--read-timeout-s", str(READ_TIMEOUT_S),
                       "--max-message-bytes", str(MAX_MESSAGE_BYTES))
    run_tests(SERVER, [sys.argv[0], *rest])


if __name__ == "__main__":
    main()
