"""A mixed load of Fit and Simulate over gRPC and HTTP, open-loop or closed-loop (bench/soak.py).

One asyncio loop drives both transports: gRPC through grpcio's aio channels with raw bytes (no
generated stubs), HTTP/1.1 through a pool of keep-alive connections of its own. Each request's
latency is taken from the moment it was due (open loop: its place in the schedule), so a late
generator shows as latency and as lateness, never as a lower offered rate hidden from the report.
"""

import asyncio
import math
import random
import resource
import struct
import time

import grpc

import load

GRPC_METHODS = {"fit": load.GRPC_FIT, "simulate": "/radalign.v1.AlignmentService/Simulate"}
HTTP_PATHS = {"fit": load.FIT_PATH, "simulate": load.HTTP_ROUTES["Simulate"]}
# Served; refused by admission (the only refusal a soak tolerates); anything else is an error.
ADMITTED = frozenset({"OK", "200"})
REFUSED = frozenset({"RESOURCE_EXHAUSTED", "429"})
# A kept connection idle this long is not reused: the server closes it at --header-timeout-s
# (30 s by default), and a request written into a closing connection would fail for nothing.
HTTP_IDLE_REUSE_S = 20.0
MAX_MESSAGE_BYTES = 64 << 20


def varint(value):
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


# SimulateRequest's scalar fields that a small study sets (proto/radalign/v1/alignment.proto).
SIMULATE_FIELDS = {"randomTargets": (4, "varint"), "durationS": (5, "double"),
                   "rateHz": (6, "double"), "seed": (8, "varint"),
                   "monteCarloRuns": (9, "varint")}


def encode_simulate(request):
    """The binary SimulateRequest of a JSON one that uses only SIMULATE_FIELDS."""
    out = bytearray()
    for name, value in request.items():
        if name not in SIMULATE_FIELDS:
            raise ValueError(f"{name}: not a field this encoder writes")
        number, kind = SIMULATE_FIELDS[name]
        if kind == "varint":
            out += varint(number << 3) + varint(int(value))
        else:
            out += varint(number << 3 | 1) + struct.pack("<d", float(value))
    return bytes(out)


class Mix:
    """The request bodies and a seeded sequence of (kind, transport) in the given shares."""

    def __init__(self, bodies, fit_share, grpc_share, seed=1):
        self.bodies = bodies  # {(kind, transport): bytes}
        self.fit_share, self.grpc_share = fit_share, grpc_share
        self.rng = random.Random(seed)

    def next(self):
        kind = "fit" if self.rng.random() < self.fit_share else "simulate"
        return kind, "grpc" if self.rng.random() < self.grpc_share else "http"

    def describe(self):
        return {"fit_share": self.fit_share, "grpc_share": self.grpc_share,
                "bytes": {f"{k}/{t}": len(b) for (k, t), b in self.bodies.items()}}


