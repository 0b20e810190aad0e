#!/usr/bin/env python3
"""The alignment fit as a Python user would write it, timed against radalign_bench_fit_file.

For each shared-vector file ({"request": FitRequest JSON, "expected": ...}; ../shared/vectors):
numpy arrays from the request, the objective of ALIGNMENT.md "Alignment fit" (paper eq. 8)
    J(theta) = sum_k |A^T(nominal + theta) a_k - b_k|^2,  a_k = R_k p(u_k, v_k),
recomputed over ALL samples at every evaluation (vectorised numpy), minimised by
scipy.optimize.minimize(method="Nelder-Mead") from theta = 0 with a 1e-3 rad initial simplex, as
radalign's default. A = A_eps_a A_beta A_tau A_eps (site -> antenna); site frame [north, up, east].

Prints one Markdown table row per file: medians over alternating rounds of SciPy and radalign
timing, the median of the rounds' ratios, and the ratio of the minima, which a busy machine disturbs
less; and exits non-zero if either answer is more than 0.01 arcsec from the file's
expected.biasRad. Needs numpy and scipy (Debian: /usr/bin/python3 with python3-scipy). Results go
to BENCHMARKS.md.
"""

import argparse
import json
import math
import pathlib
import statistics
import subprocess
import sys
import time

import numpy as np
import scipy
from scipy.optimize import minimize

REPO = pathlib.Path(__file__).resolve().parent.parent
ARCSEC_PER_RAD = 648000.0 / math.pi
TOLERANCE_ARCSEC = 0.01  # the vectors' requirement for Nelder-Mead (README.md)


def beta_matrix(b):  # about Y
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def epsilon_matrix(e):  # about Z; the same form for eps_a
    c, s = math.cos(e), math.sin(e)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def tau_matrix(t):  # about X
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def site_to_antenna(eps, tau, beta_a, eps_a):
    return epsilon_matrix(eps_a) @ beta_matrix(beta_a) @ tau_matrix(tau) @ epsilon_matrix(eps)


def arrays_from_request(request):
    """(nominal, a, b) of a FitRequest in proto3 JSON: a_k = R_k p(u_k, v_k), b_k the reference."""
    n = request.get("nominal", {})
    nominal = (n.get("epsilonRad", 0.0), n.get("tauRad", 0.0), n.get("betaARad", 0.0),
               n.get("epsilonARad", 0.0))
    a, b = [], []
    for t in request["tracks"]:
        r = np.asarray(t["rangeM"], dtype=float)
        u = np.asarray(t["sinPhiB"], dtype=float)
        v = np.asarray(t["sinPhiH"], dtype=float)
        p = np.stack([np.sqrt(1.0 - u * u - v * v), u, v], axis=1)
        a.append(r[:, None] * p)
        b.append(np.stack([np.asarray(t["refNorthM"], dtype=float),
                           np.asarray(t["refUpM"], dtype=float),
                           np.asarray(t["refEastM"], dtype=float)], axis=1))
    return nominal, np.concatenate(a), np.concatenate(b)


def load(path):
    with open(path) as f:
        case = json.load(f)
    nominal, a, b = arrays_from_request(case["request"])
    e = case["expected"]["biasRad"]
    expected = np.array([e["epsilonRad"], e["tauRad"], e["betaARad"]])
    return nominal, a, b, expected


def fit(nominal, a, b):
    eps, tau, beta_a, eps_a = nominal

    def objective(theta):
        m = site_to_antenna(eps + theta[0], tau + theta[1], beta_a + theta[2], eps_a)
        # Rows a_k^T A are (A^T a_k)^T: the site-frame estimates.
        r = a @ m - b
        return float(np.sum(r * r))

    simplex = np.vstack([np.zeros(3), 1e-3 * np.eye(3)])  # radalign's initial step, from 0
    # radalign's defaults: |d theta| < 1e-11 rad, |dJ| < 1e-15 J (SciPy's fatol is absolute, and
    # SciPy stops only when both hold, NLopt on either).
    fatol = 1e-15 * objective(np.zeros(3))
    return minimize(objective, np.zeros(3), method="Nelder-Mead",
                    options={"xatol": 1e-11, "fatol": fatol, "maxiter": 100000,
                             "maxfev": 100000, "initial_simplex": simplex})


