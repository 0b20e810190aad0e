#!/usr/bin/env python3
"""Writes the fuzz harnesses' seed inputs into tests/fuzz/corpus/ (run once; bench/fuzz.sh adds what
fuzzing finds). The Fit seeds are fit_noiseless.json cut to 40 samples per track, under the harness's
sample cap, with the paper's, an extended, a maximum-likelihood and a closed-form option set; the
Simulate seeds are a small paper scenario and an extended one. The proto seeds are the same messages
in binary. The HTTP seeds are whole connections (http_request_fuzz.cc: a settings byte, then the
bytes sent): each route, the framings RFC 9112 allows and those the server refuses, pipelined
requests, Expect: 100-continue, grpc-timeout and bearer tokens, with a Fit cut to 10 samples per
track so that it stays under the harness's 16 KiB body limit.

    /usr/bin/python3 tests/fuzz/make_seeds.py VECTORS_DIR
"""
import copy
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
CORPUS = ROOT / "tests" / "fuzz" / "corpus"
NOISE = {"sigmaRangeM": 50, "sigmaSinPhiB": 0.002, "sigmaSinPhiH": 0.002}


def cases(vectors):
    fit = json.loads((vectors / "fit_noiseless.json").read_text())["request"]
    for track in fit["tracks"]:
        for key, column in track.items():
            if isinstance(column, list):
                track[key] = column[:40]

    def with_options(**options):
        request = copy.deepcopy(fit)
        request["options"] = options
        return request

    simulate = {"nominal": {"betaARad": 0.5236, "epsilonARad": 0.2618},
                "trueBias": {"epsilonRad": 5e-4, "tauRad": -2e-4, "betaARad": -2e-3},
                "randomTargets": 2, "durationS": 10, "rateHz": 5, "seed": 3, "monteCarloRuns": 2,
                "reportTimesS": [5, 10], "includeTracks": True, "fit": {"solver": "NELDER_MEAD"}}
    extended = copy.deepcopy(simulate)
    extended.update({"fit": {"parameters": ["EPSILON", "TAU", "BETA_A", "RANGE_BIAS"],
                             "solver": "LEVENBERG_MARQUARDT", "input": "RAW", "noise": NOISE},
                     "trueRangeBiasM": 30, "smoother": "RTS_SMOOTHER", "outlierFraction": 0.05})
    residuals = with_options(parameters=["EPSILON", "TAU", "BETA_A", "RANGE_BIAS"],
                             solver="LEVENBERG_MARQUARDT", loss="HUBER")
    residuals["includeResiduals"] = True
    return {
        "fit_paper": ("FitRequest", fit),
        "fit_extended_huber": ("FitRequest", residuals),
        "fit_ml_time_bias": ("FitRequest", with_options(
            parameters=["EPSILON", "TAU", "BETA_A", "TIME_BIAS"], noise=NOISE)),
        "fit_closed_form_site": ("FitRequest", with_options(
            parameters=["EPSILON", "TAU", "BETA_A", "RANGE_GAIN", "SITE_NORTH", "SITE_UP",
                        "SITE_EAST"], solver="CLOSED_FORM")),
        "simulate_paper": ("SimulateRequest", simulate),
        "simulate_extended": ("SimulateRequest", extended),
    }


# http_request_fuzz.cc's settings byte: the read size in bits 0-1, then its Settings flags.
READ_1, READ_7, READ_300 = 1, 2, 3
NOT_READY, DRAINING, TOKENS, METRICS_LISTENER, API_LISTENER, FEW_BODY_BYTES = (
    1 << 2, 1 << 3, 1 << 4, 1 << 5, 1 << 6, 1 << 7)


