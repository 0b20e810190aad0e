#!/usr/bin/env python3
"""Every row of docs/bad-input.md (issue 11, "Bad input") against one started radalign-server, over
each transport the row applies to: HTTP with a JSON body (http.client), gRPC with binary protobuf
(Debian's grpcio, the message built from the JSON by the classes protoc generates here, or written
byte by byte). Each answer must come within a second with the row's HTTP status and gRPC code and a
message that names the field and the reason and reads as the document's, the same over both
transports; then a valid Fit over the same transport must give the answer it gave before the row.
The HTTP framing rows are http_protocol_test's ROWS (they need their own server's read timeout).
The document test fails when a row of the document has no case here or in ROWS, or a case no row,
or when the two disagree on a row's transports, status, code or message.

usage: bad_input_test.py --server BIN --vectors DIR --proto DIR --doc FILE [unittest options]
"""
import argparse
import collections
import http.client
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import unittest

import grpc
from google.protobuf import json_format

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import http_protocol_test  # noqa: E402 (its ROWS)
from raw_server import RawServer, run_tests  # noqa: E402

ARGS = None
SERVER = None
PB = None  # radalign.v1's generated module
ANSWER_WITHIN_S = 1.0
MAX_MESSAGE_BYTES = 1 << 20  # the server's, so that a body over it is cheap to send
HTTP, GRPC = "HTTP", "gRPC"
GRPC_CODE = {c.name: int(c.value[0]) for c in grpc.StatusCode}
ROUTE = {"Fit": "/v1/alignment:fit", "Simulate": "/v1/scenarios:simulate"}
ELLIPSIS = "…"  # in the document's messages: any text (numbers that follow from the input)


# What a row sends: Json goes over both transports (HTTP as its text, gRPC as the binary protobuf of
# the same message), Body over HTTP only, Binary over gRPC only.
Json = collections.namedtuple("Json", "request")
Body = collections.namedtuple("Body", "data")
Binary = collections.namedtuple("Binary", "data")


class Case(collections.namedtuple("Case", "id method send http code fragments same_as")):
    """A row: what is sent (to Fit or Simulate), the HTTP status and gRPC code expected, the
    fragments (field, reason) the message must hold; or, for a row the server accepts on purpose,
    http 200, code OK and `same_as`, another sending whose answer must be the same bytes."""

    @property
    def transports(self):
        return {Json: {HTTP, GRPC}, Body: {HTTP}, Binary: {GRPC}}[type(self.send)]


def refused(row_id, send, http, code, *fragments, method="Fit"):
    return Case(row_id, method, send, http, code, fragments, None)


def accepted(row_id, send, same_as, method="Fit"):
    return Case(row_id, method, send, 200, "OK", (), same_as)


# ---- the requests ----------------------------------------------------------------------------

def vector_request():
    with open(os.path.join(ARGS.vectors, "fit_noiseless.json"), encoding="utf-8") as f:
        return json.load(f)["request"]


def fit_with(change):
    """The shared vector's FitRequest, changed by `change(request)` (in place)."""
    request = vector_request()
    change(request)
    return request


def sample(track, column, k, value):
    def change(request):
        request["tracks"][track][column][k] = value
    return change


def same_point_everywhere(request):
    first = request["tracks"][0]
    request["tracks"] = [{column: [values[0]] * len(values) if column != "timeS" else values
                          for column, values in first.items() if column != "targetId"}] * 2


def varint(n):
    out = b""
    while True:
        low, n = n & 0x7F, n >> 7
        if not n:
            return out + bytes([low])
        out += bytes([low | 0x80])


def tag(number, wire_type):
    return varint(number << 3 | wire_type)


def delimited(number, payload):
    return tag(number, 2) + varint(len(payload)) + payload


VARINT, LENGTH_DELIMITED, START_GROUP, END_GROUP = 0, 2, 3, 4


