#!/usr/bin/env python3
"""Soak test of radalign-server at twice its capacity (issue 11, "Soak"; BENCHMARKS.md "Soak").

    /usr/bin/python3 bench/soak.py --build BUILD [--duration 600] [--out DIR]
    /usr/bin/python3 bench/soak.py --build BUILD --compare-scheduling [--repeats 3]

Starts radalign-server with its production defaults on free loopback ports (or attaches to one:
--attach-grpc, --attach-http, --attach-pid), checks one Fit and one Simulate over each transport,
then measures its capacity for the mix: the admitted answers per second of a closed loop of
--concurrency callers over the middle of --capacity-s. It then offers --factor (2) times that rate
open-loop (Poisson arrivals, each request with a --deadline-s deadline, gRPC's or HTTP's
grpc-timeout) for --duration seconds: Fit (fit_noisy_raw.json's request) and Simulate (a small
study, --simulate) in --fit-share, over gRPC and HTTP in --grpc-share. Every --interval it records
the server's RSS (VmRSS), the p50/p99 of the admitted answers, the answers by status, the offered
rate, and the CPU of the server and of this generator. Writes DIR/soak.json (everything),
DIR/soak.csv (the series) and DIR/soak.png (RSS and p99 against time).

Exit status 1 when the verdict (verdict()) finds a problem: an answer other than OK / 200 and
RESOURCE_EXHAUSTED / 429; after --warmup-s an RSS sample outside ±10 % of the median RSS; an
interval whose admitted p99 passed the deadline; p99 trending up (the median p99 of the last
third of the intervals after warm-up over P99_TREND times that of the first third); the generator
offering less than 95 % of the rate it was asked for; or the server's own count of answers
differing from the generator's.

--compare-scheduling instead measures --scheduling normal and batch, interleaved over --repeats,
each on a fresh server: the capacity (closed loop, as above) and the p50/p99 at a fixed offered
rate (--fixed-fraction of the first capacity measured), the server on --server-cpus and the
generator on --generator-cpus (taskset, sched_setaffinity); prints the medians and the
batch / normal ratios of each repeat.
"""

import argparse
import asyncio
import contextlib
import csv
import json
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import time
import urllib.request

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import load  # noqa: E402
import mixed_load as ml  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parent.parent
VECTOR = REPO / "../shared/vectors/fit_noisy_raw.json"
# A small study that is still real work: 2 random targets tracked, smoothed and fitted 16 times.
SMALL_STUDY = '{"randomTargets":2,"durationS":30,"rateHz":10,"monteCarloRuns":16,"seed":11}'
RSS_BAND = 0.10  # issue 11: resident memory flat within 10 %
P99_TREND = 1.5  # last third's median p99 over the first third's: more is an upward trend
OFFERED_MIN = 0.95  # of the rate asked for; below it the generator was the bottleneck
CPU_CGROUPS = pathlib.Path("/sys/fs/cgroup/cpu")  # cgroup v1's cpu controller


def log(*args):
    print(*args, file=sys.stderr, flush=True)


def rss_mb(pid):
    for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def loadavg():
    return [float(v) for v in pathlib.Path("/proc/loadavg").read_text().split()[:3]]


# --- requests ----------------------------------------------------------------------------------

def make_mix(build, workdir, args):
    """The four bodies: Fit as JSON and as binary (the framer), Simulate as JSON and binary."""
    fit = json.loads(VECTOR.read_text())["request"]
    fit_json = workdir / "fit.json"
    fit_json.write_text(json.dumps(fit, separators=(",", ":")))
    frame = workdir / "fit.grpc"
    framer = build / "bench/radalign_bench_grpc_frame"
    subprocess.run([str(framer), str(fit_json), str(frame)], check=True,
                   stdout=subprocess.DEVNULL)
    study = json.loads(args.simulate)
    bodies = {("fit", "http"): fit_json.read_bytes(), ("fit", "grpc"): frame.read_bytes()[5:],
              ("simulate", "http"): json.dumps(study).encode(),
              ("simulate", "grpc"): ml.encode_simulate(study)}
    return ml.Mix(bodies, args.fit_share, args.grpc_share), frame


