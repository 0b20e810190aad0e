#!/usr/bin/env python3
"""Tests of the load benchmark's tools: the Python peer service, the gRPC framer and the soak.

usage: bench_tools_test.py GRPC_FRAME_BINARY VECTORS_DIR

The peer is started on a free loopback port and must reach every shared vector's expected.biasRad
(the closed-form optimum) as radalign must, refuse bad requests, and stop on SIGTERM. The framer's
output is read back with bench/load.py's protobuf reader and compared with the JSON it came from.
bench/soak.py runs for a few seconds against the build's radalign-server (the framer's build
directory); its counts must add up and agree with the server's, and its verdict is tested on
synthetic series.
"""
import csv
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
import mixed_load  # noqa: E402
import soak  # noqa: E402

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


def rows(rss_mb, p99_ms, interval_s=5.0, sent=100):
    """A synthetic soak series, one row per interval."""
    return [{"t_s": (i + 1) * interval_s, "interval_s": interval_s, "rss_mb": r, "p99_ms": p,
             "sent": sent} for i, (r, p) in enumerate(zip(rss_mb, p99_ms))]


class SoakVerdictTest(unittest.TestCase):
    OK = {"fit/grpc/OK": 500, "fit/http/429": 20, "simulate/http/200": 30,
          "simulate/grpc/RESOURCE_EXHAUSTED": 9}

    def judge(self, series, totals=None, rate=None):
        return soak.verdict(series, totals or self.OK, deadline_s=10.0, warmup_s=10.0,
                            duration_s=series[-1]["t_s"], rate=rate)

    def test_a_flat_run_passes(self):
        # The warm-up's growth (40 MB) is not judged; 95..105 MB stays in the band.
        series = rows([40, 60] + [100, 95, 105, 100, 98, 102], [900, 800] + [500] * 6)
        self.assertEqual(self.judge(series, rate=20.0), [])

    def test_rss_out_of_the_band_fails(self):
        series = rows([40, 60] + [100, 100, 100, 100, 100, 112], [500] * 8)
        problems = self.judge(series)
        self.assertEqual(len(problems), 1, problems)
        self.assertIn("RSS left", problems[0])
        self.assertIn("1 of 6 samples", problems[0])

    def test_rss_creeping_up_fails(self):
        series = rows([100 + 4 * i for i in range(12)], [500] * 12)
        self.assertTrue(any("RSS left" in p for p in self.judge(series)))

    def test_an_error_fails_and_a_refusal_does_not(self):
        series = rows([100] * 6, [500] * 6)
        problems = self.judge(series, dict(self.OK, **{"fit/http/504": 1}))
        self.assertEqual(problems, ["answers other than OK/200 and RESOURCE_EXHAUSTED/429: "
                                    "{'fit/http/504': 1}"])

    def test_p99_past_the_deadline_fails(self):
        series = rows([100] * 6, [500, 500, 500, 10500, 500, 500])
        problems = self.judge(series)
        self.assertEqual(len(problems), 1, problems)
        self.assertIn("p99 over the 10.0 s deadline in 1 intervals", problems[0])

    def test_p99_trending_up_fails(self):
        series = rows([100] * 11, [100] * 2 + [1000, 1100, 1200, 2000, 2200, 2400, 3000, 3200,
                                                 3400])
        problems = self.judge(series)
        self.assertEqual(len(problems), 1, problems)
        self.assertIn("p99 trends up: median 1100 ms", problems[0])

    def test_a_generator_behind_its_schedule_fails(self):
        problems = self.judge(rows([100] * 6, [500] * 6, sent=90), rate=20.0)
        self.assertEqual(problems, ["the generator offered 18.0/s of the 20.0/s asked"])

    def test_server_code_names(self):
        self.assertEqual(soak.grpc_code_name("ResourceExhausted"), "RESOURCE_EXHAUSTED")
        self.assertEqual(soak.grpc_code_name("DeadlineExceeded"), "DEADLINE_EXCEEDED")
        self.assertEqual(soak.grpc_code_name("OK"), "OK")


class SoakSmokeTest(unittest.TestCase):
    """A few seconds of bench/soak.py at twice the capacity it measures."""

    def test_counts_add_up(self):
        build = pathlib.Path(FRAMER).resolve().parent.parent
        with tempfile.TemporaryDirectory() as tmp:
            out = pathlib.Path(tmp)
            run = subprocess.run(
                ["/usr/bin/python3", str(BENCH / "soak.py"), "--build", str(build), "--out",
                 str(out), "--duration", "4", "--capacity-s", "3", "--interval", "1",
                 "--warmup-s", "1", "--concurrency", "8", "--generator-cgroup", ""],
                capture_output=True, text=True, timeout=300)
            # The verdict may fail on a busy machine in 4 s; the figures must still be whole.
            self.assertIn(run.returncode, (0, 1), run.stderr)
            report = json.loads((out / "soak.json").read_text())
            with open(out / "soak.csv", newline="") as f:
                table = list(csv.DictReader(f))
            png = (out / "soak.png").read_bytes()
        self.assertIn("problems", report, run.stderr)  # the run got to its verdict
        totals, series = report["totals"], report["series"]
        self.assertEqual(sum(totals.values()), report["sent"])
        self.assertEqual(sum(r["sent"] for r in series), report["sent"])
        self.assertEqual(sum(sum(r["answers"].values()) for r in series), report["sent"])
        self.assertEqual(report["client_answers"], report["server_answers"])
        self.assertEqual({k.rsplit("/", 1)[0] for k in totals},
                         {"fit/grpc", "fit/http", "simulate/grpc", "simulate/http"})
        self.assertTrue(set(k.rsplit("/", 1)[1] for k in totals)
                        <= mixed_load.ADMITTED | mixed_load.REFUSED, totals)
        self.assertGreater(report["capacity"]["admitted_per_s"], 0)
        self.assertAlmostEqual(report["rate"], 2 * report["capacity"]["admitted_per_s"])
        self.assertGreaterEqual(len(series), 4)
        self.assertTrue(all(r["rss_mb"] > 1 for r in series))
        self.assertEqual(len(table), len(series))
        self.assertEqual(float(table[0]["rss_mb"]), float(f"{series[0]['rss_mb']:.6g}"))
        self.assertEqual(png[:8], b"\x89PNG\r\n\x1a\n")
        self.assertGreater(len(png), 10_000)


if __name__ == "__main__":
    FRAMER, VECTORS_DIR = sys.argv[1], pathlib.Path(sys.argv[2])
    unittest.main(argv=sys.argv[:1])
