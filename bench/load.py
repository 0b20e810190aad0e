#!/usr/bin/env python3
"""Load benchmark of radalign-server against the Python peer (BENCHMARKS.md "Service load").

    /usr/bin/python3 bench/load.py --build BUILD_DIR [--repeats 3] [--out DIR]

Starts radalign-server and bench/peer_service.py on free loopback ports, checks that both give the
same bias for fit_noisy_raw.json (and gRPC the same as HTTP), then, in each repeat, loads:
  gRPC unary Fit   h2load -c C -m 1 -d fit_*.grpc (content-type application/grpc, te trailers)
  HTTP JSON Fit    wrk -c C --latency -s bench/wrk_post.lua (POST /v1/alignment:fit)
  the peer         wrk -c 8, the same script and route
for both requests of bench/make_requests.py (1,200 and 100,000 samples) at concurrency C = 1, 8,
64, for a bounded time each. /metrics is scraped before, during and after each run: the server's
own count of fits over the middle of the run gives a throughput free of the start and end of the
run, and radalign_request_stage_seconds gives the decode / compute / encode split. CPU seconds of
the server and of the load generator come from /proc. Prints Markdown tables of the medians over
the repeats, and the ratios to the peer measured in the same repeat; writes every raw figure to
DIR/results.json.

Exit status 1 if an answer differs or a request fails; speed is reported, never asserted.
Client and server share this machine's cores: read the CPU columns with the rates.
"""

import argparse
import json
import math
import os
import pathlib
import re
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import make_requests  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parent.parent
ARCSEC_PER_RAD = 648000.0 / math.pi
AGREE_ARCSEC = 0.01  # the shared vectors' tolerance for Nelder-Mead
FIT_PATH = "/v1/alignment:fit"
GRPC_FIT = "/radalign.v1.AlignmentService/Fit"
STAGES = ("decode", "compute", "encode")
SIZES = {"1200": "fit_1200", "100k": "fit_100k"}
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def log(*args):
    print(*args, file=sys.stderr, flush=True)


# --- processes --------------------------------------------------------------------------------

def start(cmd, log_path, names, timeout_s=30.0):
    """Starts cmd with its output in log_path; waits for '<name> listening on HOST:PORT' lines."""
    with open(log_path, "w") as out:  # the child keeps its own descriptor
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = pathlib.Path(log_path).read_text(errors="replace")
        found = {n: m.group(1) for n in names
                 if (m := re.search(rf"{n} listening on (\S+:\d+)", text))}
        if len(found) == len(names):
            return proc, found
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    stop(proc)
    sys.exit(f"{cmd[0]} did not report {names} listening (see {log_path}):\n"
             + pathlib.Path(log_path).read_text(errors="replace")[-2000:])


