"""The Markdown report of bench/load.py: medians over the repeats, and the ratios to the peer
measured in the same repeat."""

import math
import statistics

STAGES = ("decode", "compute", "encode")
SIZES = {"1200": "fit_1200", "100k": "fit_100k"}

def med(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    return statistics.median(values) if values else float("nan")


def span(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    return f"{min(values):.4g}–{max(values):.4g}" if values else "–"


def fmt_us(us):
    if us is None or math.isnan(us):
        return "–"
    if abs(us) >= 1e6:
        return f"{us / 1e6:.3g} s"
    return f"{us / 1000:.3g} ms" if abs(us) >= 1000 else f"{us:.3g} µs"


def rate(r):
    """Fits per second in steady state: the server's mid-run count, or the peer's count / time."""
    return r["server_rps"] if "server_rps" in r else r["steady_rps"]


def markdown(results, answers, args):
    out = []
    cells = {}
    for r in results:
        cells.setdefault((r["transport"], r["size"], r["concurrency"]), []).append(r)
    order = sorted(cells, key=lambda k: (k[0] == "peer", k[0], k[1] != "1200", k[2]))

    out.append("Answers (fit_1200 is fit_noisy_raw.json's request), largest difference of the "
               "three biases:\n")
    out.append("| request | radalign HTTP vs gRPC | radalign vs peer | radalign vs expected "
               "| peer vs expected |")
    out.append("|---|---|---|---|---|")
    for size, a in (answers or {}).items():
        expected = "– | –"
        if "radalign_vs_expected_arcsec" in a:
            expected = (f"{a['radalign_vs_expected_arcsec']:.1e}″ | "
                        f"{a['peer_vs_expected_arcsec']:.1e}″")
        out.append(f"| fit_{size} | {a['http_vs_grpc_arcsec']:.1e}″ | "
                   f"{a['radalign_vs_peer_arcsec']:.1e}″ | {expected} |")

    repeats = max((r["repeat"] for r in results), default=0) + 1
    out.append(f"\nThroughput and latency, medians over {repeats} repeats. fits/s is the "
               "server's own count over the middle of the run (radalign) or requests / time "
               "(peer); the client's figure is wrk's or h2load's. † = fewer answers than 2 × C "
               "in a run: the latencies are those of the first requests, not of a steady "
               "state.\n")
    out.append("| transport | request | C | fits/s | range | client fits/s | p50 | p99 | "
               "answers | failed | server cores | generator cores | other cores |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key in order:
        transport, size, c = key
        rs = cells[key]
        mark = "" if all(r["latency_steady"] for r in rs) else " †"
        out.append(
            f"| {transport} | fit_{size} | {c} | {med([rate(r) for r in rs]):.4g} | "
            f"{span([rate(r) for r in rs])} | {med([r['client_rps'] for r in rs]):.4g} | "
            f"{fmt_us(med([r['p50_us'] for r in rs]))}{mark} | "
            f"{fmt_us(med([r['p99_us'] for r in rs]))}{mark} | "
            f"{sum(r['done'] for r in rs)} | "
            f"{sum(r['failed'] + r.get('server_failures', 0) for r in rs)} | "
            f"{med([r['target_cores'] for r in rs]):.2f} | "
            f"{med([r['generator_cores'] for r in rs]):.2f} | "
            f"{med([r['other_cores'] for r in rs]):.2f} |")

    out.append("\nWhere a Fit's time goes in the server: means per request over the middle of "
               "each run "
               "(wall time on the worker; medians over the repeats). decode, compute and encode "
               "are radalign_request_stage_seconds; handling is grpc_server_handling_seconds or "
               "http_request_duration_seconds (Fit route); handling − stages is the wait for a "
               "worker and the adapter's own work; client − handling (C = 1 only: the client's "
               "mean covers the whole run) is the rest of the round trip (client, kernel, "
               "framing, gRPC's receive of the message).\n")
    out.append("| transport | request | C | decode | compute | encode | handling "
               "| handling − stages | client mean | client − handling |")
    out.append("|---|---|---|---|---|---|---|---|---|---|")
    for key in order:
        transport, size, c = key
        if transport == "peer":
            continue
        rs = cells[key]
        stage = {s: med([r["stage_us"][s] for r in rs]) for s in STAGES}
        out.append(
            f"| {transport} | fit_{size} | {c} | {fmt_us(stage['decode'])} | "
            f"{fmt_us(stage['compute'])} | {fmt_us(stage['encode'])} | "
            f"{fmt_us(med([r['handling_us'] for r in rs]))} | "
            f"{fmt_us(med([r['handling_us'] - sum(r['stage_us'].values()) for r in rs]))} | "
            f"{fmt_us(med([r['mean_us'] for r in rs]))} | "
            f"{fmt_us(med([r['mean_us'] - r['handling_us'] for r in rs])) if c == 1 else '–'} |")

    out.append("\nAgainst the peer at C = 8: the ratio of the fits/s above within each repeat, "
               "median (range) over the repeats.\n")
    out.append("| request | peer fits/s | gRPC / peer | ≥ 100× | HTTP JSON / peer | ≥ 30× |")
    out.append("|---|---|---|---|---|---|")
    for size in SIZES:
        peer = {r["repeat"]: r for r in cells.get(("peer", size, 8), [])}
        if not peer:
            continue
        ratios = {}
        for transport in ("grpc", "http"):
            ratios[transport] = [rate(o) / rate(peer[o["repeat"]])
                                 for o in cells.get((transport, size, 8), [])
                                 if o["repeat"] in peer and rate(peer[o["repeat"]]) > 0]
        g, h = med(ratios["grpc"]), med(ratios["http"])
        out.append(f"| fit_{size} | {med([rate(r) for r in peer.values()]):.4g} | "
                   f"{g:.0f}× ({span(ratios['grpc'])}) | {'met' if g >= 100 else 'not met'} | "
                   f"{h:.0f}× ({span(ratios['http'])}) | {'met' if h >= 30 else 'not met'} |")
    return "\n".join(out)
