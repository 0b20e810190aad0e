#!/usr/bin/env python3
"""End-to-end tests of the `radalign` command line, standard library only: the computation
in-process (--local), and how the remote transports fail without a server (tests/e2e runs them
against a real one).

usage: cli_test.py RADALIGN_BINARY VECTORS_DIR
"""
import csv
import glob
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import unittest

BINARY = ""
VECTORS_DIR = ""

ARCSEC_PER_RAD = 648000.0 / math.pi
NOISELESS_TOL_ARCSEC = 1e-3  # vectors/README.md
NOISY_TOL_ARCSEC = 1e-2
PAPER_BIAS_ARCSEC = (100.152, -50.565, -415.685)  # ALIGNMENT.md
# The real-reference vectors use the names of issue 13 (a WGS-84 site, references on their own clock,
# another radar), which the schema does not have yet: until then they are refused, naming the field.
REAL_REFERENCE_VECTORS = ("fit_geodetic_reference.json", "fit_reference_radar.json")
FIG4_COLUMNS = [
    "time_s", "samples", "rms_eps_arcsec", "rms_tau_arcsec", "rms_beta_arcsec",
    "mean_eps_arcsec", "mean_tau_arcsec", "mean_beta_arcsec",
    "crlb_eps_arcsec", "crlb_tau_arcsec", "crlb_beta_arcsec",
    # added by the uncertainty issue, at the end so that readers by position keep working
    "reported_eps_arcsec", "reported_tau_arcsec", "reported_beta_arcsec",
    "coverage1_eps", "coverage1_tau", "coverage1_beta",
    "coverage2_eps", "coverage2_tau", "coverage2_beta",
]
FIG3_COLUMNS = ["target_id", "kind", "time_s", "range_m", "sin_phi_b", "sin_phi_h"]
TIMEOUT_S = 300


def run(*args, stdin=None, env=None):
    return subprocess.run([BINARY, *args], input=stdin, capture_output=True, text=True,
                          timeout=TIMEOUT_S, check=False, env=env)


