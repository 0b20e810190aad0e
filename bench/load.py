#!/usr/bin/env python3
"""Load benchmark of radalign-server against the Python peer (BENCHMARKS.md "Service load").

    /usr/bin/python3 bench/load.py --build BUILD_DIR [--repeats 3] [--out DIR]

Starts radalign-server and bench/peer_service.py on free loopback ports, checks that both give the
same bias for fit_noisy_raw.json (and gRPC the same as HTTP), then, in each repeat, loads:
  gRPC unary Fit   h2load -c C -m 1 -d fit_*.grpc (content-type application/grpc, te trailers)
  HTTP JSON Fit    wrk -c C --latency -s bench/wrk_post.lua (POST /v1/alignment:fit)
  the peer         h2load --h1 -c 8 -n N -d fit_*.json (POST /v1/alignment:fit)
for both requests of bench/make_requests.py (1,200 and 100,000 samples) at concurrency C = 1, 8,
64, for a bounded time each; and the peer, h2load --h1 -c 8 -n N (a fixed count). Each run waits
until the server has nothing in flight. /metrics is scraped before, during and after each run:
the server's own count of fits between two scrapes inside the run gives a throughput free of the
run's start and end, and radalign_request_stage_seconds over the same window gives the decode /
compute / encode split. CPU seconds of the server (from /proc), of the load generator (rusage) and
of everything else on the machine (/proc/stat) are reported with the rates. Prints Markdown tables
of the medians over the repeats, and the ratios to the peer measured in the same repeat; writes
every raw figure to DIR/results.json.

Exit status 1 if an answer differs or a request fails; speed is reported, never asserted.
Client and server share this machine's cores: read the CPU columns with the rates.
"""

import argparse
import json
import math
import os
import pathlib
import re
import resource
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
from load_report import SIZES, STAGES, fmt_us, markdown, rate  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parent.parent
ARCSEC_PER_RAD = 648000.0 / math.pi
AGREE_ARCSEC = 0.01  # the shared vectors' tolerance for Nelder-Mead
FIT_PATH = "/v1/alignment:fit"
HTTP_ROUTES = {"Fit": FIT_PATH, "Simulate": "/v1/scenarios:simulate"}
GRPC_FIT = "/radalign.v1.AlignmentService/Fit"
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
GENERATOR_TIMEOUT_S = 600  # a run that has not ended by then has hung
IDLE_TIMEOUT_S = 300  # for the server to finish what the previous run left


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


def wait_idle(http_addr, timeout_s=IDLE_TIMEOUT_S):
    """Waits until the server has no request in flight; returns the seconds waited.

    A run ends with up to C requests cut, which the server may still work through (a cancelled
    request is dropped only between stages); the next run must not queue behind them.
    """
    started = time.monotonic()
    while True:
        _, series = scrape(http_addr)
        if total(series, "radalign_requests_in_flight") == 0:
            return time.monotonic() - started
        if time.monotonic() - started > timeout_s:
            sys.exit(f"the server still has requests in flight after {timeout_s} s")
        time.sleep(0.2)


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


def answers_by_code(before, after, transport, method="Fit"):
    """{code: answers of `method` (Fit, Simulate) with it during the run}, from the server's
    counters."""
    if transport == "grpc":
        name, want, label = "grpc_server_handled_total", ("grpc_method", method), "grpc_code"
    else:
        name, want, label = "http_requests_total", ("route", HTTP_ROUTES[method]), "code"
    codes = {}
    for key, value in after.items():
        if key[0] == name and want in key[1]:
            code = dict(key[1])[label]
            delta = value - before.get(key, 0.0)
            if delta:
                codes[code] = codes.get(code, 0) + int(delta)
    return codes


def server_failures(codes, transport, concurrency):
    """Answers that were not a fit, beyond what stopping the client explains.

    The generator stops with up to C requests in flight, which the server answers as cancelled
    (gRPC Canceled; HTTP 499, client closed the connection): up to C of those are the cut.
    """
    ok = "OK" if transport == "grpc" else "200"
    cut_code = "Canceled" if transport == "grpc" else "499"
    bad = sum(n for code, n in codes.items() if code != ok)
    return bad - min(codes.get(cut_code, 0), concurrency)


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


def peer_command(addr, body, requests, log_file):
    """HTTP/1.1, 8 connections, a fixed count of requests: the peer's rate is count / time."""
    return ["h2load", "--h1", "-c", "8", "-m", "1", "-t", "2", "-n", str(requests), "-d",
            str(body), "-H", "content-type: application/json", "--log-file", str(log_file),
            f"http://{addr}{FIT_PATH}"]


