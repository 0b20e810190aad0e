-- wrk script: POST the file named by $RADALIGN_BODY as application/json on every request, and end
-- with one JSON line (prefix "wrk-json ") that bench/load.py reads: requests, duration, errors,
-- and latency percentiles in microseconds.
--   RADALIGN_BODY=request.json wrk -t2 -c8 -d5s --latency -s bench/wrk_post.lua \
--     http://127.0.0.1:8080/v1/alignment:fit

local path = os.getenv("RADALIGN_BODY")
if path == nil then error("set RADALIGN_BODY to the request file") end
local file = assert(io.open(path, "rb"))
-- Set at load time, so that wrk's default init formats one static request for all connections.
wrk.method = "POST"
wrk.body = file:read("*a")
file:close()
wrk.headers["Content-Type"] = "application/json"

function done(summary, latency, requests)
  local e = summary.errors
  io.write(string.format(
    'wrk-json {"requests": %d, "duration_us": %d, "bytes": %d, "connect_errors": %d, ' ..
    '"read_errors": %d, "write_errors": %d, "status_errors": %d, "timeouts": %d, ' ..
    '"p50_us": %d, "p90_us": %d, "p99_us": %d, "max_us": %d, "mean_us": %.1f}\n',
    summary.requests, summary.duration, summary.bytes, e.connect, e.read, e.write, e.status,
    e.timeout, latency:percentile(50), latency:percentile(90), latency:percentile(99),
    latency.max, latency.mean))
end