def body_cases():
    nest = 100_000
    return [
        refused("body.empty", Body(b""), 400, "INVALID_ARGUMENT", "empty input"),
        refused("body.not_json", Body(b"radar"), 400, "INVALID_ARGUMENT", "malformed JSON"),
        refused("body.not_an_object", Body(b"[1, 2]"), 400, "INVALID_ARGUMENT",
                "the top level must be a JSON object"),
        refused("body.null", Body(b"null"), 400, "INVALID_ARGUMENT",
                "the top level must be a JSON object"),
        refused("body.truncated", Body(b'{"tracks": ['), 400, "INVALID_ARGUMENT",
                "truncated JSON"),
        refused("body.trailing_garbage", Body(b"{}x"), 400, "INVALID_ARGUMENT", "trailing content"),
        refused("body.two_objects", Body(b"{}{}"), 400, "INVALID_ARGUMENT",
                "trailing content after the top-level object"),
        refused("body.deeply_nested_arrays",
                Body(b'{"tracks": ' + b"[" * nest + b"]" * nest + b"}"), 400, "INVALID_ARGUMENT",
                "tracks[0]: expected an object, got an array"),
        refused("body.deeply_nested_objects", Body(b'{"x": ' * nest + b"1" + b"}" * nest), 400,
                "INVALID_ARGUMENT", "x: unknown field"),
        refused("body.huge_number", Body(b'{"nominal": {"tauRad": 1e400}}'), 400,
                "INVALID_ARGUMENT", "nominal.tau_rad: ", "exceeds a double's range"),
        refused("body.long_number", Body(b'{"nominal": {"tauRad": ' + b"1" * 100_000 + b"}}"), 400,
                "INVALID_ARGUMENT", "nominal.tau_rad: ", "exceeds a double's range"),
        refused("body.duplicate_key", Body(b'{"nominal": {"tauRad": 0.1, "tauRad": 0.2}}'), 400,
                "INVALID_ARGUMENT", "nominal.tau_rad: ", "given twice"),
        refused("body.duplicate_key_two_names",
                Body(b'{"nominal": {"tauRad": 0.1, "tau_rad": 0.2}}'), 400, "INVALID_ARGUMENT",
                "nominal.tau_rad: ", "given twice"),
        refused("body.invalid_utf8", Body(b'{"tracks": [{"targetId": "\xff"}]}'), 400,
                "INVALID_ARGUMENT", "not valid UTF-8"),
        refused("body.lone_surrogate", Body(b'{"tracks": [{"targetId": "\\ud800"}]}'), 400,
                "INVALID_ARGUMENT", "tracks[0].target_id: ", "unpaired surrogate"),
        refused("body.nan_string", Json({"nominal": {"tauRad": "NaN"}}), 400, "INVALID_ARGUMENT",
                "nominal.tau_rad: ", "must be finite"),
        refused("body.infinity_string", Json(fit_with(sample(0, "rangeM", 3, "Infinity"))), 400,
                "INVALID_ARGUMENT", "tracks[0].range_m[3]: ", "must be finite"),
        refused("body.minus_infinity_string", Json(fit_with(sample(1, "timeS", 0, "-Infinity"))),
                400, "INVALID_ARGUMENT", "tracks[1].time_s[0]: ", "must be finite"),
        accepted("body.null_message",
                 Body(json.dumps(fit_with(lambda r: r.update(options=None))).encode()),
                 Body(json.dumps(vector_request()).encode())),
        refused("body.null_element", Body(b'{"tracks": [null]}'), 400, "INVALID_ARGUMENT",
                "tracks[0]: ", "null is not allowed"),
        refused("body.null_in_a_column",
                Body(json.dumps(fit_with(sample(2, "timeS", 5, None))).encode()), 400,
                "INVALID_ARGUMENT", "tracks[2].time_s[5]: ", "null is not a number"),
        refused("body.wrong_type_number", Body(b'{"nominal": {"tauRad": true}}'), 400,
                "INVALID_ARGUMENT", "nominal.tau_rad: ", "expected a number"),
        refused("body.wrong_type_in_a_column",
                Body(json.dumps(fit_with(sample(0, "sinPhiB", 2, True))).encode()), 400,
                "INVALID_ARGUMENT", "tracks[0].sin_phi_b[2]: ", "expected a number"),
        refused("body.wrong_type_string", Body(b'{"tracks": [{"targetId": 5}]}'), 400,
                "INVALID_ARGUMENT", "tracks[0].target_id: ", "expected a string"),
        refused("body.wrong_type_bool", Body(b'{"includeResiduals": "true"}'), 400,
                "INVALID_ARGUMENT", "include_residuals: ", "expected true or false"),
        refused("body.wrong_type_array", Body(b'{"tracks": {}}'), 400, "INVALID_ARGUMENT",
                "tracks: ", "expected an array"),
        refused("body.wrong_type_message", Body(b'{"nominal": [1]}'), 400, "INVALID_ARGUMENT",
                "nominal: ", "expected an object"),
        refused("body.enum_unknown_name", Body(b'{"options": {"solver": "SIMPLEX"}}'), 400,
                "INVALID_ARGUMENT", "options.solver: ", "unknown value"),
        refused("body.enum_unknown_number", Json({"options": {"solver": 7}}), 400,
                "INVALID_ARGUMENT", "options.solver: ", "unknown value 7"),
        refused("body.enum_unknown_number_in_a_list", Json({"options": {"parameters": [1, 99]}}),
                400, "INVALID_ARGUMENT", "options.parameters[1]: ", "unknown value 99"),
        refused("body.enum_number_past_int32", Body(b'{"options": {"solver": 2147483648}}'), 400,
                "INVALID_ARGUMENT", "options.solver: ", "invalid value"),
        refused("body.integer_over_uint32", Body(b'{"options": {"maxEvaluations": 4294967296}}'),
                400, "INVALID_ARGUMENT", "options.max_evaluations: ", "out of range for uint32"),
        refused("body.integer_1e30", Body(b'{"options": {"maxEvaluations": 1e30}}'), 400,
                "INVALID_ARGUMENT", "options.max_evaluations: ", "out of range for uint32"),
        refused("body.integer_negative", Body(b'{"options": {"maxEvaluations": -1}}'), 400,
                "INVALID_ARGUMENT", "options.max_evaluations: ", "out of range for uint32"),
        refused("body.integer_fraction", Body(b'{"options": {"maxEvaluations": 1.5}}'), 400,
                "INVALID_ARGUMENT", "options.max_evaluations: ", "expected an integer"),
        refused("body.integer_over_uint64", Body(b'{"seed": 18446744073709551616}'), 400,
                "INVALID_ARGUMENT", "seed: ", "out of range for uint64", method="Simulate"),
        refused("body.unknown_field", Body(b'{"nominal": {"tau": 0.1}}'), 400, "INVALID_ARGUMENT",
                "nominal.tau: ", "unknown field"),
        refused("body.empty_key", Body(b'{"": 1}'), 400, "INVALID_ARGUMENT", '[""]: ',
                "unknown field"),
        refused("body.trailing_comma", Body(b'{"nominal": {"tauRad": 1,}}'), 400,
                "INVALID_ARGUMENT", "nominal: ", "malformed JSON"),
        refused("body.over_the_size_limit", Body(b" " * (MAX_MESSAGE_BYTES + 1) + b"{}"), 413,
                "RESOURCE_EXHAUSTED", "request body: ", f"over the limit of {MAX_MESSAGE_BYTES}"),
    ]