def http_post(addr, path, body):
    request = urllib.request.Request(f"http://{addr}{path}", data=body, method="POST",
                                     headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=120) as response:
        return json.loads(response.read())


def check_answers(server, mix, frame, study):
    """The Fit's bias over both transports is the vector's; the Simulate over gRPC (binary, from
    encode_simulate) ran the study that the JSON asked for. Returns the problems."""
    problems = []
    expected = json.loads(VECTOR.read_text())["expected"]["biasRad"]
    expected = [expected["epsilonRad"], expected["tauRad"], expected["betaARad"]]
    http_bias = load.bias_of(http_post(server["http"], load.FIT_PATH, mix.bodies[("fit", "http")]))
    for name, bias in (("http", http_bias), ("grpc", load.grpc_bias(server["grpc"], frame))):
        worst = max(abs(a - b) for a, b in zip(bias, expected)) * load.ARCSEC_PER_RAD
        if not worst <= load.AGREE_ARCSEC:
            problems.append(f"Fit over {name}: {worst:.3g}\" from the vector's bias")
    reply = http_post(server["http"], ml.HTTP_PATHS["simulate"],
                      mix.bodies[("simulate", "http")])
    import grpc
    with grpc.insecure_channel(server["grpc"]) as channel:
        binary = load.protobuf_fields(channel.unary_unary(ml.GRPC_METHODS["simulate"])(
            mix.bodies[("simulate", "grpc")], timeout=60))
    samples = len(load.protobuf_fields(load.protobuf_fields(binary[4][0])[2][0])[2][0]) // 8
    seen = {"runs": (reply["monteCarloRuns"], binary[5][0]),
            "targets": (len(reply["targets"]), len(binary[1])),
            "first track's samples": (len(reply["fitRequest"]["tracks"][0]["timeS"]), samples)}
    want = {"runs": study["monteCarloRuns"], "targets": study["randomTargets"]}
    for what, (over_http, over_grpc) in seen.items():
        if over_http != over_grpc or want.get(what, over_http) != over_http:
            problems.append(f"Simulate {what}: HTTP {over_http}, gRPC {over_grpc}, asked "
                            f"{want.get(what, '-')}")
    return problems


# --- the server --------------------------------------------------------------------------------

def start_server(args, workdir, extra=(), name="server"):
    cmd = [str(args.server or args.build / "server/radalign-server"), "--grpc-listen",
           "127.0.0.1:0", "--http-listen", "127.0.0.1:0", *args.server_arg, *extra]
    if args.server_cpus:
        cmd = ["taskset", "--cpu-list", args.server_cpus, *cmd]  # taskset execs: the same pid
    proc, addrs = load.start(cmd, workdir / f"{name}.log", ["grpc", "http"])
    leave_cgroup(proc.pid)
    return {"proc": proc, "pid": proc.pid, **addrs}


@contextlib.contextmanager
def own_cpu_cgroup(name, shares):
    """This process in a cpu cgroup of its own with `shares` (a task of the root group has 1024):
    on a node busy with other work the generator then gets the CPU it asks for, and stays out of
    the measurement. Yields the group's path, or None where cgroups are not writable."""
    group = CPU_CGROUPS / name
    try:
        group.mkdir(exist_ok=True)
        (group / "cpu.shares").write_text(str(shares))
        (group / "cgroup.procs").write_text(str(os.getpid()))
    except OSError as e:
        log(f"the generator stays in its cgroup: {e}")
        yield None
        return
    try:
        yield group
    finally:
        (CPU_CGROUPS / "cgroup.procs").write_text(str(os.getpid()))
        group.rmdir()


def leave_cgroup(pid):
    """A child inherits the generator's group: the server goes back to the root one."""
    with contextlib.suppress(OSError):
        (CPU_CGROUPS / "cgroup.procs").write_text(str(pid))


def attached_server(args):
    return {"proc": None, "pid": args.attach_pid, "grpc": args.attach_grpc,
            "http": args.attach_http}


def server_probe(pid):
    """probe() for sample_every: the server's RSS, its cores and the machine's load."""
    last = {"cpu": load.cpu_s(pid)}

    def probe(interval_s):
        cpu = load.cpu_s(pid)
        cores, last["cpu"] = (cpu - last["cpu"]) / interval_s, cpu
        return {"rss_mb": rss_mb(pid), "server_cores": cores, "loadavg_1m": loadavg()[0]}

    return probe


