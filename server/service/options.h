// radalign-server's settings: command-line flags, each with a RADALIGN_* environment variable
// (API.md "Operations"). A flag beats its variable, which beats the default.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "api/error.h"

namespace radalign::service {

struct ServerOptions {
  std::string grpc_listen = "127.0.0.1:50051";  // HOST:PORT; port 0 picks a free one
  std::string http_listen = "127.0.0.1:8080";
  int workers = 0;                             // compute threads; 0: one per core
  int max_queued = 256;                        // requests waiting for a worker
  std::uint64_t max_message_bytes = 64 << 20;  // gRPC receive limit = HTTP body limit
  double drain_timeout_s = 20.0;               // SIGTERM: wait this long, then cancel
  double header_timeout_s = 30.0;              // HTTP: a request header, and keep-alive idle
  double read_timeout_s = 60.0;                // HTTP: a request body, and writing a response
  int http_threads = 1;                        // HTTP I/O threads
  int simulate_threads = 1;                    // threads of one Simulate's Monte Carlo
  bool log_requests = true;                    // one logfmt line per request on stderr
  // The threads' Linux scheduling policy: SCHED_BATCH (true) or SCHED_OTHER. README "Operations".
  bool batch_scheduling = false;
  // Connections (README "Overload", "Connections"). 0: the default that the descriptor limit
  // allows.
  int max_http_connections = 0;
  std::uint64_t http_body_bytes_in_flight =
      0;  // HTTP bodies being received; 0: 4 x max_message_bytes
  double grpc_max_connection_idle_s = 120.0;      // gRPC: GOAWAY to a connection without calls
  double grpc_max_connection_age_s = 3600.0;      // gRPC: GOAWAY to any connection this old, then
  double grpc_max_connection_age_grace_s = 30.0;  // this long for its calls before closing it
  std::uint64_t grpc_memory_quota_bytes = 1ull << 30;  // gRPC's grpc::ResourceQuota
  // Security (README "Security"); empty: off.
  std::string tls_cert;          // PEM certificate chain: TLS on both API listeners
  std::string tls_key;           // its PEM private key (with tls_cert)
  std::string tls_client_ca;     // PEM CAs: clients must present a certificate they signed
  std::string auth_tokens_file;  // bearer tokens, one a line, for Fit and Simulate
  std::string metrics_listen;    // HOST:PORT: /metrics on its own plain-HTTP listener
  // Caps on one request's estimated cost (api::Limits; README "Overload"); 0: none.
  double max_request_cpu_s = 30.0;
  std::uint64_t max_request_memory_bytes = std::uint64_t{512} << 20;
  std::uint64_t max_response_bytes = std::uint64_t{64} << 20;
  // The estimated cost admitted at once (service/admission.h); 0: none.
  double budget_cpu_s = 120.0;
  std::uint64_t budget_memory_bytes = std::uint64_t{768} << 20;
  int fit_workers = -1;  // workers kept for Fit; -1: a quarter, at least one of two or more
};

struct ParsedCommandLine {
  enum class Action { kRun, kHelp, kVersion } action = Action::kRun;
  ServerOptions options;
};

// `environment` returns a variable's value, or std::nullopt when it is unset.
using Environment = std::function<std::optional<std::string>(const std::string& name)>;

api::Result<ParsedCommandLine> ParseCommandLine(const std::vector<std::string>& args,
                                                const Environment& environment);

// The --help text: every flag with its variable and default.
std::string Usage();

// HOST:PORT, with [v6]:PORT; the host without brackets.
struct HostPort {
  std::string host;
  std::string port;
};
api::Result<HostPort> SplitHostPort(const std::string& address, const std::string& what);
// host:port again, with brackets for an IPv6 host.
std::string JoinHostPort(const std::string& host, int port);

}  // namespace radalign::service