class HttpPool:
    """Keep-alive HTTP/1.1 connections to one server, at most `limit` at once."""

    def __init__(self, addr, limit):
        self.host, port = addr.rsplit(":", 1)
        self.port = int(port)
        self.idle = []  # (reader, writer, time it was put back)
        self.slots = asyncio.Semaphore(limit)
        self.opened = 0
        self.waited = 0  # requests that found every connection busy

    async def post(self, path, body, timeout_s):
        """The status as a string, or the name of the client-side failure."""
        if self.slots.locked():
            self.waited += 1
        head = (f"POST {path} HTTP/1.1\r\nHost: {self.host}\r\n"
                "Content-Type: application/json\r\n"
                f"grpc-timeout: {max(1, int(timeout_s * 1000))}m\r\n"
                f"Content-Length: {len(body)}\r\n\r\n").encode()
        async with self.slots:
            try:
                reader, writer = await self._connection()
            except OSError as e:  # refused or out of descriptors: an answer, not a crash
                return f"http_connect_{type(e).__name__}"
            try:
                writer.write(head + body)
                status, keep = await asyncio.wait_for(self._response(reader), timeout_s + 5)
            except (OSError, EOFError, asyncio.IncompleteReadError, asyncio.TimeoutError,
                    ValueError) as e:
                writer.close()
                return f"http_{type(e).__name__}"
            if keep:
                self.idle.append((reader, writer, time.monotonic()))
            else:
                writer.close()
            return status

    async def _connection(self):
        while self.idle:
            reader, writer, since = self.idle.pop()
            if time.monotonic() - since < HTTP_IDLE_REUSE_S:
                return reader, writer
            writer.close()
        self.opened += 1
        return await asyncio.open_connection(self.host, self.port)

    @staticmethod
    async def _response(reader):
        head = await reader.readuntil(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = lines[0].split(" ")[1]
        headers = {}
        for line in lines[1:]:
            if ":" in line:
                name, value = line.split(":", 1)
                headers[name.strip().lower()] = value.strip()
        if "content-length" not in headers:
            raise ValueError("answer without Content-Length")
        await reader.readexactly(int(headers["content-length"]))
        return status, headers.get("connection", "").lower() != "close"

    def close(self):
        for _, writer, _ in self.idle:
            writer.close()
        self.idle.clear()


class Client:
    """Sends one request of a kind over a transport; records its outcome in `record`."""

    def __init__(self, grpc_addr, http_addr, mix, deadline_s, grpc_channels=4,
                 http_connections=512):
        options = [("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
                   ("grpc.max_send_message_length", MAX_MESSAGE_BYTES)]
        # Distinct arguments give distinct connections, so that gRPC's load spreads over them.
        self.channels = [grpc.aio.insecure_channel(grpc_addr, options=options +
                                                   [("radalign.bench.channel", i)])
                         for i in range(grpc_channels)]
        self.calls = [{kind: ch.unary_unary(method) for kind, method in GRPC_METHODS.items()}
                      for ch in self.channels]
        self.http = HttpPool(http_addr, http_connections)
        self.mix, self.deadline_s = mix, deadline_s
        self.record = Record()
        self.sent = 0

    async def send(self, kind, transport, due):
        """Sends one request due at loop time `due`; returns its status."""
        loop = asyncio.get_running_loop()
        self.sent += 1
        self.record.sent(transport, kind)
        lateness = loop.time() - due
        body = self.mix.bodies[(kind, transport)]
        if transport == "grpc":
            call = self.calls[self.sent % len(self.calls)][kind]
            try:
                await call(body, timeout=self.deadline_s)
                status = "OK"
            except grpc.aio.AioRpcError as e:
                status = e.code().name
        else:
            status = await self.http.post(HTTP_PATHS[kind], body, self.deadline_s)
        self.record.done(kind, transport, status, loop.time(), loop.time() - due, lateness)
        return status

    async def close(self):
        self.http.close()
        for channel in self.channels:
            await channel.close()


class Record:
    """Outcomes since the last interval, and totals over the whole run."""

    def __init__(self):
        self.totals = {}  # "kind/transport/status" -> count
        self.sent_by = {}  # "kind/transport" -> count
        self.admitted = []  # (loop time of the answer, latency in seconds, kind) of each admitted
        self.start_interval()

    def start_interval(self):
        self.latencies = {"fit": [], "simulate": []}  # admitted answers, seconds
        self.lateness = []
        self.statuses = {}
        self.sent_in_interval = 0

    def sent(self, transport, kind):
        key = f"{kind}/{transport}"
        self.sent_by[key] = self.sent_by.get(key, 0) + 1
        self.sent_in_interval += 1

    def done(self, kind, transport, status, when, latency_s, lateness_s):
        key = f"{kind}/{transport}/{status}"
        self.totals[key] = self.totals.get(key, 0) + 1
        self.statuses[status] = self.statuses.get(status, 0) + 1
        self.lateness.append(lateness_s)
        if status in ADMITTED:
            self.latencies[kind].append(latency_s)
            self.admitted.append((when, latency_s, kind))


def percentile(values, q):
    """Nearest-rank percentile; None for no values (JSON null, a gap in the plot)."""
    if not values:
        return None
    ordered = sorted(values)
    return ordered[max(1, math.ceil(q / 100.0 * len(ordered))) - 1]


def ms(seconds):
    return None if seconds is None else seconds * 1000.0


def interval_stats(record):
    """The figures of the interval that `record` holds; starts the next one."""
    both = record.latencies["fit"] + record.latencies["simulate"]
    stats = {"sent": record.sent_in_interval, "answers": dict(record.statuses),
             "admitted": len(both),
             "p50_ms": ms(percentile(both, 50)), "p99_ms": ms(percentile(both, 99)),
             "fit_p50_ms": ms(percentile(record.latencies["fit"], 50)),
             "fit_p99_ms": ms(percentile(record.latencies["fit"], 99)),
             "simulate_p50_ms": ms(percentile(record.latencies["simulate"], 50)),
             "simulate_p99_ms": ms(percentile(record.latencies["simulate"], 99)),
             "lateness_p99_ms": ms(percentile(record.lateness, 99))}
    record.start_interval()
    return stats


def own_cpu_s():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


async def open_loop(client, rate, duration_s, seed=7):
    """Poisson arrivals at `rate` per second for `duration_s`; waits for every answer."""
    loop = asyncio.get_running_loop()
    rng = random.Random(seed)
    pending = set()
    due = loop.time()
    end = due + duration_s
    while due < end:
        wait = due - loop.time()
        if wait > 0:
            await asyncio.sleep(wait)
        kind, transport = client.mix.next()
        task = asyncio.create_task(client.send(kind, transport, due))
        pending.add(task)
        task.add_done_callback(pending.discard)
        due += rng.expovariate(rate)
    if pending:
        await asyncio.wait(pending)


async def closed_loop(client, concurrency, duration_s, refused_pause_s=0.01):
    """`concurrency` callers, each sending its next request when the last is answered."""
    loop = asyncio.get_running_loop()
    end = loop.time() + duration_s

    async def caller():
        while loop.time() < end:
            kind, transport = client.mix.next()
            status = await client.send(kind, transport, loop.time())
            if status not in ADMITTED:
                await asyncio.sleep(refused_pause_s)  # a refusal is immediate: do not spin

    await asyncio.gather(*(caller() for _ in range(concurrency)))


async def sample_every(interval_s, client, probe, series, stop):
    """Appends one row of figures every interval_s until `stop` is set; probe() adds the server's."""
    loop = asyncio.get_running_loop()
    started = loop.time()
    last_t, last_cpu = started, own_cpu_s()
    while not stop.is_set():
        try:
            await asyncio.wait_for(stop.wait(), interval_s)
        except asyncio.TimeoutError:
            pass
        now, cpu = loop.time(), own_cpu_s()
        row = {"t_s": now - started, "interval_s": now - last_t, **interval_stats(client.record),
               "generator_cores": (cpu - last_cpu) / (now - last_t), **probe(now - last_t)}
        row["offered_per_s"] = row["sent"] / (now - last_t)
        row["admitted_per_s"] = row["admitted"] / (now - last_t)
        series.append(row)
        last_t, last_cpu = now, cpu


async def run_phase(client, load, interval_s, probe):
    """Runs load (a coroutine) while sampling; returns the rows of figures."""
    series, stop = [], asyncio.Event()
    sampler = asyncio.create_task(sample_every(interval_s, client, probe, series, stop))
    await load
    stop.set()
    await sampler
    return series


def summary(record, series, since, until):
    """Admitted answers per second and their p50/p99 between two loop times (a closed loop's
    ramp and cut left out), with the generator's busiest interval."""
    inside = [(lat, kind) for when, lat, kind in record.admitted if since <= when <= until]
    figures = {"admitted_per_s": len(inside) / (until - since),
               "generator_cores_max": max((r["generator_cores"] for r in series), default=None)}
    for name, kinds in (("", ("fit", "simulate")), ("fit_", ("fit",)),
                        ("simulate_", ("simulate",))):
        latencies = [lat for lat, kind in inside if kind in kinds]
        figures[f"{name}p50_ms"] = ms(percentile(latencies, 50))
        figures[f"{name}p99_ms"] = ms(percentile(latencies, 99))
    return figures


def median(values):
    values = sorted(v for v in values if v is not None)
    if not values:
        return None
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else 0.5 * (values[mid - 1] + values[mid])
