#!/usr/bin/env python3
"""Connections and descriptors (issue 11, "Connections and descriptors"): a new client is answered
beside idle and half-sent connections, at a descriptor limit that the server raises; past the
connection cap a client is told 503; after EMFILE the HTTP acceptor backs off and gRPC still
accepts; idle gRPC connections are closed; an announced body costs memory only as it arrives, and
the bytes of bodies in flight are bounded. Every load loop is bounded in count and in time.

usage: connections_test.py --server BIN [unittest options]
"""
import argparse
import os
import resource
import socket
import sys
import time
import unittest

import grpc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from raw_server import RawServer, healthz, read_head  # noqa: E402
from slow_build import sanitizers  # noqa: E402

ARGS = None
ANSWER_WITHIN_S = 1.0
FIT_HEAD = (b"POST /v1/alignment:fit HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
            b"Content-Length: %d\r\n\r\n")
HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
HTTP2_EMPTY_SETTINGS = b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def raise_own_descriptor_limit(needed):
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < needed:
        if hard != resource.RLIM_INFINITY and hard < needed:
            raise unittest.SkipTest(f"needs {needed} descriptors; the hard limit is {hard}")
        resource.setrlimit(resource.RLIMIT_NOFILE, (needed, hard))


def open_connections(server, count, first_bytes=b""):
    """`count` connections, each having sent `first_bytes`; bounded by count and time."""
    sockets = []
    deadline = time.monotonic() + 30
    try:
        for _ in range(count):
            if time.monotonic() > deadline:
                raise AssertionError(f"opened only {len(sockets)} of {count} connections in 30 s")
            sock = socket.create_connection(("127.0.0.1", server.http_port), timeout=5)
            if first_bytes:
                sock.sendall(first_bytes)
            sockets.append(sock)
    except BaseException:
        close_all(sockets)
        raise
    return sockets


def close_all(sockets):
    for sock in sockets:
        sock.close()


def grpc_accepts(server, timeout_s):
    """True if a new gRPC connection completes its HTTP/2 handshake within the time."""
    with grpc.insecure_channel(f"127.0.0.1:{server.grpc_port}") as channel:
        try:
            grpc.channel_ready_future(channel).result(timeout=timeout_s)
            return True
        except grpc.FutureTimeoutError:
            return False


def cpu_seconds_over(server, seconds):
    before = server.cpu_seconds()
    time.sleep(seconds)
    return server.cpu_seconds() - before


def closed_within(sock, seconds):
    """True if the server closes the connection within the time; what it sends is dropped."""
    sock.settimeout(0.5)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            if sock.recv(65536) == b"":
                return True
        except socket.timeout:
            pass
        except ConnectionResetError:
            return True
    return False