def server_answers(before, after):
    """{"kind/transport": {status: count}} from the server's counters, spelled as the client's."""
    answers = {}
    for kind, method in (("fit", "Fit"), ("simulate", "Simulate")):
        for transport in ("grpc", "http"):
            codes = load.answers_by_code(before, after, transport, method)
            if codes:
                answers[f"{kind}/{transport}"] = {
                    grpc_code_name(c) if transport == "grpc" else c: n for c, n in codes.items()}
    return answers


def grpc_code_name(label):
    """go-grpc-prometheus's label (ResourceExhausted) as grpcio's name (RESOURCE_EXHAUSTED)."""
    return "OK" if label == "OK" else "".join(
        "_" + c if c.isupper() and i else c for i, c in enumerate(label)).upper()


def client_answers(totals):
    answers = {}
    for key, n in totals.items():
        kind, transport, status = key.split("/")
        answers.setdefault(f"{kind}/{transport}", {})[status] = n
    return answers


# --- phases ------------------------------------------------------------------------------------

async def capacity_phase(client, args, probe):
    """A closed loop's admitted answers per second over the middle of its run."""
    loop = asyncio.get_running_loop()
    start = loop.time()
    series = await ml.run_phase(client, ml.closed_loop(client, args.concurrency, args.capacity_s),
                                args.interval, probe)
    return ml.summary(client.record, series, start + 0.25 * args.capacity_s,
                      start + 0.9 * args.capacity_s), series


async def open_phase(client, rate, duration_s, args, probe):
    loop = asyncio.get_running_loop()
    start = loop.time()
    series = await ml.run_phase(client, ml.open_loop(client, rate, duration_s), args.interval,
                                probe)
    return ml.summary(client.record, series, start, loop.time()), series


def new_client(server, mix, args):
    return ml.Client(server["grpc"], server["http"], mix, args.deadline_s, args.grpc_channels,
                     args.http_connections)


async def soak(server, mix, args):
    """Capacity, then the open loop at factor times it; returns everything measured."""
    probe = server_probe(server["pid"])
    client = new_client(server, mix, args)
    capacity, capacity_series = await capacity_phase(client, args, probe)
    await client.close()
    rate = args.rate or args.factor * capacity["admitted_per_s"]
    log(f"capacity {capacity['admitted_per_s']:.1f} admitted/s; offering {rate:.1f}/s for "
        f"{args.duration} s")
    load.wait_idle(server["http"])
    before = load.scrape(server["http"])[1]
    client = new_client(server, mix, args)
    _, series = await open_phase(client, rate, args.duration, args, server_probe(server["pid"]))
    await client.close()
    load.wait_idle(server["http"])
    after = load.scrape(server["http"])[1]
    return {"capacity": capacity, "capacity_series": capacity_series, "rate": rate,
            "series": series, "totals": client.record.totals, "sent": client.sent,
            "client_answers": client_answers(client.record.totals),
            "server_answers": server_answers(before, after),
            "http_connections_opened": client.http.opened,
            "http_pool_waits": client.http.waited}