def stop(proc, timeout_s=15.0):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def cpu_s(pid):
    """User + system CPU seconds of a process, all its threads."""
    try:
        fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def machine_busy():
    """(busy, total) jiffies over all cores, from /proc/stat."""
    values = [int(v) for v in pathlib.Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = values[3] + values[4]
    return sum(values) - idle, sum(values)


# --- metrics ----------------------------------------------------------------------------------

SAMPLE = re.compile(r"^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{(.*)\})?\s+(\S+)")
LABEL = re.compile(r'([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"')


def scrape(http_addr):
    """(time, {(name, frozenset(labels)): value}) from GET /metrics."""
    sent = time.monotonic()
    with urllib.request.urlopen(f"http://{http_addr}/metrics", timeout=60) as response:
        text = response.read().decode()
    when = 0.5 * (sent + time.monotonic())  # the counters were read somewhere in between
    series = {}
    for line in text.splitlines():
        if line.startswith("#") or not line.strip():
            continue
        m = SAMPLE.match(line)
        if m:
            labels = frozenset(LABEL.findall(m.group(3) or ""))
            series[(m.group(1), labels)] = float(m.group(4))
    return when, series


def total(series, name, **want):
    """Sum of the series called name whose labels include `want`."""
    return sum(v for (n, labels), v in series.items()
               if n == name and all((k, w) in labels for k, w in want.items()))


def stage_means_us(before, after, transport):
    """Mean seconds per request of each stage (us), from the histogram's _sum and _count."""
    means = {}
    for stage in STAGES:
        count = (total(after, "radalign_request_stage_seconds_count", transport=transport,
                       stage=stage)
                 - total(before, "radalign_request_stage_seconds_count", transport=transport,
                         stage=stage))
        seconds = (total(after, "radalign_request_stage_seconds_sum", transport=transport,
                         stage=stage)
                   - total(before, "radalign_request_stage_seconds_sum", transport=transport,
                           stage=stage))
        means[stage] = seconds / count * 1e6 if count > 0 else float("nan")
    return means


def fits_done(series, transport):
    return total(series, "radalign_request_stage_seconds_count", transport=transport,
                 stage="compute")


def handling_mean_us(before, after, transport):
    """The server's whole handling time per Fit (us), from its request-duration histogram."""
    if transport == "grpc":
        name, want = "grpc_server_handling_seconds", {"grpc_method": "Fit"}
    else:
        name, want = "http_request_duration_seconds", {"route": FIT_PATH}
    count = total(after, name + "_count", **want) - total(before, name + "_count", **want)
    seconds = total(after, name + "_sum", **want) - total(before, name + "_sum", **want)
    return seconds / count * 1e6 if count > 0 else float("nan")


def errors(before, after, transport):
    """Fits answered with something other than OK / 2xx, from the server's counters."""
    if transport == "grpc":
        name = "grpc_server_handled_total"
        bad = [(n, l) for (n, l) in after if n == name and ("grpc_method", "Fit") in l
               and ("grpc_code", "OK") not in l]
    else:
        name = "http_requests_total"
        bad = [(n, l) for (n, l) in after if n == name and ("route", FIT_PATH) in l
               and not any(k == "code" and v.startswith("2") for k, v in l)]
    return sum(after[k] - before.get(k, 0.0) for k in bad)


# --- load generators --------------------------------------------------------------------------

def percentile(sorted_values, q):
    """Nearest-rank percentile of a sorted list."""
    if not sorted_values:
        return float("nan")
    rank = max(1, math.ceil(q / 100.0 * len(sorted_values)))
    return sorted_values[rank - 1]


def h2load_command(addr, frame, concurrency, duration_s, log_file):
    return ["h2load", "-c", str(concurrency), "-m", "1", "-t", str(min(concurrency, 2)),
            "-D", str(duration_s), "-d", str(frame),
            "-H", "content-type: application/grpc", "-H", "te: trailers",
            "--log-file", str(log_file), f"http://{addr}{GRPC_FIT}"]


def parse_h2load(stdout, log_file):
    m = re.search(r"requests: (\d+) total, (\d+) started, (\d+) done, (\d+) succeeded, "
                  r"(\d+) failed, (\d+) errored, (\d+) timeout", stdout)
    rps = re.search(r"finished in ([\d.]+)(m?s), ([\d.]+) req/s", stdout)
    if not m or not rps:
        sys.exit("cannot read h2load's output:\n" + stdout)
    latencies_us = sorted(int(line.split("\t")[2])
                          for line in pathlib.Path(log_file).read_text().splitlines() if line)
    return {"client_rps": float(rps.group(3)), "done": int(m.group(3)),
            "succeeded": int(m.group(4)), "failed": int(m.group(5)) + int(m.group(6)) +
            int(m.group(7)), "p50_us": percentile(latencies_us, 50),
            "p99_us": percentile(latencies_us, 99),
            "mean_us": statistics.fmean(latencies_us) if latencies_us else float("nan")}


def wrk_command(addr, concurrency, duration_s):
    return ["wrk", "-t", str(min(concurrency, 2)), "-c", str(concurrency), "-d",
            f"{duration_s}s", "--timeout", "120s", "--latency", "-s",
            str(REPO / "bench/wrk_post.lua"), f"http://{addr}{FIT_PATH}"]


def parse_wrk(stdout):
    m = re.search(r"^wrk-json (\{.*\})$", stdout, re.M)
    if not m:
        sys.exit("cannot read wrk's output:\n" + stdout)
    r = json.loads(m.group(1))
    non_2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", stdout)
    failed = (r["connect_errors"] + r["read_errors"] + r["write_errors"] + r["timeouts"] +
              (int(non_2xx.group(1)) if non_2xx else 0))
    return {"client_rps": r["requests"] / (r["duration_us"] * 1e-6), "done": r["requests"],
            "succeeded": r["requests"] - failed, "failed": failed, "p50_us": r["p50_us"],
            "p99_us": r["p99_us"], "mean_us": r["mean_us"]}


def run_cell(transport, size, concurrency, duration_s, files, server, peer, workdir):
    """One bounded load run; returns the client's and the server's figures."""
    h2log = workdir / "h2load.log"
    if transport == "grpc":
        cmd = h2load_command(server["grpc"], files[size]["grpc"], concurrency, duration_s, h2log)
        env = None
    else:
        addr = peer["http"] if transport == "peer" else server["http"]
        cmd = wrk_command(addr, concurrency, duration_s)
        env = dict(os.environ, RADALIGN_BODY=str(files[size]["json"]))
    metered = transport != "peer"
    target = server["proc"] if metered else peer["proc"]

    before = scrape(server["http"]) if metered else None
    cpu0, gen_cpu0, busy0 = cpu_s(target.pid), 0.0, machine_busy()
    started = time.monotonic()
    gen = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           env=env)
    # The server's count of fits between two scrapes inside the run: its throughput without the
    # ramp at the start (every client waiting for its first answer) or the cut at the end.
    window = None
    if metered:
        time.sleep(max(0.25 * duration_s, 0.5))
        first = scrape(server["http"])
        time.sleep(max(started + 0.9 * duration_s - time.monotonic(), 0.1))
        second = scrape(server["http"])
        done = fits_done(second[1], transport) - fits_done(first[1], transport)
        window = {"fits": done, "seconds": second[0] - first[0],
                  "rps": done / (second[0] - first[0])}
    gen_cpu = None
    while gen.poll() is None:  # sample the generator's CPU until it exits
        gen_cpu = cpu_s(gen.pid)
        time.sleep(0.1)
    stdout = gen.stdout.read()
    if gen.returncode != 0:
        sys.exit(f"{' '.join(cmd)} exited {gen.returncode}:\n{stdout}")
    elapsed = time.monotonic() - started
    cpu1, busy1 = cpu_s(target.pid), machine_busy()
    client = parse_h2load(stdout, h2log) if transport == "grpc" else parse_wrk(stdout)

    result = {"transport": transport, "size": size, "concurrency": concurrency,
              "duration_s": duration_s, **client,
              "target_cores": (cpu1 - cpu0) / elapsed,
              # the last sample of /proc before the generator exited: a slight undercount
              "generator_cores": (gen_cpu - gen_cpu0) / elapsed if gen_cpu is not None else None,
              "machine_cores": (busy1[0] - busy0[0]) / max(busy1[1] - busy0[1], 1) * os.cpu_count(),
              "loadavg_1m": float(pathlib.Path("/proc/loadavg").read_text().split()[0])}
    if metered:
        after = scrape(server["http"])
        result.update(server_window=window, server_rps=window["rps"],
                      stage_us=stage_means_us(before[1], after[1], transport),
                      handling_us=handling_mean_us(before[1], after[1], transport),
                      server_errors=errors(before[1], after[1], transport),
                      server_fits=fits_done(after[1], transport) - fits_done(before[1], transport))
    return result


