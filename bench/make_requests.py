#!/usr/bin/env python3
"""Writes the load benchmark's Fit requests, as JSON (wrk, curl) and gRPC-framed (h2load -d).

    /usr/bin/python3 bench/make_requests.py --build BUILD_DIR --out DIR

DIR/fit_1200.json     the request of ../shared/vectors/fit_noisy_raw.json (4 tracks x 300 samples)
DIR/fit_100k.json     100,000 samples: the paper's scenario (4 random targets from seed 1, its
                      biases and noise) at 250 Hz over 100.004 s, run once by `radalign simulate
                      --local`; its fitRequest holds the forward filter's track from the second
                      sample on, 4 x 25,000 samples. Deterministic: the same bytes on every run.
DIR/*.grpc            the same requests framed by radalign_bench_grpc_frame.
"""

import argparse
import json
import pathlib
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
VECTOR = REPO / "../shared/vectors/fit_noisy_raw.json"
LARGE_SAMPLES = 100_000
LARGE_RATE_HZ = 250.0
# round(100.004 * 250) = 25,001 samples a target; the filter's track starts at the second one.
LARGE_DURATION_S = 100.004


def write_json(path, obj):
    with open(path, "w") as f:
        json.dump(obj, f, separators=(",", ":"))


def samples(request):
    return sum(len(t["timeS"]) for t in request["tracks"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", type=pathlib.Path, default=REPO / "build",
                        help="build directory with client/radalign and "
                        "bench/radalign_bench_grpc_frame")
    parser.add_argument("--out", type=pathlib.Path, required=True)
    args = parser.parse_args()
    for line in write_requests(args.build, args.out):
        print(line)
    return 0


def write_requests(build, out):
    """Writes the four files into out; returns one line of sizes per request."""
    radalign = build / "client/radalign"
    framer = build / "bench/radalign_bench_grpc_frame"
    for program in (radalign, framer):
        if not program.is_file():
            sys.exit(f"{program}: not found; build it (cmake --build {build} --target "
                     f"{program.name})")
    out.mkdir(parents=True, exist_ok=True)

    with open(VECTOR) as f:
        small = json.load(f)["request"]
    write_json(out / "fit_1200.json", small)

    paper = json.loads(subprocess.run(
        [str(radalign), "simulate", "--paper", "--print-request", "--runs", "1"],
        check=True, capture_output=True, text=True).stdout)
    paper.update(rateHz=LARGE_RATE_HZ, durationS=LARGE_DURATION_S, includeTracks=False)
    paper.pop("reportTimesS")  # the default, duration_s: one report, one fit
    simulate_request = out / "simulate_100k.json"
    write_json(simulate_request, paper)
    simulated = json.loads(subprocess.run(
        [str(radalign), "simulate", "--local", "--format", "json", str(simulate_request)],
        check=True, capture_output=True, text=True).stdout)
    large = simulated["fitRequest"]
    if samples(large) != LARGE_SAMPLES:
        sys.exit(f"simulate gave {samples(large)} samples, expected {LARGE_SAMPLES}")
    write_json(out / "fit_100k.json", large)

    lines = []
    for name in ("fit_1200", "fit_100k"):
        subprocess.run([str(framer), str(out / f"{name}.json"),
                        str(out / f"{name}.grpc")], check=True, stdout=subprocess.DEVNULL)
        json_bytes = (out / f"{name}.json").stat().st_size
        grpc_bytes = (out / f"{name}.grpc").stat().st_size
        lines.append(f"{name}: {json_bytes} bytes JSON, {grpc_bytes} bytes gRPC-framed")
    return lines


if __name__ == "__main__":
    sys.exit(main())