def closed_port():
    """A loopback port that nothing listens on (just released by the kernel)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load_vector(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


class CliTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory(prefix="radalign_cli_")
        self.addCleanup(self.tmp.cleanup)

    def write(self, name, obj):
        path = os.path.join(self.tmp.name, name)
        with open(path, "w", encoding="utf-8") as f:
            if isinstance(obj, str):
                f.write(obj)
            else:
                json.dump(obj, f)
        return path

    def assert_bad_input(self, result, *fragments):
        """Exit 2 and exactly one stderr line 'radalign: ...' containing every fragment."""
        self.assertEqual(result.returncode, 2, result.stderr)
        lines = result.stderr.splitlines()
        self.assertEqual(len(lines), 1, f"expected one line, got {lines!r}")
        self.assertTrue(lines[0].startswith("radalign: "), lines[0])
        for fragment in fragments:
            self.assertIn(fragment, lines[0])
        self.assertEqual(result.stdout, "")

    def noiseless_request(self):
        return load_vector(os.path.join(VECTORS_DIR, "fit_noiseless.json"))["request"]

    # --- help ---------------------------------------------------------------------------------

    def test_help_exits_zero(self):
        for args in (["--help"], ["-h"], ["fit", "--help"], ["simulate", "--help"],
                     ["simulate", "-h"], ["health", "--help"]):
            result = run(*args)
            self.assertEqual(result.returncode, 0, args)
            self.assertTrue(result.stdout.startswith("usage: radalign"), args)

    def test_no_command_is_a_usage_error(self):
        self.assert_bad_input(run(), "no command")
        self.assert_bad_input(run("align"), "unknown command 'align'")

    # --- fit ------------------------------------------------------------------------------------

    def test_real_reference_vectors_are_refused_by_name_until_the_schema_has_them(self):
        for name in REAL_REFERENCE_VECTORS:
            with self.subTest(vector=name):
                case = load_vector(os.path.join(VECTORS_DIR, name))
                request = self.write("request.json", case["request"])
                self.assert_bad_input(run("fit", "--local", request), "site: unknown field")

    def test_fit_reaches_the_vectors_bias(self):
        files = sorted(f for f in glob.glob(os.path.join(VECTORS_DIR, "fit_*.json"))
                       if os.path.basename(f) not in REAL_REFERENCE_VECTORS)
        self.assertGreaterEqual(len(files), 2, VECTORS_DIR)
        for path in files:
            with self.subTest(vector=os.path.basename(path)):
                case = load_vector(path)
                request = self.write("request.json", case["request"])
                result = run("fit", "--local", request)
                self.assertEqual(result.returncode, 0, result.stderr)
                response = json.loads(result.stdout)
                expected = case["expected"]
                tol = NOISELESS_TOL_ARCSEC if "noiseless" in path else NOISY_TOL_ARCSEC
                for key in ("epsilonRad", "tauRad", "betaARad"):
                    error_arcsec = abs(response["bias"].get(key, 0.0)
                                       - expected["biasRad"][key]) * ARCSEC_PER_RAD
                    self.assertLess(error_arcsec, tol, key)
                self.assertEqual(response["samples"], expected["samples"])

    def test_fit_reads_stdin_and_prints_a_table(self):
        text = json.dumps(self.noiseless_request())
        result = run("fit", "--local", "--format", "table", "-", stdin=text)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertIn("beta_a", result.stdout)
        self.assertIn("-415.685", result.stdout)  # the bias in arcseconds
        self.assertIn("29.88", result.stdout)  # corrected beta_a in degrees
        self.assertIn("condition number", result.stdout)

    def test_fit_table_prints_plus_minus_only_with_a_stddev_and_the_method(self):
        """Smoothed tracks by an undeclared smoother have no stddev: no ± and no stddev column,
        the method "none" and the warning; raw plots have the sandwich's."""
        request = load_vector(os.path.join(VECTORS_DIR, "fit_noisy_raw.json"))["request"]
        smoothed = run("fit", "--local", "--format", "table", self.write("smoothed.json", request))
        self.assertEqual(smoothed.returncode, 0, smoothed.stderr)
        self.assertNotIn("±", smoothed.stdout)
        self.assertNotIn("stddev", smoothed.stdout.splitlines()[1])  # the table's header
        self.assertIn("\nuncertainty: none (see warnings)\n", smoothed.stdout)
        self.assertIn("\nWarning: bias_stddev: not reported: the tracks are smoothed",
                      smoothed.stdout)

        request["options"] = {"input": "RAW"}
        raw = run("fit", "--local", "--format", "table", self.write("raw.json", request))
        self.assertEqual(raw.returncode, 0, raw.stderr)
        response = json.loads(run("fit", "--local", self.write("raw.json", request)).stdout)
        self.assertEqual(response["uncertainty"], "SANDWICH")
        rows = {line.split()[0]: line.split() for line in raw.stdout.splitlines()
                if "±" in line}
        self.assertEqual(sorted(rows), ["beta_a", "epsilon", "tau"])
        self.assertAlmostEqual(float(rows["tau"][3]),
                               response["biasStddev"]["tauRad"] * ARCSEC_PER_RAD, places=3)
        self.assertIn("\nuncertainty: SANDWICH\n", raw.stdout)
        self.assertNotIn("Warning", raw.stdout)

    def test_bad_requests_exit_2_naming_the_field(self):
        negative = self.noiseless_request()
        negative["tracks"][0]["rangeM"][3] = -1
        missing = self.noiseless_request()
        del missing["tracks"][1]["sinPhiB"][5]
        unknown = self.noiseless_request()
        unknown["tracks"][2]["rangeMeters"] = []
        cases = [
            (negative, ["tracks[0].range_m[3]: must be > 0"]),
            (missing, ["tracks[1].sin_phi_b: length 299, expected 300 (time_s)"]),
            (unknown, ["tracks[2].rangeMeters"]),
            ('{"tracks": [', ["invalid JSON"]),
            ('{"options": {"solver": "SIMPLEX"}}', ["options.solver", "SIMPLEX"]),
        ]
        for request, fragments in cases:
            with self.subTest(fragments=fragments):
                self.assert_bad_input(run("fit", "--local", self.write("bad.json", request)),
                                      *fragments)

    def test_unreadable_file_and_bad_flags_exit_2(self):
        missing = os.path.join(self.tmp.name, "no-such-request.json")
        self.assert_bad_input(run("fit", missing), missing)
        self.assert_bad_input(run("fit", "--frobnicate"), "--frobnicate")
        self.assert_bad_input(run("fit", "--format", "xml", missing), "--format")
        self.assert_bad_input(run("simulate", "--runs", "many", "--paper"), "--runs")
        self.assert_bad_input(run("simulate", "--paper", missing), "--paper")

    # --- remote transports without a server -----------------------------------------------------

    def assert_failure(self, result, *fragments):
        """Exit 1 (not the caller's fault) and one stderr line containing every fragment."""
        self.assertEqual(result.returncode, 1, result.stderr)
        lines = result.stderr.splitlines()
        self.assertEqual(len(lines), 1, f"expected one line, got {lines!r}")
        for fragment in fragments:
            self.assertIn(fragment, lines[0])
        self.assertEqual(result.stdout, "")

    def test_default_transport_is_grpc_at_radalign_address(self):
        request = self.write("request.json", self.noiseless_request())
        address = f"127.0.0.1:{closed_port()}"
        env = dict(os.environ, RADALIGN_ADDRESS=address)
        self.assert_failure(run("fit", request, env=env), f"--grpc {address}", "UNAVAILABLE")
        simulate = self.write("simulate.json",
                              run("simulate", "--paper", "--runs", "2", "--print-request").stdout)
        self.assert_failure(run("simulate", simulate, env=env), f"--grpc {address}", "UNAVAILABLE")
        self.assert_failure(run("health", env=env), f"--grpc {address}", "UNAVAILABLE")
        # Without RADALIGN_ADDRESS the documented default address.
        env.pop("RADALIGN_ADDRESS")
        result = run("fit", "--deadline-s", "5", request, env=env)
        if result.returncode == 0:  # a server really listens there
            self.assertIn("bias", json.loads(result.stdout))
        else:
            self.assertIn("--grpc 127.0.0.1:50051", result.stderr)

    def test_unreachable_servers_exit_1(self):
        request = self.write("request.json", self.noiseless_request())
        port = closed_port()
        self.assert_failure(run("fit", "--grpc", f"127.0.0.1:{port}", request), "UNAVAILABLE")
        url = f"http://127.0.0.1:{port}"
        self.assert_failure(run("fit", "--http", url, request), f"--http {url}", "connect")
        self.assert_failure(run("health", "--http", url), "connect")
        self.assert_failure(run("health", "--grpc", f"127.0.0.1:{port}"), "UNAVAILABLE")

    def test_deadline_ends_a_call_that_gets_no_answer(self):
        request = self.write("request.json", self.noiseless_request())
        with socket.socket() as silent:  # accepts connections (kernel backlog), never answers
            silent.bind(("127.0.0.1", 0))
            silent.listen(8)
            port = silent.getsockname()[1]
            for transport in (["--grpc", f"127.0.0.1:{port}"],
                              ["--http", f"http://127.0.0.1:{port}"]):
                with self.subTest(transport=transport[0]):
                    result = subprocess.run([BINARY, "fit", *transport, "--deadline-s", "0.3",
                                             request], capture_output=True, text=True,
                                            timeout=30, check=False)
                    self.assert_failure(result, "DEADLINE_EXCEEDED", "--deadline-s 0.3")

    def test_bad_transport_flags_exit_2(self):
        request = self.write("request.json", self.noiseless_request())
        self.assert_bad_input(run("fit", "--http", "ftp://127.0.0.1:8443", request),
                              "--http", "expected an http:// or https:// URL")
        self.assert_bad_input(run("fit", "--tls-cert", request, request),
                              "--tls-cert and --tls-key: give both or neither")
        self.assert_bad_input(run("fit", "--tls-ca", "/nonexistent/ca.pem", request),
                              "--tls-ca: cannot read '/nonexistent/ca.pem'")
        self.assert_bad_input(run("fit", "--token-file", "/nonexistent/token", request),
                              "--token-file: cannot read")
        self.assert_bad_input(run("fit", "--http", "http://127.0.0.1:1", "--tls-ca", request,
                                  request), "--tls-ca: the --http URL is not https://")
        self.assert_bad_input(run("fit", "--http", "http://127.0.0.1:99999", request),
                              "--http", "port '99999'")
        self.assert_bad_input(run("fit", "--grpc", "", request), "--grpc: empty address")
        self.assert_bad_input(run("fit", "--deadline-s", "soon", request), "--deadline-s")
        self.assert_bad_input(run("fit", "--deadline-s", "-1", request), "--deadline-s")
        self.assert_bad_input(run("health", "--local"), "--local", "health checks a server")
        self.assert_bad_input(run("health", request), "health takes no FILE")
        self.assert_bad_input(run("health", "--format", "json"), "--format")

    # --- simulate -------------------------------------------------------------------------------

    def test_paper_scenario_writes_the_figures(self):
        out_dir = os.path.join(self.tmp.name, "figures", "paper")  # created by --csv
        result = run("simulate", "--local", "--paper", "--runs", "20", "--csv", out_dir,
                     "--format", "json")
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertEqual(result.stderr, "")  # no progress line: stderr is not a terminal
        response = json.loads(result.stdout)
        self.assertEqual(response["monteCarloRuns"], 20)
        self.assertEqual(len(response["rmsVsTime"]), 20)

        with open(os.path.join(out_dir, "fig4.csv"), newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        self.assertEqual(rows[0], FIG4_COLUMNS)
        self.assertEqual(len(rows) - 1, 20)
        times = [float(r[0]) for r in rows[1:]]
        self.assertEqual(times, [5.0 * k for k in range(1, 21)])
        last = dict(zip(FIG4_COLUMNS, map(float, rows[-1])))
        rms = [last["rms_eps_arcsec"], last["rms_tau_arcsec"], last["rms_beta_arcsec"]]
        self.assertTrue(all(math.isfinite(x) and x > 0 for x in rms), rms)
        misalignment = math.hypot(*PAPER_BIAS_ARCSEC)
        # The paper's floor: alignment at least halves the misalignment.
        self.assertLess(math.hypot(*rms), misalignment / 2, rms)
        # The runs declare their forward filter: every fit reports a stddev, of the RMS's size.
        for key in ("eps", "tau", "beta"):
            ratio = last[f"reported_{key}_arcsec"] / last[f"rms_{key}_arcsec"]
            self.assertTrue(0.5 < ratio < 2.0, (key, ratio))
            self.assertTrue(0.0 < last[f"coverage1_{key}"] <= last[f"coverage2_{key}"] <= 1.0)

        with open(os.path.join(out_dir, "fig3.csv"), newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        self.assertEqual(rows[0], FIG3_COLUMNS)
        self.assertEqual({r[1] for r in rows[1:]}, {"true", "measured", "smoothed"})
        self.assertEqual({r[0] for r in rows[1:]}, {"T1", "T2", "T3", "T4"})
        self.assertTrue(all(float(r[3]) > 0 for r in rows[1:]))

    def test_paper_alone_prints_the_table_and_writes_the_csv(self):
        result = subprocess.run([BINARY, "simulate", "--local", "--paper", "--runs", "4"],
                                capture_output=True, text=True, timeout=TIMEOUT_S, check=False,
                                cwd=self.tmp.name)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertIn("True misalignment", result.stdout)
        self.assertIn("wrote radalign-paper/fig4.csv", result.stderr)
        for name in ("fig3.csv", "fig4.csv"):
            self.assertTrue(os.path.isfile(os.path.join(self.tmp.name, "radalign-paper", name)))

    def test_simulate_table_and_csv_together(self):
        out_dir = os.path.join(self.tmp.name, "csv")
        result = run("simulate", "--local", "--paper", "--runs", "3", "--threads", "1",
                     "--csv", out_dir, "--format", "table")
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertIn("True misalignment", result.stdout)
        self.assertIn("-415.685", result.stdout)
        self.assertIn("crlb_eps", result.stdout)
        self.assertIn("rep_eps", result.stdout)  # the mean reported stddev beside RMS and CRLB
        # 4 lines and 20 report times, then the coverage's 2 lines and 20 report times.
        self.assertEqual(len(result.stdout.strip().splitlines()), 4 + 20 + 2 + 20)
        self.assertIn("Coverage of the reported stddev", result.stdout)
        self.assertTrue(os.path.isfile(os.path.join(out_dir, "fig4.csv")))

    def test_printed_request_reruns_as_the_paper(self):
        printed = run("simulate", "--paper", "--runs", "5", "--print-request")
        self.assertEqual(printed.returncode, 0, printed.stderr)
        request = json.loads(printed.stdout)
        self.assertEqual(request["monteCarloRuns"], 5)
        self.assertEqual(len(request["reportTimesS"]), 20)
        path = self.write("paper.json", printed.stdout)
        from_file = run("simulate", "--local", path)
        from_paper = run("simulate", "--local", "--paper", "--runs", "5", "--format", "json")
        self.assertEqual(from_file.returncode, 0, from_file.stderr)
        self.assertEqual(from_paper.returncode, 0, from_paper.stderr)
        self.assertEqual(from_file.stdout, from_paper.stdout)

    def test_bad_simulate_request_exits_2(self):
        request = json.loads(run("simulate", "--paper", "--print-request").stdout)
        request["reportTimesS"][3] = 250
        self.assert_bad_input(run("simulate", "--local", self.write("sim.json", request)),
                              "report_times_s[3]", "after the end")
        self.assert_bad_input(run("simulate", "--local", "--runs", "1000000", "--paper"),
                              "monte_carlo_runs")

    # --- extended model -----------------------------------------------------------------------

    def extended_simulate_request(self):
        """Raw plots of the paper's preset for 10 s, a sensor with range bias and gain, and an
        ML fit of the angles, range bias and range gain."""
        request = json.loads(run("simulate", "--paper", "--runs", "3", "--print-request").stdout)
        request.update(durationS=10, reportTimesS=[10], includeTracks=False,
                       trueRangeBiasM=40, trueRangeGain=3e-4)
        request["fit"] = {"input": "RAW", "solver": "LEVENBERG_MARQUARDT",
                          "parameters": ["EPSILON", "TAU", "BETA_A", "RANGE_BIAS", "RANGE_GAIN"],
                          "noise": request["noise"]}
        return request

    def test_extended_fit_table_shows_estimates_in_human_units(self):
        simulated = run("simulate", "--local", self.write("sim.json", self.extended_simulate_request()))
        self.assertEqual(simulated.returncode, 0, simulated.stderr)
        fit_request = json.loads(simulated.stdout)["fitRequest"]
        self.assertEqual(fit_request["options"]["parameters"][3], "RANGE_BIAS")
        path = self.write("fit.json", fit_request)

        response = json.loads(run("fit", "--local", path).stdout)
        names = [e["parameter"] for e in response["estimates"]]
        self.assertEqual(names, ["EPSILON", "TAU", "BETA_A", "RANGE_BIAS", "RANGE_GAIN"])
        self.assertEqual(len(response["correlation"]), 25)
        by_name = {e["parameter"]: e for e in response["estimates"]}

        table = run("fit", "--local", "--format", "table", path)
        self.assertEqual(table.returncode, 0, table.stderr)
        rows = {line.split()[0]: line.split() for line in table.stdout.splitlines()
                if line.split() and line.split()[-1] in ("arcsec", "m", "ppm", "ms")}
        # value ± stddev unit: arcseconds for angles, metres, parts per million for the gain.
        self.assertEqual(rows["BETA_A"][-1], "arcsec")
        self.assertAlmostEqual(float(rows["BETA_A"][1]),
                               by_name["BETA_A"]["value"] * ARCSEC_PER_RAD, places=3)
        self.assertEqual(rows["RANGE_BIAS"][-1], "m")
        self.assertAlmostEqual(float(rows["RANGE_BIAS"][1]), by_name["RANGE_BIAS"]["value"],
                               places=3)
        self.assertEqual(rows["RANGE_GAIN"][-1], "ppm")
        self.assertAlmostEqual(float(rows["RANGE_GAIN"][3]),
                               by_name["RANGE_GAIN"]["stddev"] * 1e6, places=3)
        self.assertIn("Correlation:", table.stdout)
        self.assertIn("Corrected orientation [deg]", table.stdout)

    def test_simulate_table_shows_every_parameters_efficiency(self):
        path = self.write("sim.json", self.extended_simulate_request())
        response = json.loads(run("simulate", "--local", path).stdout)
        stats = response["rmsVsTime"][0]["parameters"]
        self.assertEqual([p["parameter"] for p in stats],
                         ["EPSILON", "TAU", "BETA_A", "RANGE_BIAS", "RANGE_GAIN"])
        for p in stats:
            self.assertAlmostEqual(p["efficiency"], p["crlbStddev"] / p["rmsError"])

        table = run("simulate", "--local", "--format", "table", path)
        self.assertEqual(table.returncode, 0, table.stderr)
        self.assertIn("Injected: epsilon_a 0.000\", range bias 40.000 m, range gain 300.000 ppm",
                      table.stdout)
        self.assertIn("efficiency", table.stdout)
        rows = [line.split() for line in table.stdout.splitlines()
                if len(line.split()) == 8 and line.split()[1] in ("RANGE_GAIN", "TAU")]
        self.assertEqual(len(rows), 2)
        gain = rows[1] if rows[1][1] == "RANGE_GAIN" else rows[0]
        self.assertEqual(gain[-1], "ppm")
        self.assertAlmostEqual(float(gain[5]), stats[4]["meanReportedStddev"] * 1e6, places=3)
        self.assertAlmostEqual(float(gain[6]), stats[4]["efficiency"], places=3)

    def test_bad_extended_fields_exit_2(self):
        request = self.extended_simulate_request()
        request["fit"]["parameters"].append("TAU")
        self.assert_bad_input(run("simulate", "--local", self.write("sim.json", request)),
                              "fit.parameters[5]: TAU repeated")
        request = self.extended_simulate_request()
        request["outlierFraction"] = 1.5
        self.assert_bad_input(run("simulate", "--local", self.write("sim.json", request)),
                              "outlier_fraction: must lie in [0, 1)")


def main():
    global BINARY, VECTORS_DIR
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    BINARY, VECTORS_DIR = os.path.abspath(sys.argv[1]), sys.argv[2]
    unittest.main(argv=[sys.argv[0], "-v", *sys.argv[3:]])


if __name__ == "__main__":
    main()