def sample_cases():
    def both_sines(track, k, u, v):
        def change(request):
            request["tracks"][track]["sinPhiB"][k] = u
            request["tracks"][track]["sinPhiH"][k] = v
        return change

    def time_back(request):
        times = request["tracks"][3]["timeS"]
        times[10] = times[9] - 1.0

    def extended_same_point(request):
        same_point_everywhere(request)
        request["options"] = {"solver": "LEVENBERG_MARQUARDT",
                              "parameters": ["EPSILON", "TAU", "BETA_A", "RANGE_BIAS"]}

    bad = "INVALID_ARGUMENT"
    return [
        refused("samples.sin_over_1", Json(fit_with(sample(2, "sinPhiB", 17, 1.5))), 400, bad,
                "tracks[2].sin_phi_b[17]: ", "|value| > 1"),
        refused("samples.sin_under_minus_1", Json(fit_with(sample(2, "sinPhiH", 17, -1.01))), 400,
                bad, "tracks[2].sin_phi_h[17]: ", "|value| > 1"),
        refused("samples.outside_the_unit_disc", Json(fit_with(both_sines(0, 4, 0.8, 0.8))), 400,
                bad, "tracks[0].sin_phi_h[4]: ", "> 1 (outside the biconic domain)"),
        refused("samples.range_zero", Json(fit_with(sample(0, "rangeM", 3, 0.0))), 400, bad,
                "tracks[0].range_m[3]: ", "must be > 0"),
        refused("samples.range_negative", Json(fit_with(sample(0, "rangeM", 3, -1.0))), 400, bad,
                "tracks[0].range_m[3]: ", "must be > 0"),
        refused("samples.time_backwards", Json(fit_with(time_back)), 400, bad,
                "tracks[3].time_s[10]: ", "times must not decrease"),
        refused("samples.reference_nan", Json(fit_with(sample(1, "refUpM", 0, "NaN"))), 400, bad,
                "tracks[1].ref_up_m[0]: ", "must be finite"),
        refused("samples.column_shorter",
                Json(fit_with(lambda r: r["tracks"][1]["sinPhiB"].pop(5))), 400, bad,
                "tracks[1].sin_phi_b: ", "length 299, expected 300"),
        refused("samples.column_longer",
                Json(fit_with(lambda r: r["tracks"][1]["refEastM"].append(1.0))), 400, bad,
                "tracks[1].ref_east_m: ", "length 301, expected 300"),
        refused("samples.empty_track",
                Json(fit_with(lambda r: r["tracks"].__setitem__(0, {"targetId": "t0"}))), 400, bad,
                "tracks[0].time_s: ", "empty"),
        refused("samples.no_tracks", Json(fit_with(lambda r: r.update(tracks=[]))), 400, bad,
                "tracks: ", "at least one track"),
        refused("samples.one_sample", Json(fit_with(lambda r: r.update(tracks=[
            {column: values[:1] for column, values in r["tracks"][0].items()
             if column != "targetId"}]))), 400, "FAILED_PRECONDITION", "fewer than 3"),
        refused("samples.same_point", Json(fit_with(same_point_everywhere)), 400,
                "FAILED_PRECONDITION", "degenerate geometry"),
        refused("samples.same_point_extended", Json(fit_with(extended_same_point)), 400,
                "FAILED_PRECONDITION", "not jointly observable"),
    ]


