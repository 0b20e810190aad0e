#!/usr/bin/env python3
"""The Fit service a Python user would write instead of radalign-server: the load benchmark's peer.

    /usr/bin/python3 bench/peer_service.py [--listen HOST:PORT]      (default 127.0.0.1:0)

POST /v1/alignment:fit takes the same FitRequest JSON as radalign (proto3 JSON, lowerCamelCase)
and answers {"bias": {"epsilonRad", "tauRad", "betaARad"}, "samples", "evaluations",
"termination"}. The fit is bench/peer_scipy.py's: numpy arrays from the request, the plain objective
of ALIGNMENT.md eq. 8, J(theta) = sum_k |A^T(nominal + theta) a_k - b_k|^2, evaluated over every
sample at every evaluation (vectorised numpy, no one-pass reduction), minimised by
scipy.optimize.minimize(method="Nelder-Mead") with radalign's step and tolerances.

The standard library's ThreadingHTTPServer (one thread per connection, HTTP/1.1 keep-alive) serves
it. Debian packages only: /usr/bin/python3, python3-numpy, python3-scipy. Prints "http listening on
HOST:PORT" once it accepts connections, as radalign-server does, so bench/load.py starts both the
same way. Binds where --listen says; use loopback.
"""

import argparse
import http.server
import json
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import peer_scipy  # noqa: E402  (the fit itself, shared with the in-process comparison)

ROUTE = "/v1/alignment:fit"
MAX_BODY_BYTES = 64 << 20  # radalign's default body limit


class Handler(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive, as load generators and real clients expect

    def do_POST(self):
        if self.path != ROUTE:
            return self.reply(404, {"code": 5, "message": f"{self.path}: no such route"})
        try:
            length = int(self.headers.get("Content-Length", ""))
        except ValueError:
            return self.reply(411, {"code": 3, "message": "Content-Length required"})
        if length > MAX_BODY_BYTES:
            return self.reply(413, {"code": 8, "message": f"body over {MAX_BODY_BYTES} bytes"})
        body = self.rfile.read(length)
        try:
            nominal, a, b = peer_scipy.arrays_from_request(json.loads(body))
        except (ValueError, KeyError, TypeError) as e:  # what a plain json/numpy service catches
            return self.reply(400, {"code": 3, "message": f"bad request: {e!r}"})
        if len(a) < 3:
            return self.reply(400, {"code": 3, "message": "tracks: fewer than 3 samples"})
        result = peer_scipy.fit(nominal, a, b)
        self.reply(200, {
            "bias": {"epsilonRad": float(result.x[0]), "tauRad": float(result.x[1]),
                     "betaARad": float(result.x[2])},
            "samples": len(a),
            "evaluations": int(result.nfev),
            "termination": str(result.message),
        })

    def do_GET(self):
        self.reply(404 if self.path != ROUTE else 405,
                   {"code": 5 if self.path != ROUTE else 12, "message": f"GET {self.path}"})

    def reply(self, status, obj):
        data = json.dumps(obj).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, format, *args):  # no per-request line: it would cost the peer time
        pass


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--listen", default="127.0.0.1:0", help="HOST:PORT; port 0 = a free one")
    args = parser.parse_args()
    host, _, port = args.listen.rpartition(":")
    server = http.server.ThreadingHTTPServer((host, int(port)), Handler)
    server.daemon_threads = True
    print(f"http listening on {server.server_address[0]}:{server.server_address[1]}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
