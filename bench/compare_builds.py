#!/usr/bin/env python3
"""Google Benchmark programs of two builds of radalign, interleaved in one run (BENCHMARKS.md).

    /usr/bin/python3 bench/compare_builds.py BASE_BUILD NEW_BUILD [--rounds 3] [--min-time 0.2]
        [--program radalign_bench_core --filter REGEX ...]

Runs each program of BASE_BUILD/bench and NEW_BUILD/bench in turn, ROUNDS times (base, new, base,
new, ...), each time with --benchmark_repetitions=3, and prints a Markdown table of the median CPU
time of every benchmark over all repetitions of both builds, and their ratio. The machine is noisy:
read a ratio within a few per cent of 1 as no change. Speed is reported, never asserted.
"""
import argparse
import json
import pathlib
import statistics
import subprocess
import sys

PROGRAMS = ("radalign_bench_core", "radalign_bench_api", "radalign_bench_json",
            "radalign_bench_extended_fit")


def run(binary, min_time, extra):
    cmd = [str(binary), "--benchmark_format=json", "--benchmark_repetitions=3",
           f"--benchmark_min_time={min_time}"] + extra
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    times = {}
    for b in json.loads(out)["benchmarks"]:
        if b.get("run_type") == "iteration":
            times.setdefault(b["run_name"], []).append(b["cpu_time"] / _unit(b["time_unit"]))
    return times


def _unit(name):
    return {"ns": 1e3, "us": 1.0, "ms": 1e-3, "s": 1e-6}[name]  # to microseconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", type=pathlib.Path)
    parser.add_argument("new", type=pathlib.Path)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--min-time", type=float, default=0.2)
    parser.add_argument("--program", action="append", help="default: all four")
    parser.add_argument("--filter", action="append", default=[],
                        help="--benchmark_filter for the program at the same position")
    args = parser.parse_args()
    programs = args.program or list(PROGRAMS)
    print("| program | benchmark | base µs (CPU, median) | new µs | new / base |")
    print("|---|---|---|---|---|")
    for i, program in enumerate(programs):
        extra = [f"--benchmark_filter={args.filter[i]}"] if i < len(args.filter) else []
        base, new = {}, {}
        for _ in range(args.rounds):
            for times, build in ((base, args.base), (new, args.new)):
                for name, t in run(build / "bench" / program, args.min_time, extra).items():
                    times.setdefault(name, []).extend(t)
        for name in base:
            if name not in new:
                continue
            b, n = statistics.median(base[name]), statistics.median(new[name])
            print(f"| {program} | {name} | {b:.4g} | {n:.4g} | {n / b:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