def run_radalign(binary, path, repetitions):
    out = subprocess.run([str(binary), str(path), "--repetitions", str(repetitions)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=pathlib.Path,
                        default=[REPO / "../shared/vectors/fit_noisy_raw.json",
                                 REPO / "../shared/vectors/fit_noiseless.json"])
    parser.add_argument("--bench-binary", type=pathlib.Path,
                        default=REPO / "build/bench/radalign_bench_fit_file",
                        help="radalign_bench_fit_file (relative paths from the repo root)")
    parser.add_argument("--rounds", type=int, default=5,
                        help="alternating rounds of SciPy and radalign timing per file")
    parser.add_argument("--repetitions", type=int, default=10, help="SciPy fits per round")
    parser.add_argument("--radalign-repetitions", type=int, default=200,
                        help="radalign fits per round (one radalign_bench_fit_file run)")
    args = parser.parse_args()
    binary = args.bench_binary if args.bench_binary.is_absolute() else REPO / args.bench_binary
    if not binary.is_file():
        sys.exit(f"{binary}: not found; build radalign_bench_fit_file or pass --bench-binary")

    print(f"numpy {np.__version__}, scipy {scipy.__version__}, python {sys.version.split()[0]}")
    header = ["file", "samples", "scipy median ms", "radalign median us",
              "ratio (median of rounds)", "ratio of minima", "scipy us/eval", "evals scipy",
              "evals radalign",
              "max diff scipy-radalign arcsec", "max diff scipy-expected arcsec",
              "max diff radalign-expected arcsec"]
    print("| " + " | ".join(header) + " |")  # a Markdown table, for BENCHMARKS.md
    print("|" + "---|" * len(header))
    failed = False
    for path in args.files:
        nominal, a, b, expected = load(path)
        # The machine is a shared VM whose speed drifts by tens of per cent within seconds, so the
        # two are timed in alternating rounds and the ratio is the median of the rounds' ratios.
        seconds, ours_medians, ours_mins, ratios = [], [], [], []
        for _ in range(args.rounds):
            round_seconds = []
            for _ in range(args.repetitions):
                start = time.perf_counter()
                result = fit(nominal, a, b)  # only the fit: the arrays are built above
                round_seconds.append(time.perf_counter() - start)
            ours = run_radalign(binary, path, args.radalign_repetitions)
            seconds += round_seconds
            ours_medians.append(ours["median_s"])
            ours_mins.append(ours["min_s"])
            ratios.append(statistics.median(round_seconds) / ours["median_s"])
        scipy_s = statistics.median(seconds)
        ours_s = statistics.median(ours_medians)
        ours_bias = np.array(ours["bias_rad"])
        vs_ours = np.max(np.abs(result.x - ours_bias)) * ARCSEC_PER_RAD
        scipy_err = np.max(np.abs(result.x - expected)) * ARCSEC_PER_RAD
        ours_err = np.max(np.abs(ours_bias - expected)) * ARCSEC_PER_RAD
        row = [path.name, str(len(a)), f"{scipy_s * 1e3:.2f}", f"{ours_s * 1e6:.1f}",
               f"{statistics.median(ratios):.0f}", f"{min(seconds) / min(ours_mins):.0f}",
               f"{scipy_s / result.nfev * 1e6:.1f}",
               str(result.nfev), str(ours["evaluations"]), f"{vs_ours:.1e}", f"{scipy_err:.1e}",
               f"{ours_err:.1e}"]
        print("| " + " | ".join(row) + " |")
        if not result.success:
            print(f"  scipy: {result.message}")
        if scipy_err > TOLERANCE_ARCSEC or ours_err > TOLERANCE_ARCSEC:
            print(f"  {path.name}: an answer is more than {TOLERANCE_ARCSEC}\" from expected")
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