def verdict(series, totals, deadline_s, warmup_s, duration_s, rate=None):
    """The soak's problems (an empty list: it passed).

    series: the rows of sample_every (t_s, rss_mb, p99_ms, sent, interval_s); totals: answers by
    "kind/transport/status"; rate: the offered rate asked for. RSS, p99 and the offered rate are
    judged from warmup_s to duration_s (the rows after it are the drain of what was sent).
    """
    problems = []
    errors = {k: n for k, n in totals.items()
              if k.rsplit("/", 1)[1] not in ml.ADMITTED | ml.REFUSED}
    if errors:
        problems.append(f"answers other than OK/200 and RESOURCE_EXHAUSTED/429: {errors}")
    steady = [r for r in series if warmup_s < r["t_s"] <= duration_s]
    if not steady:
        return problems + [f"no interval after the {warmup_s} s warm-up"]
    rss = ml.median([r["rss_mb"] for r in steady])
    outside = [r["rss_mb"] for r in steady if abs(r["rss_mb"] - rss) > RSS_BAND * rss]
    if outside:
        problems.append(f"RSS left ±{RSS_BAND:.0%} of its median {rss:.1f} MB in "
                        f"{len(outside)} of {len(steady)} samples ({min(outside):.1f}–"
                        f"{max(outside):.1f} MB)")
    late = [r["p99_ms"] for r in steady if r["p99_ms"] is not None
            and r["p99_ms"] > deadline_s * 1000]
    if late:
        problems.append(f"p99 over the {deadline_s} s deadline in {len(late)} intervals "
                        f"(up to {max(late):.0f} ms)")
    third = len(steady) // 3
    if third:
        first = ml.median([r["p99_ms"] for r in steady[:third]])
        last = ml.median([r["p99_ms"] for r in steady[-third:]])
        if first is not None and last is not None and last > P99_TREND * first:
            problems.append(f"p99 trends up: median {first:.0f} ms in the first third after "
                            f"warm-up, {last:.0f} ms in the last (> {P99_TREND}×)")
    if rate:
        offered = sum(r["sent"] for r in steady) / sum(r["interval_s"] for r in steady)
        if offered < OFFERED_MIN * rate:
            problems.append(f"the generator offered {offered:.1f}/s of the {rate:.1f}/s asked")
    return problems


def counts_problems(result):
    """The generator's count of each answer is the server's; every request sent was answered."""
    problems = []
    answered = sum(result["totals"].values())
    if answered != result["sent"]:
        problems.append(f"{result['sent']} sent, {answered} answered")
    if result["client_answers"] != result["server_answers"]:
        problems.append(f"the server counted {result['server_answers']}, the generator "
                        f"{result['client_answers']}")
    return problems


# --- output ------------------------------------------------------------------------------------

CSV_COLUMNS = ("t_s", "interval_s", "rss_mb", "offered_per_s", "admitted_per_s", "p50_ms",
               "p99_ms", "fit_p50_ms", "fit_p99_ms", "simulate_p50_ms", "simulate_p99_ms",
               "lateness_p99_ms", "server_cores", "generator_cores", "loadavg_1m", "answers")


def write_csv(path, series):
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(CSV_COLUMNS)
        for row in series:
            out.writerow([json.dumps(row["answers"], sort_keys=True) if c == "answers" else
                          "" if row.get(c) is None else f"{row[c]:.6g}" for c in CSV_COLUMNS])


def soak_title(report):
    return (f"radalign-server, {report['started']}: {report['rate']:.0f} requests/s offered, "
            f"{report['rate'] / report['capacity']['admitted_per_s']:.2g}× the "
            f"{report['capacity']['admitted_per_s']:.0f} admitted/s it took at saturation")


def plot(path, series, deadline_s, warmup_s, title):
    import matplotlib
    matplotlib.use("Agg")  # no display on a server
    import matplotlib.pyplot as plt

    t = [r["t_s"] for r in series]
    fig, (ax_rss, ax_p99) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    rss = [r["rss_mb"] for r in series]
    ax_rss.plot(t, rss, "-", color="C0", lw=1.2, label="VmRSS")
    steady = ml.median([r["rss_mb"] for r in series if r["t_s"] > warmup_s])
    if steady:
        ax_rss.axhspan(steady * (1 - RSS_BAND), steady * (1 + RSS_BAND), color="C0", alpha=0.12,
                       label=f"±{RSS_BAND:.0%} of the median after warm-up")
    ax_rss.set_ylabel("server RSS, MB")
    ax_rss.set_ylim(bottom=0)
    ax_rss.legend(loc="lower right", fontsize=8)
    # p50 of both kinds together would flip between a Fit's and a Simulate's: one p99 a kind.
    for key, color, width, name in (("p99_ms", "C3", 2.5, "p99, all admitted"),
                                    ("simulate_p99_ms", "C1", 1.0, "p99, Simulate"),
                                    ("fit_p99_ms", "C2", 1.0, "p99, Fit")):
        ax_p99.plot(t, [math.nan if r[key] is None else r[key] for r in series], "-", lw=width,
                    color=color, label=name)
    ax_p99.axhline(deadline_s * 1000, color="k", ls="--", lw=0.8, label="deadline")
    ax_p99.set_yscale("log")
    ax_p99.set_ylabel("latency, ms")
    ax_p99.set_xlabel("time since the open loop started, s")
    ax_p99.legend(loc="lower right", fontsize=7, ncol=3)
    for ax in (ax_rss, ax_p99):
        ax.axvline(warmup_s, color="0.6", lw=0.8, ls=":")
        ax.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def fmt_ms(value):
    return "–" if value is None else load.fmt_us(value * 1000.0)