def wait_for(predicate, timeout_s, step_s=0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return predicate()


class ConnectionsTest(unittest.TestCase):
    def start(self, *args, nofile=None):
        server = RawServer(ARGS.server, *args, nofile=nofile)
        self.addCleanup(server.stop)
        return server

    def test_a_new_client_is_answered_beside_1000_idle_and_200_half_sent(self):
        # At a soft limit of 1024 the server would run out of descriptors; it raises it to the
        # hard one.
        raise_own_descriptor_limit(1400)
        server = self.start(nofile=(1024, 4096))
        idle = open_connections(server, 1000)
        self.addCleanup(close_all, idle)
        half_headers = open_connections(server, 100,
                                        b"POST /v1/alignment:fit HTTP/1.1\r\nHost: t\r\n")
        self.addCleanup(close_all, half_headers)
        half_bodies = open_connections(server, 100, FIT_HEAD % 1000 + b"{")
        self.addCleanup(close_all, half_bodies)
        start = time.monotonic()
        self.assertEqual(healthz(server, ANSWER_WITHIN_S), 200)
        with server.connect() as sock:
            sock.sendall(FIT_HEAD % 2 + b"{}")
            self.assertEqual(read_head(sock, ANSWER_WITHIN_S)[0], 400)  # answered: no tracks
        self.assertLess(time.monotonic() - start, 2 * ANSWER_WITHIN_S)
        self.assertTrue(grpc_accepts(server, ANSWER_WITHIN_S))

    def test_past_the_cap_a_connection_is_told_503_and_a_freed_slot_is_reused(self):
        server = self.start("--max-http-connections", "5")
        held = open_connections(server, 5)
        self.addCleanup(close_all, held)
        self.assertEqual(healthz(server, ANSWER_WITHIN_S), 503)
        held.pop().close()
        self.assertTrue(wait_for(lambda: healthz(server, ANSWER_WITHIN_S) == 200, 2))

    def test_the_default_cap_keeps_descriptors_for_grpc_at_a_small_limit(self):
        # gRPC 1.51's acceptor stops for good after one EMFILE; the HTTP cap (a third of the
        # descriptors by default) must keep it from ever seeing one.
        raise_own_descriptor_limit(600)
        server = self.start(nofile=(256, 256))
        flood = open_connections(server, 300)
        self.addCleanup(close_all, flood)
        self.assertLess(cpu_seconds_over(server, 1.0), 0.3, "the server spins")
        self.assertTrue(grpc_accepts(server, 2), "gRPC does not accept beside 300 HTTP connections")
        close_all(flood)
        self.assertTrue(wait_for(lambda: healthz(server, ANSWER_WITHIN_S) == 200, 3))
        self.assertTrue(grpc_accepts(server, 2))

    def test_after_emfile_the_http_acceptor_backs_off_and_recovers(self):
        raise_own_descriptor_limit(600)
        # A cap over the limit, so that accept itself fails with EMFILE.
        server = self.start("--max-http-connections", "1000", nofile=(128, 128))
        if "ubsan" in sanitizers(server.proc.pid):
            # Its vptr check probes memory through a pipe(), which fails at EMFILE, and so reports
            # every virtual call made while the descriptors are used up.
            self.skipTest("UBSan cannot check a process that has no free descriptor")
        flood = open_connections(server, 200)
        self.addCleanup(close_all, flood)
        self.assertTrue(wait_for(lambda: "backing off" in server.stderr(), 3), server.stderr())
        self.assertIn("over a third of the descriptor limit", server.stderr())
        self.assertLess(cpu_seconds_over(server, 1.0), 0.3, "the accept loop spins")
        close_all(flood)
        self.assertTrue(wait_for(lambda: healthz(server, ANSWER_WITHIN_S) == 200, 5))

    def test_idle_grpc_connections_are_closed(self):
        server = self.start("--grpc-max-connection-idle-s", "1", "--header-timeout-s", "1")
        preface = socket.create_connection(("127.0.0.1", server.grpc_port), timeout=5)
        self.addCleanup(preface.close)
        preface.sendall(HTTP2_PREFACE + HTTP2_EMPTY_SETTINGS)
        silent = socket.create_connection(("127.0.0.1", server.grpc_port), timeout=5)
        self.addCleanup(silent.close)
        for what, sock in (("after the preface and SETTINGS", preface), ("silent", silent)):
            with self.subTest(what):
                self.assertTrue(closed_within(sock, 6), "still open after 6 s")

    def test_old_grpc_connections_are_closed_after_their_grace(self):
        server = self.start("--grpc-max-connection-age-s", "1",
                            "--grpc-max-connection-age-grace-s", "1")
        sock = socket.create_connection(("127.0.0.1", server.grpc_port), timeout=5)
        self.addCleanup(sock.close)
        sock.sendall(HTTP2_PREFACE + HTTP2_EMPTY_SETTINGS)
        self.assertTrue(closed_within(sock, 6), "still open after 6 s")

    def test_a_ping_flood_gets_a_goaway_and_a_close(self):
        server = self.start()
        sock = socket.create_connection(("127.0.0.1", server.grpc_port), timeout=5)
        self.addCleanup(sock.close)
        ping = b"\x00\x00\x08\x06\x00\x00\x00\x00\x00" + b"\x00" * 8  # PING, stream 0
        sock.sendall(HTTP2_PREFACE + HTTP2_EMPTY_SETTINGS)
        for _ in range(5):  # bounded: two strikes are allowed
            try:
                sock.sendall(ping)
            except (BrokenPipeError, ConnectionResetError):
                break
            time.sleep(0.05)
        self.assertTrue(closed_within(sock, 3), "still open after a ping flood")

    def test_an_announced_body_costs_memory_only_as_it_arrives(self):
        body_limit = 16 << 20
        server = self.start("--max-message-bytes", str(body_limit))
        before = server.rss_bytes()
        held = open_connections(server, 16, FIT_HEAD % body_limit + b"{")
        self.addCleanup(close_all, held)
        time.sleep(0.5)
        grown = server.rss_bytes() - before
        self.assertLess(grown, 32 << 20, f"RSS grew by {grown} bytes for 16 bodies of 1 byte")
        self.assertEqual(healthz(server, ANSWER_WITHIN_S), 200)

    def test_bodies_in_flight_are_bounded(self):
        server = self.start("--max-message-bytes", str(1 << 20),
                            "--http-body-bytes-in-flight", str(3 << 19))  # 1.5 MB
        # 700 KB of a 1 MB body each: each buffer holds 1 MB, and 1.5 MB in flight takes one.
        part = b"[" * (700 << 10)
        first = open_connections(server, 1, FIT_HEAD % (1 << 20) + part)
        self.addCleanup(close_all, first)
        time.sleep(0.2)
        with server.connect() as sock:
            sock.sendall(FIT_HEAD % (1 << 20) + part)
            status, head = read_head(sock, ANSWER_WITHIN_S)
            self.assertEqual(status, 429, head)
        close_all(first)
        with server.connect() as sock:  # the first body's bytes are handed back
            self.assertTrue(wait_for(lambda: healthz(server, ANSWER_WITHIN_S) == 200, 2))
            sock.sendall(FIT_HEAD % (1 << 20) + part)
            sock.settimeout(0.5)
            with self.assertRaises(socket.timeout):
                sock.recv(1)  # still waiting for its body, not refused


def main():
    global ARGS
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", required=True)
    ARGS, rest = parser.parse_known_args()
    program = unittest.main(argv=[sys.argv[0], *rest], exit=False)
    sys.exit(0 if program.result.wasSuccessful() else 1)


if __name__ == "__main__":
    main()
