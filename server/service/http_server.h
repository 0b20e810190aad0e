// The HTTP/1.1 adapter on Boost.Beast 1.74 (after example/advanced/server/advanced_server.cpp):
// a strand per connection, a fresh parser per request with the body limit, a timeout on every read
// and write, keep-alive, and "Expect: 100-continue" answered so that curl does not wait for a
// second before it sends a large body. A body's buffer grows as its bytes arrive, never to the
// announced Content-Length at once, and the connections and the bytes of bodies being received
// are capped; after an accept error (EMFILE) the acceptor backs off instead of spinning. The I/O
// threads only move bytes; decoding the JSON, computing and encoding run on the shared worker pool
// (JsonFit / JsonSimulate).
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "api/error.h"
#include "service/context.h"
#include "service/tls.h"

namespace radalign::service {

struct HttpOptions {
  std::uint64_t body_limit_bytes = 64 << 20;
  std::chrono::milliseconds header_timeout{30'000};  // also the keep-alive idle time
  std::chrono::milliseconds read_timeout{60'000};    // the body, and writing the response
  int threads = 1;                                   // I/O threads
  int max_connections = 10'000;  // beyond, a new connection gets a 503 and is closed
  // Bodies grow as their bytes arrive; past this total over all connections a request gets 429.
  std::uint64_t body_bytes_in_flight = 256 << 20;
  bool api_routes = true;     // Fit and Simulate (false on the --metrics-listen listener)
  bool metrics_route = true;  // /metrics (false on the API listener with --metrics-listen)
};

class HttpServer {
 public:
  HttpServer(const ServiceContext& context, const HttpOptions& options);
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;
  ~HttpServer();  // Stop()

  // Binds and listens on host:port (port 0: a free one); returns the bound port.
  api::Result<int> Listen(const std::string& host, const std::string& port);
  void Start();
  // HTTPS from now on: connections accepted after this call use these files (checked: an error
  // names the flag), those already open keep theirs. Before Start, and on SIGHUP.
  std::optional<api::Error> SetTls(const TlsFiles& files);
  // Draining: idle connections are closed, every response says "Connection: close", and Fit and
  // Simulate are refused (503 UNAVAILABLE, by the context's ready flag). The listener stays open so
  // that probes and scrapes still see /readyz 503 and the last metrics.
  void BeginDrain();
  // Closes the listener and every connection, and stops the I/O threads.
  void Stop();

 private:
  class Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace radalign::service
