#!/usr/bin/env python3
"""Tests of the load benchmark's tools: the Python peer service and the gRPC framer.

usage: bench_tools_test.py GRPC_FRAME_BINARY VECTORS_DIR

The peer is started on a free loopback port and must reach every shared vector's expected.biasRad
(the closed-form optimum) as radalign must, refuse bad requests, and stop on SIGTERM. The framer's
output is read back with bench/load.py's protobuf reader and compared with the JSON it came from.
"""
import json
import math
import pathlib
import struct
import subprocess
import sys
import tempfile
import unittest
import urllib.error
import urllib.request

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import load  # noqa: E402

FRAMER = ""
VECTORS_DIR = pathlib.Path()
ARCSEC_PER_RAD = 648000.0 / math.pi
NOISY_TOL_ARCSEC = 1e-2  # vectors/README.md, Nelder-Mead
BENCH = pathlib.Path(__file__).resolve().parent


# The real-reference vectors use names the schema gains with issue 13; the peer reads neither.
REAL_REFERENCE_VECTORS = ("fit_geodetic_reference.json", "fit_reference_radar.json")


def vectors():
    return sorted(f for f in VECTORS_DIR.glob("fit_*.json") if f.name not in REAL_REFERENCE_VECTORS)


class PeerServiceTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.proc, addrs = load.start(["/usr/bin/python3", str(BENCH / "peer_service.py")],
                                     pathlib.Path(cls.tmp.name) / "peer.log", ["http"])
        cls.addr = addrs["http"]

    @classmethod
    def tearDownClass(cls):
        load.stop(cls.proc)
        cls.tmp.cleanup()

    def post(self, path, body):
        request = urllib.request.Request(f"http://{self.addr}{path}", data=body, method="POST",
                                         headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=60) as response:
                return response.status, json.loads(response.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    def test_reaches_every_vectors_optimum(self):
        self.assertTrue(vectors())
        for path in vectors():
            case = json.loads(path.read_text())
            status, reply = self.post(load.FIT_PATH, json.dumps(case["request"]).encode())
            self.assertEqual(status, 200, reply)
            e = case["expected"]["biasRad"]
            expected = [e["epsilonRad"], e["tauRad"], e["betaARad"]]
            worst = max(abs(a - b) for a, b in zip(load.bias_of(reply), expected))
            self.assertLess(worst * ARCSEC_PER_RAD, NOISY_TOL_ARCSEC, path.name)
            self.assertEqual(reply["samples"], case["expected"]["samples"], path.name)

    def test_refuses_bad_requests(self):
        self.assertEqual(self.post(load.FIT_PATH, b"{not json")[0], 400)
        self.assertEqual(self.post(load.FIT_PATH, b'{"tracks": [{"rangeM": [1]}]}')[0], 400)
        self.assertEqual(self.post("/v1/nowhere", b"{}")[0], 404)


class GrpcFrameTest(unittest.TestCase):
    def test_frame_holds_the_request(self):
        case = json.loads((VECTORS_DIR / "fit_noisy_raw.json").read_text())
        with tempfile.TemporaryDirectory() as tmp:
            source = pathlib.Path(tmp) / "request.json"
            source.write_text(json.dumps(case["request"]))
            frame = pathlib.Path(tmp) / "request.grpc"
            subprocess.run([FRAMER, str(source), str(frame)], check=True, capture_output=True)
            data = frame.read_bytes()
        self.assertEqual(data[0], 0)  # not compressed
        self.assertEqual(int.from_bytes(data[1:5], "big"), len(data) - 5)
        request = load.protobuf_fields(data[5:])
        nominal = load.protobuf_fields(request[1][0])  # FitRequest.nominal
        self.assertEqual(nominal[3][0], case["request"]["nominal"]["betaARad"])
        tracks = request[2]  # FitRequest.tracks
        self.assertEqual(len(tracks), len(case["request"]["tracks"]))
        first = load.protobuf_fields(tracks[0])
        self.assertEqual(first[1][0].decode(), case["request"]["tracks"][0]["targetId"])
        # range_m (3) is packed: 8 bytes a sample, the same doubles as in the JSON.
        ranges = case["request"]["tracks"][0]["rangeM"]
        self.assertEqual(len(first[3][0]), 8 * len(ranges))
        self.assertEqual(struct.unpack_from("<d", first[3][0], 8)[0], ranges[1])

    def test_refuses_what_the_server_refuses(self):
        with tempfile.TemporaryDirectory() as tmp:
            source = pathlib.Path(tmp) / "bad.json"
            source.write_text('{"tracks": [{"bogus": 1}]}')
            run = subprocess.run([FRAMER, str(source), str(pathlib.Path(tmp) / "out.grpc")],
                                 capture_output=True, text=True)
        self.assertEqual(run.returncode, 1)
        self.assertIn("bogus", run.stderr)


if __name__ == "__main__":
    FRAMER, VECTORS_DIR = sys.argv[1], pathlib.Path(sys.argv[2])
    unittest.main(argv=sys.argv[:1])