def http_cases(fit, simulate):
    def request(method, target, body=None, headers=(), chunked=False, version="1.1", host=True):
        lines = [f"{method} {target} HTTP/{version}"] + (["Host: radalign"] if host else [])
        lines += list(headers)
        if body is None:
            return ("\r\n".join(lines) + "\r\n\r\n").encode()
        if not chunked:
            return ("\r\n".join(lines + [f"Content-Length: {len(body)}"]) + "\r\n\r\n").encode() + body
        head = ("\r\n".join(lines + ["Transfer-Encoding: chunked"]) + "\r\n\r\n").encode()
        chunks = [body[i:i + 700] for i in range(0, len(body), 700)]
        return head + b"".join(b"%x\r\n%s\r\n" % (len(c), c) for c in chunks) + b"0\r\n\r\n"

    json_type = ["Content-Type: application/json"]
    fit_body = json.dumps(fit, separators=(",", ":")).encode()
    sim_body = json.dumps(simulate, separators=(",", ":")).encode()
    fit = request("POST", "/v1/alignment:fit", fit_body, json_type)
    sim = request("POST", "/v1/scenarios:simulate", sim_body, json_type)
    healthz = request("GET", "/healthz")
    bearer = ["Authorization: Bearer fuzz-token"] + json_type
    return {
        "probes_pipelined": (0, healthz + request("HEAD", "/readyz") + request("GET", "/metrics")),
        "fit": (0, fit),
        "fit_read_by_7": (READ_7, fit),
        "fit_chunked_continue": (READ_300, request("POST", "/v1/alignment:fit", fit_body,
                                                   json_type + ["Expect: 100-continue"], True)),
        "simulate_chunked": (0, request("POST", "/v1/scenarios:simulate", sim_body, json_type,
                                        True)),
        "pipelined_fit_simulate": (0, healthz + fit + sim + request("GET", "/readyz?x=1")),
        "simulate_deadline": (0, request("POST", "/v1/scenarios:simulate", sim_body,
                                         json_type + ["grpc-timeout: 1n"])),
        "simulate_bad_timeout": (0, request("POST", "/v1/scenarios:simulate", sim_body,
                                            json_type + ["grpc-timeout: 12x"])),
        "token": (TOKENS, request("POST", "/v1/scenarios:simulate", sim_body, bearer) +
                  request("POST", "/v1/scenarios:simulate", sim_body, json_type)),
        "not_ready": (NOT_READY, request("GET", "/readyz") + fit),
        "draining": (DRAINING, healthz + healthz),
        "metrics_listener": (METRICS_LISTENER, request("GET", "/metrics") + fit),
        "api_listener": (API_LISTENER, request("GET", "/metrics")),
        "bodies_in_flight": (FEW_BODY_BYTES, fit),
        "http10": (READ_1, request("GET", "/healthz", version="1.0", host=False,
                                   headers=["Connection: keep-alive"]) + healthz),
        "refusals": (0, request("GET", "/nowhere") + request("PUT", "/healthz") +
                     request("POST", "/v1/alignment:fit", b"{}", ["Content-Type: text/plain"])),
        "bad_json": (0, request("POST", "/v1/alignment:fit", b'{"tracks":[{"rangeM":[1,]}]}',
                                json_type)),
        "too_large": (0, request("POST", "/v1/alignment:fit", None,
                                 json_type + ["Content-Length: 100000"]) + b"{}"),
        "smuggling": (0, request("POST", "/v1/alignment:fit", b"{}",
                                 json_type + ["Transfer-Encoding: chunked"])),
        "gzip_chunked": (0, request("POST", "/v1/alignment:fit", None,
                                    json_type + ["Transfer-Encoding: gzip, chunked"])),
        "bad_chunk": (0, request("POST", "/v1/alignment:fit", None,
                                 json_type + ["Transfer-Encoding: chunked"]) + b"zz\r\n{}\r\n"),
        "no_host": (0, request("GET", "/healthz", host=False)),
        "long_target": (0, request("GET", "/" + "a" * 17000)),
        "not_http": (0, b"\x16\x03\x01\x00\xa5\x01\x00\x00\xa1\x03\x03" + bytes(range(64))),
        "partial_body": (0, request("POST", "/v1/alignment:fit", None,
                                    json_type + ["Content-Length: 50"]) + b'{"tracks":'),
    }


def main():
    vectors = pathlib.Path(sys.argv[1])
    with tempfile.TemporaryDirectory() as out:
        subprocess.run(["protoc", f"--python_out={out}", f"-I{ROOT / 'proto'}",
                        str(ROOT / "proto/radalign/v1/alignment.proto")], check=True)
        sys.path.insert(0, out)
        from google.protobuf import json_format
        from radalign.v1 import alignment_pb2 as pb
        for name, (kind, request) in cases(vectors).items():
            (CORPUS / "json_request" / f"{name}.json").write_text(
                json.dumps(request, separators=(",", ":")))
            message = json_format.ParseDict(request, getattr(pb, kind)())
            (CORPUS / "proto_request" / f"{name}.bin").write_bytes(message.SerializeToString())
    bad = {"empty_object": "{}",
           "bad_sample": '{"tracks":[{"rangeM":[-1],"sinPhiB":[2],"sinPhiH":[0],'
                         '"refNorthM":[1],"refUpM":[1],"refEastM":[1]}]}',
           "huge_number": '{"nominal":{"tauRad":1e400}}'}
    for name, text in bad.items():
        (CORPUS / "json_request" / f"{name}.json").write_text(text)
    small_fit = json.loads((vectors / "fit_noiseless.json").read_text())["request"]
    for track in small_fit["tracks"]:
        for key, column in track.items():
            if isinstance(column, list):
                track[key] = column[:10]
    (CORPUS / "http_request").mkdir(exist_ok=True)
    for name, (settings, data) in http_cases(small_fit, cases(vectors)["simulate_paper"][1]).items():
        (CORPUS / "http_request" / f"{name}.http").write_bytes(bytes([settings]) + data)


if __name__ == "__main__":
    main()
