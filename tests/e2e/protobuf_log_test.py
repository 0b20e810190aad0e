#!/usr/bin/env python3
"""End to end: a client cannot flood the server's stderr through libprotobuf's own log.

libprotobuf logs an ERROR line ("String field ... contains invalid UTF-8 data") for every binary
message whose string field is not UTF-8. radalign-server sends that log through its own logfmt
lines, at most request_log.h's kProtobufLogBurst a minute. This test starts the server with the
request log off, sends it CALLS such Fit calls over gRPC (raw bytes, Debian's python3-grpcio), checks
that each is refused with INVALID_ARGUMENT, stops it with SIGTERM, and counts what reached stderr.

usage: protobuf_log_test.py --server BIN
"""
import argparse
import re
import signal
import subprocess
import sys
import tempfile

import grpc

CALLS = 300
BURST = 10  # request_log.h, kProtobufLogBurst
START_TIMEOUT_S = 30
# FitRequest{tracks: [Track{target_id: "\xff\xfe"}]}: field 2 holding field 1, neither UTF-8.
BAD_UTF8_FIT = b"\x12\x04" + b"\x0a\x02\xff\xfe"
LISTEN = re.compile(r"^grpc listening on (\S+)\s*$")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", required=True)
    args = parser.parse_args()
    with tempfile.TemporaryFile() as stderr:
        server = subprocess.Popen(
            [args.server, "--grpc-listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0",
             "--log-requests", "false"], stdout=subprocess.PIPE, stderr=stderr, text=True)
        try:
            address = None
            for line in server.stdout:
                match = LISTEN.match(line)
                if match:
                    address = match.group(1)
                    break
            assert address, "the server did not print its gRPC address"
            codes = send_bad_messages(address)
        finally:
            server.send_signal(signal.SIGTERM)
            exit_code = server.wait(timeout=START_TIMEOUT_S)
        stderr.seek(0)
        lines = stderr.read().decode("utf-8", "replace").splitlines()
    check(codes, exit_code, lines)
    print(f"ok: {CALLS} calls refused, {len(lines)} stderr lines")


def send_bad_messages(address):
    with grpc.insecure_channel(address) as channel:
        grpc.channel_ready_future(channel).result(timeout=START_TIMEOUT_S)
        fit = channel.unary_unary("/radalign.v1.AlignmentService/Fit")  # bytes in, bytes out
        codes = []
        for _ in range(CALLS):
            try:
                fit(BAD_UTF8_FIT, timeout=10)
                codes.append(grpc.StatusCode.OK)
            except grpc.RpcError as error:
                codes.append(error.code())
        return codes


def check(codes, exit_code, lines):
    refused = sum(code == grpc.StatusCode.INVALID_ARGUMENT for code in codes)
    assert refused == CALLS, f"{refused} of {CALLS} calls INVALID_ARGUMENT: {set(codes)}"
    assert exit_code == 0, f"exit status {exit_code}"
    utf8 = [line for line in lines if "invalid UTF-8" in line]
    assert 1 <= len(utf8) <= BURST, f"{len(utf8)} lines about invalid UTF-8 (at most {BURST}):\n" + \
        "\n".join(utf8[:20])
    for line in utf8:
        assert re.match(r'^ts=\S+ level=error msg="protobuf: String field ', line), line
        assert "source=" in line, line
    # Besides those: the drain's "SIGTERM: draining ..." and "stopped", nothing per call.
    others = [line for line in lines if "invalid UTF-8" not in line]
    assert len(others) <= 5, "unexpected stderr lines:\n" + "\n".join(others[:20])


if __name__ == "__main__":
    try:
        main()
    except AssertionError as failure:
        print(f"FAIL: {failure}", file=sys.stderr)
        sys.exit(1)