def soak_markdown(report, warmup_s, duration_s):
    """The soak's figures: answers by kind, transport and status, and RSS, p99 and CPU after
    warm-up, by thirds (the trend the verdict reads)."""
    series = report["series"]
    steady = [r for r in series if warmup_s < r["t_s"] <= duration_s]
    third = max(len(steady) // 3, 1)
    parts = {"first third": steady[:third], "middle": steady[third:-third] or steady,
             "last third": steady[-third:]}
    out = [f"capacity {report['capacity']['admitted_per_s']:.1f} admitted/s (closed loop), "
           f"offered {report['rate']:.1f}/s for {duration_s:g} s; load average "
           f"{report['loadavg_at_start']} at the start, {report['loadavg_at_end']} at the end\n",
           "| kind / transport | sent | admitted | refused (429) | other |", "|---|---|---|---|---|"]
    for key, codes in sorted(report["client_answers"].items()):
        ok = sum(n for c, n in codes.items() if c in ml.ADMITTED)
        refused = sum(n for c, n in codes.items() if c in ml.REFUSED)
        other = {c: n for c, n in codes.items() if c not in ml.ADMITTED | ml.REFUSED}
        out.append(f"| {key} | {sum(codes.values())} | {ok} | {refused} | {other or 0} |")
    out += ["", "Medians of the intervals' figures (min–max for RSS and the load):\n",
            "| after warm-up | RSS, MB | p99 | Fit p50 | Fit p99 | Simulate p50 | "
            "Simulate p99 | admitted/s | offered/s | server cores | generator cores "
            "(max) | lateness p99 (max), ms | load 1 min |", "|---" * 13 + "|"]
    for name, rs in parts.items():
        def med(key):
            return ml.median([r.get(key) for r in rs])
        out.append(f"| {name} | {min(r['rss_mb'] for r in rs):.1f}–"
                   f"{max(r['rss_mb'] for r in rs):.1f} | {fmt_ms(med('p99_ms'))} | "
                   f"{fmt_ms(med('fit_p50_ms'))} | {fmt_ms(med('fit_p99_ms'))} | "
                   f"{fmt_ms(med('simulate_p50_ms'))} | {fmt_ms(med('simulate_p99_ms'))}"
                   f" | {med('admitted_per_s'):.1f} | {med('offered_per_s'):.1f} | "
                   f"{med('server_cores'):.2f} | {max(r['generator_cores'] for r in rs):.2f} | "
                   f"{max(r['lateness_p99_ms'] or 0 for r in rs):.1f} | "
                   f"{min(r['loadavg_1m'] for r in rs):.1f}–"
                   f"{max(r['loadavg_1m'] for r in rs):.1f} |")
    out.append("\nverdict: " + ("; ".join(report["problems"]) or "passed"))
    return "\n".join(out)


# --- scheduling --------------------------------------------------------------------------------

async def scheduling_cell(server, mix, args, fixed_rate):
    """Capacity, then the fixed offered rate (the first capacity's share when not yet set)."""
    probe = server_probe(server["pid"])
    client = new_client(server, mix, args)
    saturated, _ = await capacity_phase(client, args, probe)
    await client.close()
    rate = fixed_rate or args.fixed_fraction * saturated["admitted_per_s"]
    load.wait_idle(server["http"])
    client = new_client(server, mix, args)
    fixed, series = await open_phase(client, rate, args.fixed_s, args, probe)
    await client.close()
    fixed["answers"] = client_answers(client.record.totals)
    fixed["lateness_p99_ms_max"] = max(r["lateness_p99_ms"] or 0.0 for r in series)
    return {"saturation": saturated, "fixed": fixed, "fixed_rate": rate}


def compare_scheduling(args, mix, workdir):
    cells, fixed_rate = [], None
    for repeat in range(args.repeats):
        for policy in (("normal", "batch") if repeat % 2 == 0 else ("batch", "normal")):
            server = start_server(args, workdir, ["--scheduling", policy],
                                  f"server-{policy}-{repeat}")
            try:
                cell = asyncio.run(scheduling_cell(server, mix, args, fixed_rate))
            finally:
                load.stop(server["proc"])
            fixed_rate = cell["fixed_rate"]
            cell.update(policy=policy, repeat=repeat, loadavg=loadavg())
            cells.append(cell)
            log(f"repeat {repeat} {policy}: {cell['saturation']['admitted_per_s']:.1f}/s "
                f"saturated; at {fixed_rate:.1f}/s Fit p50 {cell['fixed']['fit_p50_ms']:.2f} "
                f"ms p99 {cell['fixed']['fit_p99_ms']:.1f} ms; load {cell['loadavg']}")
    return cells


SCHEDULING_FIGURES = (("saturation", "admitted_per_s", "admitted/s at saturation"),
                      ("saturation", "fit_p50_ms", "Fit p50 at saturation, ms"),
                      ("saturation", "fit_p99_ms", "Fit p99 at saturation, ms"),
                      ("saturation", "simulate_p50_ms", "Simulate p50 at saturation, ms"),
                      ("saturation", "simulate_p99_ms", "Simulate p99 at saturation, ms"),
                      ("fixed", "fit_p50_ms", "Fit p50 at the fixed rate, ms"),
                      ("fixed", "fit_p99_ms", "Fit p99 at the fixed rate, ms"),
                      ("fixed", "simulate_p50_ms", "Simulate p50 at the fixed rate, ms"),
                      ("fixed", "simulate_p99_ms", "Simulate p99 at the fixed rate, ms"))


def scheduling_markdown(cells):
    by = {(c["policy"], c["repeat"]): c for c in cells}
    repeats = sorted({c["repeat"] for c in cells})
    out = [f"Medians over {len(repeats)} repeats (each a fresh server); batch / normal is the "
           "ratio within each repeat, median (range).\n",
           "| figure | normal | batch | batch / normal |", "|---|---|---|---|"]
    for phase, key, name in SCHEDULING_FIGURES:
        values = {p: [by[(p, r)][phase][key] for r in repeats] for p in ("normal", "batch")}
        ratios = [b / n for b, n in zip(values["batch"], values["normal"]) if n]
        out.append(f"| {name} | {ml.median(values['normal']):.4g} | "
                   f"{ml.median(values['batch']):.4g} | {ml.median(ratios):.3f} "
                   f"({min(ratios):.3f}–{max(ratios):.3f}) |")
    return "\n".join(out)


# --- main --------------------------------------------------------------------------------------

def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add = parser.add_argument
    add("--build", type=pathlib.Path, default=REPO / "build")
    add("--server", type=pathlib.Path, help="radalign-server (default BUILD/server/...)")
    add("--server-arg", action="append", default=[], help="an extra server argument")
    add("--attach-grpc", help="HOST:PORT of a running server (with --attach-http, --attach-pid)")
    add("--attach-http")
    add("--attach-pid", type=int)
    add("--out", type=pathlib.Path, help="output directory (default: a new temp dir)")
    add("--duration", type=float, default=600.0, help="seconds of the open loop")
    add("--warmup-s", type=float, default=60.0, help="RSS and p99 are judged after it")
    add("--interval", type=float, default=5.0, help="seconds per sample")
    add("--capacity-s", type=float, default=30.0, help="seconds of the closed loop")
    add("--concurrency", type=int, default=32, help="callers of the closed loop")
    add("--factor", type=float, default=2.0, help="offered rate / capacity")
    add("--rate", type=float, help="offered rate instead of factor x capacity")
    add("--deadline-s", type=float, default=60.0,
        help="every request's deadline (the CLI's default)")
    add("--fit-share", type=float, default=0.5, help="the share of Fit requests")
    add("--grpc-share", type=float, default=0.5, help="the share sent over gRPC")
    add("--simulate", default=SMALL_STUDY, help="the Simulate request (JSON, scalar fields)")
    add("--grpc-channels", type=int, default=4)
    add("--http-connections", type=int, default=512, help="the generator's HTTP connections")
    add("--server-cpus", help="taskset --cpu-list for the server")
    add("--generator-cpus", help="CPU list for this generator (sched_setaffinity)")
    add("--generator-cgroup", default="radalign-soak-generator",
        help="cpu cgroup for this generator ('' for none)")
    add("--generator-shares", type=int, default=8192, help="its cpu.shares")
    add("--report", type=pathlib.Path, help="print the Markdown of a soak.json and exit")
    add("--plot", type=pathlib.Path, help="with --report: draw its PNG again, here")
    add("--compare-scheduling", action="store_true")
    add("--repeats", type=int, default=3, help="with --compare-scheduling")
    add("--fixed-fraction", type=float, default=0.5, help="fixed rate / the first capacity")
    add("--fixed-s", type=float, default=30.0, help="seconds at the fixed rate")
    return parser.parse_args()


def cpu_list(text):
    cpus = set()
    for part in text.split(","):
        low, _, high = part.partition("-")
        cpus.update(range(int(low), int(high or low) + 1))
    return cpus


def describe(args, server_bin):
    tree = subprocess.run(["git", "-C", str(REPO), "describe", "--always", "--dirty"],
                          capture_output=True, text=True).stdout.strip()
    version = subprocess.run([str(server_bin), "--version"], capture_output=True,
                             text=True).stdout.strip() if server_bin.is_file() else "attached"
    return {"started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
            "tree": tree, "server": f"{version} ({server_bin})", "nproc": os.cpu_count(),
            "loadavg_at_start": loadavg(), "args": {k: str(v) for k, v in vars(args).items()}}


def run_soak(args, mix, frame, workdir, report):
    server = attached_server(args) if args.attach_http else start_server(args, workdir)
    try:
        problems = check_answers(server, mix, frame, json.loads(args.simulate))
        if problems:
            sys.exit("wrong answers before the load: " + "; ".join(problems))
        result = asyncio.run(soak(server, mix, args))
    finally:
        if server["proc"]:
            load.stop(server["proc"])
    report.update(result, mix=mix.describe(), loadavg_at_end=loadavg())
    report["problems"] = counts_problems(result) + verdict(
        result["series"], result["totals"], args.deadline_s, args.warmup_s, args.duration,
        result["rate"])
    write_csv(workdir / "soak.csv", result["series"])
    plot(workdir / "soak.png", result["series"], args.deadline_s, args.warmup_s,
         soak_title(report))
    print(soak_markdown(report, args.warmup_s, args.duration))
    return report["problems"]


def main():
    args = parse_args()
    if args.report:
        report = json.loads(args.report.read_text())
        if "cells" in report:
            print(scheduling_markdown(report["cells"]))
        else:
            print(soak_markdown(report, args.warmup_s, args.duration))
        if args.plot:
            plot(args.plot, report["series"], args.deadline_s, args.warmup_s, soak_title(report))
        return 0
    if args.generator_cpus:
        os.sched_setaffinity(0, cpu_list(args.generator_cpus))  # before gRPC starts its threads
    workdir = args.out or pathlib.Path(tempfile.mkdtemp(prefix="radalign-soak-"))
    workdir.mkdir(parents=True, exist_ok=True)
    log(f"work directory {workdir}")
    mix, frame = make_mix(args.build, workdir, args)
    report = describe(args, args.server or args.build / "server/radalign-server")
    with contextlib.ExitStack() as stack:
        if args.generator_cgroup:
            group = stack.enter_context(own_cpu_cgroup(args.generator_cgroup,
                                                       args.generator_shares))
            report["generator_cgroup"] = str(group) if group else None
        report["generator_cpus"] = sorted(os.sched_getaffinity(0))
        return measure(args, mix, frame, workdir, report)


def measure(args, mix, frame, workdir, report):
    if args.compare_scheduling:
        report["cells"] = compare_scheduling(args, mix, workdir)
        (workdir / "scheduling.json").write_text(json.dumps(report, indent=1))
        print(scheduling_markdown(report["cells"]))
        return 0
    try:
        problems = run_soak(args, mix, frame, workdir, report)
    finally:
        (workdir / "soak.json").write_text(json.dumps(report, indent=1))
    for problem in problems:
        log("FAIL: " + problem)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