def parse_h2load(stdout, log_file):
    m = re.search(r"requests: (\d+) total, (\d+) started, (\d+) done, (\d+) succeeded, "
                  r"(\d+) failed, (\d+) errored, (\d+) timeout", stdout)
    rps = re.search(r"finished in ([\d.]+)(m?s), ([\d.]+) req/s", stdout)
    codes = re.search(r"status codes: (\d+) 2xx, (\d+) 3xx, (\d+) 4xx, (\d+) 5xx", stdout)
    if not m or not rps or not codes:
        sys.exit("cannot read h2load's output:\n" + stdout)
    latencies_us = sorted(int(line.split("\t")[2])
                          for line in pathlib.Path(log_file).read_text().splitlines() if line)
    non_2xx = int(codes.group(2)) + int(codes.group(3)) + int(codes.group(4))
    return {"client_rps": float(rps.group(3)), "done": int(m.group(3)),
            "failed": int(m.group(5)) + int(m.group(6)) + int(m.group(7)) + non_2xx,
            "p50_us": percentile(latencies_us, 50), "p99_us": percentile(latencies_us, 99),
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
    failed = (r["connect_errors"] + r["read_errors"] + r["write_errors"] + r["timeouts"] +
              r["status_errors"])
    none = r["requests"] == 0  # wrk prints 0 for the percentiles of nothing
    return {"client_rps": r["requests"] / (r["duration_us"] * 1e-6), "done": r["requests"],
            "failed": failed, "p50_us": float("nan") if none else r["p50_us"],
            "p99_us": float("nan") if none else r["p99_us"],
            "mean_us": float("nan") if none else r["mean_us"]}


def children_cpu_s():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_cell(transport, size, concurrency, bound, files, server, peer, workdir):
    """One bounded load run (bound: seconds, or for the peer a request count)."""
    h2log = workdir / "h2load.log"
    h2log.unlink(missing_ok=True)
    env = None
    if transport == "grpc":
        cmd = h2load_command(server["grpc"], files[size]["grpc"], concurrency, bound, h2log)
    elif transport == "http":
        cmd = wrk_command(server["http"], concurrency, bound)
        env = dict(os.environ, RADALIGN_BODY=str(files[size]["json"]))
    else:
        cmd = peer_command(peer["http"], files[size]["json"], bound, h2log)
    metered = transport != "peer"
    target = server["proc"] if metered else peer["proc"]

    idle_wait_s = wait_idle(server["http"])
    before = scrape(server["http"]) if metered else None
    cpu0, gen_cpu0, busy0 = cpu_s(target.pid), children_cpu_s(), machine_busy()
    started = time.monotonic()
    gen = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           env=env)
    # The server's count of fits between two scrapes inside the run: its throughput without the
    # ramp at the start (every client waiting for its first answer) or the cut at the end.
    window = None
    if metered:
        time.sleep(0.25 * bound)
        first = scrape(server["http"])
        time.sleep(max(started + 0.9 * bound - time.monotonic(), 0.1))
        second = scrape(server["http"])
        done = fits_done(second[1], transport) - fits_done(first[1], transport)
        window = {"fits": done, "seconds": second[0] - first[0],
                  "rps": done / (second[0] - first[0])}
    try:
        stdout, _ = gen.communicate(timeout=GENERATOR_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        gen.kill()
        sys.exit(f"{' '.join(cmd)}: no end after {GENERATOR_TIMEOUT_S} s")
    if gen.returncode != 0:
        sys.exit(f"{' '.join(cmd)} exited {gen.returncode}:\n{stdout}")
    elapsed = time.monotonic() - started
    cpu1, gen_cpu1, busy1 = cpu_s(target.pid), children_cpu_s(), machine_busy()
    client = parse_wrk(stdout) if transport == "http" else parse_h2load(stdout, h2log)

    machine = (busy1[0] - busy0[0]) / max(busy1[1] - busy0[1], 1) * os.cpu_count()
    result = {"transport": transport, "size": size, "concurrency": concurrency, "bound": bound,
              "elapsed_s": elapsed, "idle_wait_s": idle_wait_s, **client,
              "target_cores": (cpu1 - cpu0) / elapsed,
              "generator_cores": (gen_cpu1 - gen_cpu0) / elapsed,
              "machine_cores": machine,
              "loadavg_1m": float(pathlib.Path("/proc/loadavg").read_text().split()[0])}
    result["other_cores"] = machine - result["target_cores"] - result["generator_cores"]
    # Fewer answers than twice the concurrency: the latencies are those of the first requests,
    # which waited behind the others that started with them, not of a steady state.
    result["latency_steady"] = client["done"] >= 2 * concurrency
    if metered:
        after = scrape(server["http"])
        result.update(server_window=window, server_rps=window["rps"],
                      # over the window too: the requests cut at the end would count as
                      # stages of zero length
                      stage_us=stage_means_us(first[1], second[1], transport),
                      handling_us=handling_mean_us(first[1], second[1], transport),
                      server_codes=answers_by_code(before[1], after[1], transport),
                      server_fits=fits_done(after[1], transport) - fits_done(before[1], transport))
        result["server_failures"] = server_failures(result["server_codes"], transport,
                                                    concurrency)
    else:
        result["steady_rps"] = client["client_rps"]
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
    parser.add_argument("--duration-1200", type=int, default=3, help="seconds per run")
    parser.add_argument("--duration-100k", type=int, default=10, help="seconds per run")
    parser.add_argument("--peer-requests-1200", type=int, default=200,
                        help="requests per peer run (8 at a time)")
    parser.add_argument("--peer-requests-100k", type=int, default=8)
    parser.add_argument("--no-peer", action="store_true")
    parser.add_argument("--label", default="",
                        help="what the server binary is, for the report (e.g. a patched build)")
    parser.add_argument("--report", type=pathlib.Path,
                        help="print the tables of an earlier run's results.json and exit")
    args = parser.parse_args()
    if args.report:
        recorded = json.loads(args.report.read_text())
        print(f"{recorded['started']}, {recorded['server']}, load average at the start "
              f"{recorded['load_at_start']}\n")
        print(markdown(recorded["results"], recorded["answers"], args))
        return 0

    server_bin = args.server or args.build / "server/radalign-server"
    if not server_bin.is_file():
        sys.exit(f"{server_bin}: not found")
    workdir = args.out or pathlib.Path(tempfile.mkdtemp(prefix="radalign-load-"))
    workdir.mkdir(parents=True, exist_ok=True)
    log(f"work directory {workdir}")

    for line in make_requests.write_requests(args.build, workdir):
        log(line)
    files = {size: {"json": workdir / f"{name}.json", "grpc": workdir / f"{name}.grpc"}
             for size, name in SIZES.items()}
    sizes = args.sizes.split(",")
    concurrencies = [int(c) for c in args.concurrency.split(",")]
    transports = args.transports.split(",")

    version = subprocess.run([str(server_bin), "--version"], capture_output=True,
                             text=True).stdout.strip()
    tree = subprocess.run(["git", "-C", str(REPO), "describe", "--always", "--dirty"],
                          capture_output=True, text=True).stdout.strip()
    version += f", bench tree {tree}" if tree else ""
    version += f", server {server_bin}" + (f" ({args.label})" if args.label else "")
    started_utc = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    load_at_start = pathlib.Path("/proc/loadavg").read_text().split()[0]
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
                            f"{rate(r):.4g} fits/s, p50 "
                            f"{fmt_us(r['p50_us'])}, p99 {fmt_us(r['p99_us'])}, failed "
                            f"{r['failed']}, server answers {r['server_codes']}, waited "
                            f"{r['idle_wait_s']:.1f} s for the server to be idle")
                        if r["failed"] or r["server_failures"]:
                            ok = False
                if not args.no_peer:
                    count = args.peer_requests_1200 if size == "1200" else args.peer_requests_100k
                    r = run_cell("peer", size, 8, count, files, server, peer, workdir)
                    r["repeat"] = repeat
                    results.append(r)
                    log(f"repeat {repeat} peer {size} c8: {rate(r):.4g} fits/s, p50 "
                        f"{fmt_us(r['p50_us'])}, failed {r['failed']}")
                    if r["failed"]:
                        ok = False
    finally:
        stop(peer_proc)
        stop(proc)
        (workdir / "results.json").write_text(json.dumps(
            {"started": started_utc, "server": version, "load_at_start": load_at_start,
             "results": results, "answers": answers}, indent=1))
    print(f"{started_utc}, {version}, nproc {os.cpu_count()}, load average at the start "
          f"{load_at_start}\n")
    print(markdown(results, answers, args))
    print(f"\nraw figures: {workdir / 'results.json'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
