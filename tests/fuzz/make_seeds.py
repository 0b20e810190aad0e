#!/usr/bin/env python3
"""Writes the fuzz harnesses' seed inputs into tests/fuzz/corpus/ (run once; bench/fuzz.sh adds what
fuzzing finds). The Fit seeds are fit_noiseless.json cut to 40 samples per track, under the harness's
sample cap, with the paper's, an extended, a maximum-likelihood and a closed-form option set; the
Simulate seeds are a small paper scenario and an extended one. The proto seeds are the same messages
in binary.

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


if __name__ == "__main__":
    main()