PAPER_NOISE = {"sigmaRangeM": 50.0, "sigmaSinPhiB": 0.002, "sigmaSinPhiH": 0.002}


def smoother_cases():
    """The declared smoother (issue 12): FitOptions.tracks_smoothed_by, process_noise_m2_per_s3,
    and the stamps that propagating the noise through the smoother needs."""
    def options(**fields):
        return lambda request: request.update(options=fields)

    def declared(change):
        def both(request):
            request["options"] = {"tracksSmoothedBy": "SMOOTHER_FORWARD_FILTER",
                                  "noise": PAPER_NOISE}
            change(request)
        return both

    def one_sample(request):
        track = request["tracks"][1]
        for column, values in track.items():
            if column != "targetId":
                track[column] = values[:1]

    def repeated_stamp(request):
        times = request["tracks"][2]["timeS"]
        times[7] = times[6]

    bad = "INVALID_ARGUMENT"
    return [
        refused("smoother.raw_plots_declared_smoothed",
                Json(fit_with(options(input="RAW", tracksSmoothedBy="SMOOTHER_RTS"))), 400, bad,
                "options.tracks_smoothed_by: ", "raw plots (options.input RAW) are not smoothed"),
        refused("smoother.unknown_value", Json(fit_with(options(tracksSmoothedBy=7))), 400, bad,
                "options.tracks_smoothed_by: ", "unknown value 7"),
        refused("smoother.process_noise_negative",
                Json(fit_with(options(tracksSmoothedBy="SMOOTHER_RTS", processNoiseM2PerS3=-1))),
                400, bad, "options.process_noise_m2_per_s3: ", "must be >= 0"),
        refused("smoother.process_noise_nan",
                Json(fit_with(options(tracksSmoothedBy="SMOOTHER_RTS",
                                      processNoiseM2PerS3="NaN"))),
                400, bad, "options.process_noise_m2_per_s3: ", "must be finite"),
        refused("smoother.process_noise_without_a_smoother",
                Json(fit_with(options(processNoiseM2PerS3=1e-4))), 400, bad,
                "options.process_noise_m2_per_s3: ", "set it only with options.tracks_smoothed_by"),
        refused("smoother.track_of_one_sample", Json(fit_with(declared(one_sample))), 400, bad,
                "tracks[1].time_s: ", "the declared smoother needs a stamp on every sample"),
        refused("smoother.stamp_repeated", Json(fit_with(declared(repeated_stamp))), 400, bad,
                "tracks[2].time_s[7]: ", "not after the previous stamp"),
        refused("smoother.simulate_fit_declares_a_smoother",
                Json({"fit": {"tracksSmoothedBy": "SMOOTHER_RTS"}}), 400, bad,
                "fit.tracks_smoothed_by: ", "Simulate smooths its tracks itself",
                method="Simulate"),
        refused("smoother.simulate_fit_process_noise",
                Json({"fit": {"processNoiseM2PerS3": 1e-4}}), 400, bad,
                "fit.process_noise_m2_per_s3: ", "Simulate's tracker q is process_noise_m2_per_s3",
                method="Simulate"),
    ]