# --- answers ----------------------------------------------------------------------------------

def post_json(addr, body):
    request = urllib.request.Request(f"http://{addr}{FIT_PATH}", data=body, method="POST",
                                     headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=120) as response:
        return json.loads(response.read())


def bias_of(response_json):
    b = response_json["bias"]
    return [b.get("epsilonRad", 0.0), b.get("tauRad", 0.0), b.get("betaARad", 0.0)]


def read_varint(data, i):
    value, shift = 0, 0
    while True:
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, i


def protobuf_fields(data):
    """{field number: [values]} of one message: varints, fixed64 as doubles, bytes as bytes."""
    fields, i = {}, 0
    while i < len(data):
        key, i = read_varint(data, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = read_varint(data, i)
        elif wire == 1:
            value, i = struct.unpack_from("<d", data, i)[0], i + 8
        elif wire == 2:
            length, i = read_varint(data, i)
            value, i = data[i:i + length], i + length
        elif wire == 5:
            value, i = struct.unpack_from("<f", data, i)[0], i + 4
        else:
            raise ValueError(f"wire type {wire}")
        fields.setdefault(number, []).append(value)
    return fields


def grpc_bias(addr, frame_file):
    """Fit over gRPC with the raw framed request; FitResponse.bias (field 1: doubles 1, 2, 3)."""
    import grpc  # Debian python3-grpcio; no generated stubs: bytes in, bytes out
    payload = pathlib.Path(frame_file).read_bytes()[5:]
    with grpc.insecure_channel(addr, options=[("grpc.max_receive_message_length", -1),
                                              ("grpc.max_send_message_length", -1)]) as channel:
        reply = channel.unary_unary(GRPC_FIT)(payload, timeout=120)
    bias = protobuf_fields(protobuf_fields(reply)[1][0])
    return [bias.get(k, [0.0])[0] for k in (1, 2, 3)]


def check_answers(files, server, peer):
    """radalign over HTTP and gRPC and the peer agree on every request; returns the differences."""
    with open(REPO / "../shared/vectors/fit_noisy_raw.json") as f:
        e = json.load(f)["expected"]["biasRad"]
    expected = [e["epsilonRad"], e["tauRad"], e["betaARad"]]
    report, ok = {}, True
    for size in SIZES:
        body = pathlib.Path(files[size]["json"]).read_bytes()
        ours_http = bias_of(post_json(server["http"], body))
        ours_grpc = grpc_bias(server["grpc"], files[size]["grpc"])
        theirs = bias_of(post_json(peer["http"], body))

        def diff(x, y):
            return max(abs(a - b) for a, b in zip(x, y)) * ARCSEC_PER_RAD

        row = {"radalign_bias_rad": ours_http, "peer_bias_rad": theirs,
               "http_vs_grpc_arcsec": diff(ours_http, ours_grpc),
               "radalign_vs_peer_arcsec": diff(ours_http, theirs)}
        if size == "1200":
            row["radalign_vs_expected_arcsec"] = diff(ours_http, expected)
            row["peer_vs_expected_arcsec"] = diff(theirs, expected)
        bad = [k for k, v in row.items() if k.endswith("arcsec") and not v <= AGREE_ARCSEC]
        if bad:
            ok = False
            log(f"{size}: answers differ by more than {AGREE_ARCSEC}\": {bad}")
        report[size] = row
    return report, ok


# --- report -----------------------------------------------------------------------------------

def med(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    return statistics.median(values) if values else float("nan")


def span(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    return f"{min(values):.4g}–{max(values):.4g}" if values else "–"


def fmt_us(us):
    if us is None or math.isnan(us):
        return "–"
    return f"{us / 1000:.3g} ms" if us >= 1000 else f"{us:.3g} µs"


def markdown(results, answers, args):
    out = []
    cells = {}
    for r in results:
        cells.setdefault((r["transport"], r["size"], r["concurrency"]), []).append(r)

    out.append("Answers (fit_1200 = fit_noisy_raw.json's request):\n")
    out.append("| request | radalign HTTP vs gRPC | radalign vs peer | radalign vs expected "
               "| peer vs expected |")
    out.append("|---|---|---|---|---|")
    for size, a in answers.items():
        out.append(f"| fit_{size} | {a['http_vs_grpc_arcsec']:.1e}″ | "
                   f"{a['radalign_vs_peer_arcsec']:.1e}″ | "
                   + (f"{a['radalign_vs_expected_arcsec']:.1e}″ | "
                      f"{a['peer_vs_expected_arcsec']:.1e}″ |"
                      if "radalign_vs_expected_arcsec" in a else "– | – |"))

    out.append(f"\nThroughput and latency, medians over {args.repeats} repeats (range of the "
               "server-counted rate in brackets):\n")
    out.append("| transport | request | C | fits/s (server, mid-run) | range | fits/s (client) "
               "| p50 | p99 | requests | failed | server cores | generator cores | "
               "machine cores |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (transport, size, c), rs in sorted(cells.items(),
                                           key=lambda kv: (kv[0][0] == "peer", kv[0])):
        server_rps = [r.get("server_rps") for r in rs]
        out.append(
            f"| {transport} | fit_{size} | {c} | "
            f"{med(server_rps):.4g} | {span(server_rps)} | {med([r['client_rps'] for r in rs]):.4g}"
            f" | {fmt_us(med([r['p50_us'] for r in rs]))}"
            f" | {fmt_us(med([r['p99_us'] for r in rs]))}"
            f" | {sum(r['done'] for r in rs)} | {sum(r['failed'] for r in rs)} | "
            f"{med([r['target_cores'] for r in rs]):.2f} | "
            f"{med([r['generator_cores'] for r in rs]):.2f} | "
            f"{med([r['machine_cores'] for r in rs]):.2f} |")

    out.append("\nWhere a Fit's time goes inside the server (medians over the repeats of the "
               "mean per request over the whole run; radalign_request_stage_seconds and the "
               "transport's request-duration histogram):\n")
    out.append("| transport | request | C | decode | compute | encode | server handling "
               "| handling − stages | client mean latency |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    for (transport, size, c), rs in sorted(cells.items()):
        if transport == "peer":
            continue
        stage = {s: med([r["stage_us"][s] for r in rs]) for s in STAGES}
        handling = med([r["handling_us"] for r in rs])
        rest = med([r["handling_us"] - sum(r["stage_us"].values()) for r in rs])
        out.append(f"| {transport} | fit_{size} | {c} | {fmt_us(stage['decode'])} | "
                   f"{fmt_us(stage['compute'])} | {fmt_us(stage['encode'])} | {fmt_us(handling)}"
                   f" | {fmt_us(rest)} | {fmt_us(med([r['mean_us'] for r in rs]))} |")

    out.append("\nAgainst the peer at C = 8, ratio of rates in the same repeat (server-counted "
               "rate for radalign, wrk's for the peer), median over repeats:\n")
    out.append("| request | peer fits/s | gRPC / peer | target | HTTP JSON / peer | target |")
    out.append("|---|---|---|---|---|---|")
    for size in SIZES:
        peer = cells.get(("peer", size, 8), [])
        if not peer:
            continue
        ratios = {}
        for transport in ("grpc", "http"):
            ours = cells.get((transport, size, 8), [])
            ratios[transport] = [o["server_rps"] / p["client_rps"]
                                 for o, p in zip(ours, peer) if p["client_rps"] > 0]
        g, h = med(ratios["grpc"]), med(ratios["http"])
        out.append(f"| fit_{size} | {med([p['client_rps'] for p in peer]):.4g} | "
                   f"{g:.0f}× ({span(ratios['grpc'])}) | ≥ 100×: "
                   f"{'met' if g >= 100 else 'NOT met'}"
                   f" | {h:.0f}× ({span(ratios['http'])}) | ≥ 30×: "
                   f"{'met' if h >= 30 else 'NOT met'} |")
    return "\n".join(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", type=pathlib.Path, default=REPO / "build")
    parser.add_argument("--server", type=pathlib.Path,
                        help="radalign-server (default BUILD/server/radalign-server)")
    parser.add_argument("--server-arg", action="append", default=[],
                        help="an extra argument for the server (repeatable)")
    parser.add_argument("--out", type=pathlib.Path, help="work directory (default: a new temp dir)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--concurrency", default="1,8,64")
    parser.add_argument("--sizes", default="1200,100k")
    parser.add_argument("--transports", default="grpc,http")
    parser.add_argument("--duration-1200", type=float, default=3.0, help="seconds per run")
    parser.add_argument("--duration-100k", type=float, default=6.0, help="seconds per run")
    parser.add_argument("--peer-duration-100k", type=float, default=15.0,
                        help="seconds per peer run: its latency at C = 8 is several seconds")
    parser.add_argument("--no-peer", action="store_true")
    args = parser.parse_args()

    server_bin = args.server or args.build / "server/radalign-server"
    if not server_bin.is_file():
        sys.exit(f"{server_bin}: not found")
    workdir = args.out or pathlib.Path(tempfile.mkdtemp(prefix="radalign-load-"))
    workdir.mkdir(parents=True, exist_ok=True)
    log(f"work directory {workdir}")

    sys.argv = ["make_requests", "--build", str(args.build), "--out", str(workdir)]
    make_requests.main()
    files = {size: {"json": workdir / f"{name}.json", "grpc": workdir / f"{name}.grpc"}
             for size, name in SIZES.items()}
    sizes = args.sizes.split(",")
    concurrencies = [int(c) for c in args.concurrency.split(",")]
    transports = args.transports.split(",")

    proc, addrs = start([str(server_bin), "--grpc-listen", "127.0.0.1:0", "--http-listen",
                         "127.0.0.1:0", *args.server_arg], workdir / "server.log", ["grpc", "http"])
    server = {"proc": proc, **addrs}
    peer_proc, peer_addrs = start(["/usr/bin/python3", str(REPO / "bench/peer_service.py")],
                                  workdir / "peer.log", ["http"])
    peer = {"proc": peer_proc, **peer_addrs}
    results, answers, ok = [], None, True
    try:
        answers, ok = check_answers(files, server, peer)
        log(json.dumps(answers))
        for repeat in range(args.repeats):
            for size in sizes:
                duration = args.duration_1200 if size == "1200" else args.duration_100k
                for c in concurrencies:
                    for transport in transports:
                        r = run_cell(transport, size, c, duration, files, server, peer, workdir)
                        r["repeat"] = repeat
                        results.append(r)
                        log(f"repeat {repeat} {transport} {size} c{c}: "
                            f"{r.get('server_rps', r['client_rps']):.4g} fits/s, p50 "
                            f"{fmt_us(r['p50_us'])}, p99 {fmt_us(r['p99_us'])}, failed "
                            f"{r['failed']}, server errors {r.get('server_errors')}")
                        if r["failed"] or r.get("server_errors"):
                            ok = False
                if not args.no_peer:
                    peer_duration = (args.duration_1200 * 2 if size == "1200"
                                     else args.peer_duration_100k)
                    r = run_cell("peer", size, 8, peer_duration, files, server, peer, workdir)
                    r["repeat"] = repeat
                    results.append(r)
                    log(f"repeat {repeat} peer {size} c8: {r['client_rps']:.4g} fits/s, p50 "
                        f"{fmt_us(r['p50_us'])}, failed {r['failed']}")
    finally:
        stop(peer_proc)
        stop(proc)
        (workdir / "results.json").write_text(json.dumps(
            {"results": results, "answers": answers}, indent=1))
    print(markdown(results, answers, args))
    print(f"\nraw figures: {workdir / 'results.json'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