def simulate_cases():
    def sim(row_id, request, http, code, *fragments):
        return refused(row_id, Json(request), http, code, *fragments, method="Simulate")

    over, bad = "RESOURCE_EXHAUSTED", "INVALID_ARGUMENT"
    report_times = [0.01 * (i + 1) for i in range(10_000)]
    target = {"positionM": {"north": 20000.0, "up": 3000.0, "east": 10000.0}}
    return [
        sim("simulate.runs_over_the_limit", {"monteCarloRuns": 100_001}, 429, over,
            "monte_carlo_runs: ", "over the limit of 100000"),
        sim("simulate.runs_over_the_cpu_cap", {"monteCarloRuns": 100_000}, 429, over,
            "request cost: ", "--max-request-cpu-s"),
        sim("simulate.rate_over_the_limit", {"rateHz": 1e9}, 429, over, "duration_s: ",
            "samples per target, over the limit of 1000000"),
        sim("simulate.rate_over_the_response_cap", {"randomTargets": 2, "rateHz": 10_000}, 429,
            over, "response size: ", "--max-response-bytes"),
        sim("simulate.duration_over_the_limit", {"durationS": 1e12}, 429, over, "duration_s: ",
            "samples per target, over the limit of 1000000"),
        sim("simulate.duration_times_rate_overflows", {"durationS": 1e300, "rateHz": 1e300}, 429,
            over, "duration_s: ", "gives inf samples per target"),
        sim("simulate.targets_over_the_limit", {"randomTargets": 101}, 429, over,
            "random_targets: ", "over the limit of 100"),
        sim("simulate.explicit_targets_over_the_limit", {"targets": [target] * 101}, 429, over,
            "targets: ", "over the limit of 100"),
        sim("simulate.report_times_over_the_limit", {"reportTimesS": report_times + [100.1]}, 429,
            over, "report_times_s: ", "over the limit of 10000"),
        sim("simulate.report_times_over_the_cpu_cap",
            {"reportTimesS": report_times, "smoother": "RTS_SMOOTHER", "rateHz": 100}, 429, over,
            "request cost: ", "--max-request-cpu-s"),
        sim("simulate.include_tracks_over_the_response_cap",
            {"rateHz": 1000, "includeTracks": True}, 429, over, "response size: ",
            "include_tracks"),
        sim("simulate.rate_negative", {"rateHz": -1}, 400, bad, "rate_hz: ", "must be >= 0"),
        sim("simulate.rate_nan", {"rateHz": "NaN"}, 400, bad, "rate_hz: ", "must be finite"),
        sim("simulate.duration_negative", {"durationS": -5}, 400, bad, "duration_s: ",
            "must be >= 0"),
        sim("simulate.too_few_samples", {"rateHz": 0.01}, 400, bad, "duration_s: ",
            "the tracker needs at least 2"),
        sim("simulate.targets_and_random_targets", {"targets": [target], "randomTargets": 2}, 400,
            bad, "random_targets: ", "must be 0 (unset) when targets are given"),
        sim("simulate.report_time_zero", {"reportTimesS": [0]}, 400, bad, "report_times_s[0]: ",
            "must be > 0"),
        sim("simulate.report_time_negative", {"reportTimesS": [-1]}, 400, bad,
            "report_times_s[0]: ", "must be > 0"),
        sim("simulate.report_time_after_the_end", {"reportTimesS": [200]}, 400, bad,
            "report_times_s[0]: ", "after the end of the simulation"),
        sim("simulate.report_times_not_increasing", {"reportTimesS": [50, 40]}, 400, bad,
            "report_times_s[1]: ", "times must increase"),
        refused("simulate.runs_negative", Body(b'{"monteCarloRuns": -1}'), 400, bad,
                "monte_carlo_runs: ", "out of range for uint32", method="Simulate"),
        refused("simulate.targets_negative", Body(b'{"randomTargets": -4}'), 400, bad,
                "random_targets: ", "out of range for uint32", method="Simulate"),
        accepted("simulate.zero_is_the_default",
                 Body(b'{"monteCarloRuns": 0, "rateHz": 0, "durationS": 0, "randomTargets": 0}'),
                 Body(b"{}"), method="Simulate"),
    ]


def protobuf_cases():
    good = json_format.ParseDict(vector_request(), PB.FitRequest()).SerializeToString()
    track_99 = delimited(2, tag(99, VARINT) + varint(1))  # tracks[0] with a field 99
    bad = "INVALID_ARGUMENT"
    malformed = "invalid binary protobuf at byte "
    return [
        refused("protobuf.empty", Binary(b""), None, bad, "tracks: ", "at least one track"),
        refused("protobuf.truncated", Binary(good[:len(good) // 2]), None, bad, "tracks[",
                malformed, "past the end"),
        refused("protobuf.not_protobuf", Binary(b"\xff\xff\xff\xff"), None, bad,
                malformed + "0: truncated tag", "reading a radalign.v1.FitRequest"),
        refused("protobuf.length_past_the_end", Binary(tag(2, LENGTH_DELIMITED) + varint(1000)
                                                       + b"\0"), None, bad, "tracks[0]: ",
                malformed + "1: length 1000 past the end"),
        refused("protobuf.field_number_zero", Binary(b"\x00\x00"), None, bad,
                malformed + "0: field number 0"),
        refused("protobuf.end_group_unopened", Binary(tag(1, END_GROUP)), None, bad,
                malformed + "0: end-group tag with no group open"),
        refused("protobuf.wire_type_6", Binary(tag(1, 6) + b"\0"), None, bad, "nominal: ",
                "wire type 6 does not exist"),
        refused("protobuf.packed_doubles_not_whole",
                Binary(delimited(2, delimited(2, b"\0" * 7))), None, bad, "tracks[0].time_s: ",
                "packed length 7 is not a multiple of 8"),
        refused("protobuf.deeply_nested_groups", Binary(tag(50, START_GROUP) * 200_000), None, bad,
                "#50: ", "nested deeper than 100"),
        refused("protobuf.invalid_utf8", Binary(delimited(2, delimited(1, b"\xff"))), None, bad,
                "tracks[0].target_id: ", malformed + "4: invalid UTF-8"),
        refused("protobuf.wrong_wire_type", Binary(tag(1, VARINT) + varint(5) + good), None, bad,
                "nominal: ", "wire type"),
        refused("protobuf.unknown_field", Binary(tag(99, VARINT) + varint(5) + good), None, bad,
                "#99: ", "unknown field"),
        refused("protobuf.unknown_field_nested", Binary(good + track_99), None, bad,
                "tracks[4].#99: ", "unknown field"),
        refused("protobuf.enum_negative", Binary(good + delimited(3, tag(1, VARINT)
                                                                  + varint((1 << 64) - 1))),
                None, bad, "options.solver: ", "unknown value -1"),
        refused("protobuf.enum_past_int32", Binary(good + delimited(3, tag(1, VARINT)
                                                                    + varint((1 << 32) + 1))),
                None, bad, "options.solver: ", "varint 4294967297", "does not fit an enum"),
        refused("protobuf.varint_negative_for_uint32",
                Binary(tag(9, VARINT) + varint((1 << 64) - 1)), None, bad,
                "monte_carlo_runs: ", "(int64 -1) at byte 1 does not fit a uint32",
                method="Simulate"),
        refused("protobuf.varint_past_uint32", Binary(tag(9, VARINT) + varint((1 << 32) + 1)),
                None, bad, "monte_carlo_runs: ", "varint 4294967297 at byte 1 does not fit a uint32",
                method="Simulate"),
        refused("protobuf.varint_past_64_bits", Binary(tag(8, VARINT) + b"\xff" * 9 + b"\x7f"),
                None, bad, "seed: ", "does not fit 64 bits", method="Simulate"),
        refused("protobuf.over_the_size_limit", Binary(b"\0" * (MAX_MESSAGE_BYTES + 1)), None,
                "RESOURCE_EXHAUSTED", "larger than max"),
        refused("protobuf.unknown_method", Binary(b""), None, "UNIMPLEMENTED", method="Nope"),
    ]


def all_cases():
    return (body_cases() + sample_cases() + smoother_cases() + simulate_cases()
            + protobuf_cases())


# ---- the document --------------------------------------------------------------------------------

DocRow = collections.namedtuple("DocRow", "id transports http code message")
CELL = re.compile(r"(?<!\\)\|")


def read_document(path):
    """The rows of every table whose first cell is an ID in backticks: ID | sent | over | HTTP |
    code | message; the message is its cell when that is one code span, else None (no message, or
    a row accepted on purpose, which says what its answer equals)."""
    rows = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            cells = [c.strip().replace("\\|", "|") for c in CELL.split(line.strip())[1:-1]]
            if not cells or not re.fullmatch(r"`[a-z0-9_.]+`", cells[0]):
                continue
            if len(cells) != 6:
                raise AssertionError(f"{path}: {len(cells)} cells, not 6: {line!r}")
            span = re.fullmatch(r"`([^`]*)`", cells[5])
            rows.append(DocRow(cells[0].strip("`"), {t.strip() for t in cells[2].split(",")},
                               cells[3], cells[4], span.group(1) if span else None))
    return rows


def message_pattern(text):
    """The document's message as a regular expression: ELLIPSIS is any text."""
    return re.compile(".*?".join(re.escape(part) for part in text.split(ELLIPSIS)), re.S)


# ---- the transports ------------------------------------------------------------------------------

Answer = collections.namedtuple("Answer", "status code message payload seconds")


def over_http(connection, method, data):
    start = time.monotonic()
    connection.request("POST", ROUTE[method], body=data,
                       headers={"Content-Type": "application/json"})
    reply = connection.getresponse()
    payload = reply.read()
    seconds = time.monotonic() - start
    if reply.status == 200:
        return Answer(200, "OK", None, payload, seconds)
    if not reply.getheader("Content-Type", "").startswith("application/json"):
        raise AssertionError(f"HTTP {reply.status} without a JSON error: {payload[:300]!r}")
    error = json.loads(payload)
    code = next(name for name, number in GRPC_CODE.items() if number == error["code"])
    return Answer(reply.status, code, error["message"], payload, seconds)


def over_grpc(channel, method, data):
    call = channel.unary_unary(f"/radalign.v1.AlignmentService/{method}",
                               request_serializer=lambda b: b, response_deserializer=lambda b: b)
    start = time.monotonic()
    try:
        payload = call(data, timeout=10 * ANSWER_WITHIN_S)  # measured below, not cut short here
        return Answer(None, "OK", None, payload, time.monotonic() - start)
    except grpc.RpcError as error:
        return Answer(None, error.code().name, error.details() or "", None,
                      time.monotonic() - start)


def wire_bytes(method, send, transport):
    if isinstance(send, Json):
        if transport == HTTP:
            return json.dumps(send.request).encode()
        message = PB.FitRequest() if method == "Fit" else PB.SimulateRequest()
        return json_format.ParseDict(send.request, message).SerializeToString()
    return send.data


class BadInputTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.channel = grpc.insecure_channel(f"127.0.0.1:{SERVER.grpc_port}")
        cls.cases = all_cases()
        cls.doc = {row.id: row for row in read_document(ARGS.doc)}
        cls.valid_fit = Json(vector_request())
        cls.fit_answer = {t: cls.send(t, ("Fit", cls.valid_fit))[0] for t in (HTTP, GRPC)}

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()

    @classmethod
    def send(cls, transport, *requests):
        """The answers to (method, send) pairs sent in turn over one HTTP connection (when the
        server closes it after an error, http.client opens another, as a client would), or the
        shared gRPC channel."""
        if transport == GRPC:
            return [over_grpc(cls.channel, method, wire_bytes(method, send, GRPC))
                    for method, send in requests]
        connection = http.client.HTTPConnection("127.0.0.1", SERVER.http_port,
                                                timeout=ANSWER_WITHIN_S)
        try:
            return [over_http(connection, method, wire_bytes(method, send, HTTP))
                    for method, send in requests]
        finally:
            connection.close()

    def test_the_document_and_the_tests_hold_the_same_rows(self):
        ids = [row.id for row in read_document(ARGS.doc)]
        self.assertEqual(len(ids), len(set(ids)), "a row ID twice in the document")
        framing = http_protocol_test.ROWS
        tested = [c.id for c in self.cases] + [r.id for r in framing]
        self.assertEqual(len(tested), len(set(tested)), "a case ID twice")
        self.assertEqual(sorted(set(ids) - set(tested)), [], "rows of the document without a case")
        self.assertEqual(sorted(set(tested) - set(ids)), [], "cases without a row in the document")
        for case in self.cases:
            with self.subTest(case.id):
                row = self.doc[case.id]
                self.assertEqual(row.transports, case.transports)
                self.assertEqual(row.http, str(case.http) if HTTP in case.transports else "—")
                self.assertEqual(row.code, case.code)
                self.assertEqual(row.message is None, case.code == "OK" or not case.fragments, row)
        for framing_row in framing:
            with self.subTest(framing_row.id):
                row = self.doc[framing_row.id]
                self.assertEqual(row.transports, {"HTTP (raw)"})
                self.assertEqual(row.http, str(framing_row.status or "close"))
                self.assertEqual(row.code, framing_row.code or "—")
                if framing_row.message is None:
                    self.assertIsNone(row.message)
                else:
                    self.assertIsNotNone(message_pattern(row.message or "").fullmatch(
                        framing_row.message), f"{framing_row.message!r} against {row.message!r}")

    def test_every_row_over_each_transport_then_a_valid_fit(self):
        messages = collections.defaultdict(dict)  # row -> transport -> message
        for case in self.cases:
            for transport in sorted(case.transports):
                with self.subTest(case.id, transport=transport):
                    answer, after = self.send(transport, (case.method, case.send),
                                              ("Fit", self.valid_fit))
                    messages[case.id][transport] = answer.message
                    self.assertLess(answer.seconds, ANSWER_WITHIN_S)
                    self.check_answer(case, transport, answer)
                    self.assertEqual(after.code, "OK", after.message)
                    self.assertEqual(after.payload, self.fit_answer[transport].payload)
        for row_id, by_transport in messages.items():
            if len(by_transport) == 2:
                with self.subTest(row_id, transport="both"):  # one error, mapped per transport
                    self.assertEqual(by_transport[HTTP], by_transport[GRPC])

    def check_answer(self, case, transport, answer):
        if transport == HTTP:
            self.assertEqual(answer.status, case.http, answer.message)
        self.assertEqual(answer.code, case.code, answer.message)
        if case.same_as is not None:
            same = self.send(transport, (case.method, case.same_as))[0]
            self.assertEqual(answer.payload, same.payload)
            return
        for fragment in case.fragments:
            self.assertIn(fragment, answer.message)
        if case.id not in self.doc:
            return  # the document test names it
        documented = self.doc[case.id].message
        if documented is None:
            self.assertEqual(answer.message, "")
        else:
            self.assertIsNotNone(message_pattern(documented).fullmatch(answer.message),
                                 f"{answer.message!r} is not the document's {documented!r}")


def generate_module(out_dir):
    subprocess.run(["protoc", f"-I{ARGS.proto}", f"--python_out={out_dir}",
                    "radalign/v1/alignment.proto"], check=True, timeout=60)
    sys.path.insert(0, out_dir)
    from radalign.v1 import alignment_pb2  # noqa: E402
    return alignment_pb2


def main():
    global ARGS, SERVER, PB
    parser = argparse.ArgumentParser()
    for flag in ("--server", "--vectors", "--proto", "--doc"):
        parser.add_argument(flag, required=True)
    ARGS, rest = parser.parse_known_args()
    with tempfile.TemporaryDirectory(prefix="radalign_bad_input_") as out_dir:
        PB = generate_module(out_dir)
        SERVER = RawServer(ARGS.server, "--max-message-bytes", str(MAX_MESSAGE_BYTES))
        run_tests(SERVER, [sys.argv[0], *rest])


if __name__ == "__main__":
    main()
