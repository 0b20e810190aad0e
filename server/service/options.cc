#include "service/options.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string_view>
#include <utility>

namespace radalign::service {
namespace {

using Setter = std::function<std::optional<std::string>(const std::string& value, ServerOptions*)>;

struct Flag {
  std::string_view name;  // "--grpc-listen"
  std::string_view env;   // "RADALIGN_GRPC_LISTEN"
  std::string_view value_name;
  std::string_view help;
  std::function<std::string(const ServerOptions&)> default_text;
  Setter set;  // the reason when the value is refused
};

template <class T>
std::optional<T> ParseNumber(std::string_view text) {
  T value{};
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return value;
}

Setter Integer(int ServerOptions::*field, int min, int max) {
  return [=](const std::string& value, ServerOptions* options) -> std::optional<std::string> {
    const auto parsed = ParseNumber<long long>(value);
    if (!parsed || *parsed < min || *parsed > max) {
      return "'" + value + "' is not an integer in [" + std::to_string(min) + ", " +
             std::to_string(max) + "]";
    }
    options->*field = static_cast<int>(*parsed);
    return std::nullopt;
  };
}

Setter Seconds(double ServerOptions::*field) {
  return [=](const std::string& value, ServerOptions* options) -> std::optional<std::string> {
    const auto parsed = ParseNumber<double>(value);
    if (!parsed || !std::isfinite(*parsed) || *parsed <= 0 || *parsed > 86400) {
      return "'" + value + "' is not a number of seconds in (0, 86400]";
    }
    options->*field = *parsed;
    return std::nullopt;
  };
}

Setter NonNegativeSeconds(double ServerOptions::*field) {
  return [=](const std::string& value, ServerOptions* options) -> std::optional<std::string> {
    const auto parsed = ParseNumber<double>(value);
    if (!parsed || !std::isfinite(*parsed) || *parsed < 0 || *parsed > 1e6) {
      return "'" + value + "' is not a number of seconds in [0, 1e6]";
    }
    options->*field = *parsed;
    return std::nullopt;
  };
}

Setter ByteCount(std::uint64_t ServerOptions::*field) {
  return [=](const std::string& value, ServerOptions* options) -> std::optional<std::string> {
    const auto parsed = ParseNumber<std::uint64_t>(value);
    constexpr std::uint64_t kMax = std::uint64_t{1} << 50;
    if (!parsed || *parsed > kMax) {
      return "'" + value + "' is not a byte count in [0, " + std::to_string(kMax) + "]";
    }
    options->*field = *parsed;
    return std::nullopt;
  };
}

Setter Address(std::string ServerOptions::*field) {
  return [=](const std::string& value, ServerOptions* options) -> std::optional<std::string> {
    auto split = SplitHostPort(value, "address");
    if (!split.ok()) return split.error().message;
    options->*field = value;
    return std::nullopt;
  };
}

Setter Bytes(std::uint64_t ServerOptions::*field, std::uint64_t min) {
  return [=](const std::string& value, ServerOptions* options) -> std::optional<std::string> {
    const auto parsed = ParseNumber<std::uint64_t>(value);
    constexpr std::uint64_t kMax = std::uint64_t{1} << 48;
    if (!parsed || (*parsed != 0 && *parsed < min) || *parsed > kMax) {
      return "'" + value + "' is 0 or not a byte count in [" + std::to_string(min) + ", " +
             std::to_string(kMax) + "]";
    }
    options->*field = *parsed;
    return std::nullopt;
  };
}

Setter Path(std::string ServerOptions::*field) {
  return [=](const std::string& value, ServerOptions* options) -> std::optional<std::string> {
    if (value.empty()) return std::string("an empty file name");
    options->*field = value;
    return std::nullopt;
  };
}

std::string Number(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", value);
  return buffer;
}

// The caps and budgets of README "Overload".
std::vector<Flag> OverloadFlags() {
  return {
      {"--max-request-cpu-s", "RADALIGN_MAX_REQUEST_CPU_S", "SECONDS",
       "refuse a request estimated to take more CPU (RESOURCE_EXHAUSTED, 429); 0: no cap",
       [](auto& o) { return Number(o.max_request_cpu_s); },
       NonNegativeSeconds(&ServerOptions::max_request_cpu_s)},
      {"--max-request-memory-bytes", "RADALIGN_MAX_REQUEST_MEMORY_BYTES", "BYTES",
       "refuse a request estimated to hold more memory while it runs; 0: no cap",
       [](auto& o) { return std::to_string(o.max_request_memory_bytes); },
       ByteCount(&ServerOptions::max_request_memory_bytes)},
      {"--max-response-bytes", "RADALIGN_MAX_RESPONSE_BYTES", "BYTES",
       "refuse a request whose answer is estimated larger (in JSON); 0: no cap",
       [](auto& o) { return std::to_string(o.max_response_bytes); },
       ByteCount(&ServerOptions::max_response_bytes)},
      {"--budget-cpu-s", "RADALIGN_BUDGET_CPU_S", "SECONDS",
       "estimated CPU seconds admitted at once; beyond: 429 with Retry-After; 0: no budget",
       [](auto& o) { return Number(o.budget_cpu_s); },
       NonNegativeSeconds(&ServerOptions::budget_cpu_s)},
      {"--budget-memory-bytes", "RADALIGN_BUDGET_MEMORY_BYTES", "BYTES",
       "estimated working memory admitted at once; 0: no budget",
       [](auto& o) { return std::to_string(o.budget_memory_bytes); },
       ByteCount(&ServerOptions::budget_memory_bytes)},
      {"--fit-workers", "RADALIGN_FIT_WORKERS", "N",
       "workers (and share of the budgets) kept for Fit; -1: a quarter, at least one of two",
       [](auto& o) { return std::to_string(o.fit_workers); },
       Integer(&ServerOptions::fit_workers, -1, 1024)},
  };
}

std::vector<Flag> ServiceFlags() {
  return {
      {"--grpc-listen", "RADALIGN_GRPC_LISTEN", "HOST:PORT",
       "gRPC address; port 0 picks a free port", [](auto& o) { return o.grpc_listen; },
       Address(&ServerOptions::grpc_listen)},
      {"--http-listen", "RADALIGN_HTTP_LISTEN", "HOST:PORT",
       "HTTP address; port 0 picks a free port", [](auto& o) { return o.http_listen; },
       Address(&ServerOptions::http_listen)},
      {"--workers", "RADALIGN_WORKERS", "N",
       "compute threads shared by both transports; 0: one per core",
       [](auto& o) { return std::to_string(o.workers); },
       Integer(&ServerOptions::workers, 0, 1024)},
      {"--max-queued", "RADALIGN_MAX_QUEUED", "N",
       "requests waiting for a worker; beyond: RESOURCE_EXHAUSTED (HTTP 429)",
       [](auto& o) { return std::to_string(o.max_queued); },
       Integer(&ServerOptions::max_queued, 1, 1'000'000)},
      {"--max-message-bytes", "RADALIGN_MAX_MESSAGE_BYTES", "BYTES",
       "largest gRPC request and HTTP body (HTTP 413 beyond)",
       [](auto& o) { return std::to_string(o.max_message_bytes); },
       [](const std::string& value, ServerOptions* o) -> std::optional<std::string> {
         const auto parsed = ParseNumber<std::uint64_t>(value);
         constexpr std::uint64_t kMax = std::numeric_limits<int>::max();  // gRPC takes an int
         if (!parsed || *parsed < 1024 || *parsed > kMax) {
           return "'" + value + "' is not a byte count in [1024, " + std::to_string(kMax) + "]";
         }
         o->max_message_bytes = *parsed;
         return std::nullopt;
       }},
      {"--drain-timeout-s", "RADALIGN_DRAIN_TIMEOUT_S", "SECONDS",
       "on SIGTERM/SIGINT, wait this long for requests in flight, then cancel them",
       [](auto& o) { return Number(o.drain_timeout_s); }, Seconds(&ServerOptions::drain_timeout_s)},
      {"--header-timeout-s", "RADALIGN_HEADER_TIMEOUT_S", "SECONDS",
       "HTTP: time to receive a request header; also the keep-alive idle time",
       [](auto& o) { return Number(o.header_timeout_s); },
       Seconds(&ServerOptions::header_timeout_s)},
      {"--read-timeout-s", "RADALIGN_READ_TIMEOUT_S", "SECONDS",
       "HTTP: time to receive a request body, and to write a response",
       [](auto& o) { return Number(o.read_timeout_s); }, Seconds(&ServerOptions::read_timeout_s)},
      {"--http-threads", "RADALIGN_HTTP_THREADS", "N", "HTTP I/O threads (they never compute)",
       [](auto& o) { return std::to_string(o.http_threads); },
       Integer(&ServerOptions::http_threads, 1, 256)},
      {"--simulate-threads", "RADALIGN_SIMULATE_THREADS", "N",
       "threads of one Simulate's Monte Carlo; 0: one per core",
       [](auto& o) { return std::to_string(o.simulate_threads); },
       Integer(&ServerOptions::simulate_threads, 0, 1024)},
      {"--scheduling", "RADALIGN_SCHEDULING", "normal|batch",
       "Linux policy of the threads: normal (SCHED_OTHER) or batch (SCHED_BATCH, no wake-up "
       "preemption)",
       [](auto& o) { return std::string(o.batch_scheduling ? "batch" : "normal"); },
       [](const std::string& value, ServerOptions* o) -> std::optional<std::string> {
         if (value != "batch" && value != "normal") return "'" + value + "' is not batch or normal";
         o->batch_scheduling = value == "batch";
         return std::nullopt;
       }},
      {"--log-requests", "RADALIGN_LOG_REQUESTS", "true|false",
       "one logfmt line per request on stderr",
       [](auto& o) { return std::string(o.log_requests ? "true" : "false"); },
       [](const std::string& value, ServerOptions* o) -> std::optional<std::string> {
         if (value == "true" || value == "1") {
           o->log_requests = true;
         } else if (value == "false" || value == "0") {
           o->log_requests = false;
         } else {
           return "'" + value + "' is not true or false";
         }
         return std::nullopt;
       }},
  };
}

// README "Connections": caps and timeouts of connections, per transport.
std::vector<Flag> ConnectionFlags() {
  return {
      {"--max-http-connections", "RADALIGN_MAX_HTTP_CONNECTIONS", "N",
       "HTTP connections held at once; beyond, a new one gets 503 and is closed; 0: 10000, or "
       "less when the descriptor limit is lower (a third of it)",
       [](auto& o) { return std::to_string(o.max_http_connections); },
       Integer(&ServerOptions::max_http_connections, 0, 1'000'000)},
      {"--http-body-bytes-in-flight", "RADALIGN_HTTP_BODY_BYTES_IN_FLIGHT", "BYTES",
       "HTTP request bodies being received, over all connections; beyond: 429; 0: 4 x "
       "--max-message-bytes",
       [](auto& o) { return std::to_string(o.http_body_bytes_in_flight); },
       Bytes(&ServerOptions::http_body_bytes_in_flight, 1024)},
      {"--grpc-max-connection-idle-s", "RADALIGN_GRPC_MAX_CONNECTION_IDLE_S", "SECONDS",
       "gRPC: close (GOAWAY) a connection that has had no call for this long",
       [](auto& o) { return Number(o.grpc_max_connection_idle_s); },
       Seconds(&ServerOptions::grpc_max_connection_idle_s)},
      {"--grpc-max-connection-age-s", "RADALIGN_GRPC_MAX_CONNECTION_AGE_S", "SECONDS",
       "gRPC: close (GOAWAY) any connection this old; clients reconnect",
       [](auto& o) { return Number(o.grpc_max_connection_age_s); },
       Seconds(&ServerOptions::grpc_max_connection_age_s)},
      {"--grpc-max-connection-age-grace-s", "RADALIGN_GRPC_MAX_CONNECTION_AGE_GRACE_S", "SECONDS",
       "gRPC: after that GOAWAY, time left to the calls in flight before the connection closes",
       [](auto& o) { return Number(o.grpc_max_connection_age_grace_s); },
       Seconds(&ServerOptions::grpc_max_connection_age_grace_s)},
      {"--grpc-memory-quota-bytes", "RADALIGN_GRPC_MEMORY_QUOTA_BYTES", "BYTES",
       "gRPC's resource quota: memory of its connections and messages; under pressure it closes "
       "idle connections, then cancels calls",
       [](auto& o) { return std::to_string(o.grpc_memory_quota_bytes); },
       [](const std::string& value, ServerOptions* o) -> std::optional<std::string> {
         const auto parsed = ParseNumber<std::uint64_t>(value);
         constexpr std::uint64_t kMin = 16 << 20, kMax = std::uint64_t{1} << 48;
         if (!parsed || *parsed < kMin || *parsed > kMax) {
           return "'" + value + "' is not a byte count in [" + std::to_string(kMin) + ", " +
                  std::to_string(kMax) + "]";
         }
         o->grpc_memory_quota_bytes = *parsed;
         return std::nullopt;
       }},
  };
}

// README "Security".
std::vector<Flag> SecurityFlags() {
  return {
      {"--tls-cert", "RADALIGN_TLS_CERT", "FILE",
       "PEM certificate chain: gRPC over TLS and HTTPS on the API listeners (with --tls-key)",
       [](auto&) { return std::string("none (plaintext)"); }, Path(&ServerOptions::tls_cert)},
      {"--tls-key", "RADALIGN_TLS_KEY", "FILE", "PEM private key of --tls-cert",
       [](auto&) { return std::string("none"); }, Path(&ServerOptions::tls_key)},
      {"--tls-client-ca", "RADALIGN_TLS_CLIENT_CA", "FILE",
       "PEM CA certificates: require and verify client certificates (mutual TLS)",
       [](auto&) { return std::string("none"); }, Path(&ServerOptions::tls_client_ca)},
      {"--auth-tokens-file", "RADALIGN_AUTH_TOKENS_FILE", "FILE",
       "bearer tokens, one a line: Fit and Simulate then need 'authorization: Bearer <token>'",
       [](auto&) { return std::string("none (no tokens)"); },
       Path(&ServerOptions::auth_tokens_file)},
      {"--metrics-listen", "RADALIGN_METRICS_LISTEN", "HOST:PORT",
       "serve /metrics (plain HTTP, with /healthz and /readyz) here and not on --http-listen",
       [](auto&) { return std::string("none (on --http-listen)"); },
       Address(&ServerOptions::metrics_listen)},
  };
}

const std::vector<Flag>& Flags() {
  static const std::vector<Flag> flags = [] {
    std::vector<Flag> all = ServiceFlags();
    for (Flag& flag : ConnectionFlags()) all.push_back(std::move(flag));
    for (Flag& flag : OverloadFlags()) all.push_back(std::move(flag));
    for (Flag& flag : SecurityFlags()) all.push_back(std::move(flag));
    return all;
  }();
  return flags;
}

// The flags that only make sense together.
std::optional<std::string> CheckCombinations(const ServerOptions& options) {
  if (options.tls_cert.empty() != options.tls_key.empty()) {
    return "--tls-cert and --tls-key: give both or neither";
  }
  if (!options.tls_client_ca.empty() && options.tls_cert.empty()) {
    return "--tls-client-ca: needs --tls-cert and --tls-key";
  }
  if (options.http_body_bytes_in_flight != 0 &&
      options.http_body_bytes_in_flight < options.max_message_bytes) {
    return "--http-body-bytes-in-flight: " + std::to_string(options.http_body_bytes_in_flight) +
           " is below --max-message-bytes (" + std::to_string(options.max_message_bytes) +
           "): the largest body could never be received";
  }
  return std::nullopt;
}

}  // namespace

api::Result<HostPort> SplitHostPort(const std::string& address, const std::string& what) {
  const auto colon = address.rfind(':');
  if (colon == std::string::npos || colon + 1 == address.size()) {
    return api::InvalidArgument(what + ": '" + address + "' is not HOST:PORT");
  }
  std::string host = address.substr(0, colon);
  const std::string port = address.substr(colon + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  } else if (host.find(':') != std::string::npos) {
    return api::InvalidArgument(what + ": '" + address + "': write an IPv6 host as [HOST]:PORT");
  }
  const auto number = ParseNumber<int>(port);
  if (host.empty() || !number || *number < 0 || *number > 65535) {
    return api::InvalidArgument(what + ": '" + address +
                                "' is not HOST:PORT with a port in [0, 65535]");
  }
  return HostPort{host, port};
}

std::string JoinHostPort(const std::string& host, int port) {
  if (host.find(':') != std::string::npos) return "[" + host + "]:" + std::to_string(port);
  return host + ":" + std::to_string(port);
}

api::Result<ParsedCommandLine> ParseCommandLine(const std::vector<std::string>& args,
                                                const Environment& environment) {
  ParsedCommandLine parsed;
  for (const Flag& flag : Flags()) {
    if (auto value = environment(std::string(flag.env))) {
      if (auto reason = flag.set(*value, &parsed.options)) {
        return api::InvalidArgument(std::string(flag.env) + ": " + *reason);
      }
    }
  }
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg == "-h" || arg == "--help") {
      parsed.action = ParsedCommandLine::Action::kHelp;
      return parsed;
    }
    if (arg == "--version") {
      parsed.action = ParsedCommandLine::Action::kVersion;
      return parsed;
    }
    const auto equals = arg.find('=');
    const std::string name = arg.substr(0, equals);
    const Flag* flag = nullptr;
    for (const Flag& candidate : Flags()) {
      if (candidate.name == name) flag = &candidate;
    }
    if (flag == nullptr) {
      return api::InvalidArgument(name + ": unknown option; see 'radalign-server --help'");
    }
    std::string value;
    if (equals != std::string::npos) {
      value = arg.substr(equals + 1);
    } else if (i + 1 < args.size()) {
      value = args[++i];
    } else {
      return api::InvalidArgument(name + ": missing value");
    }
    if (auto reason = flag->set(value, &parsed.options)) {
      return api::InvalidArgument(name + ": " + *reason);
    }
  }
  if (auto reason = CheckCombinations(parsed.options)) return api::InvalidArgument(*reason);
  return parsed;
}

std::string Usage() {
  const ServerOptions defaults;
  std::string text =
      "usage: radalign-server [options]\n\n"
      "Serves radalign.v1.AlignmentService over gRPC and HTTP/JSON (POST /v1/alignment:fit,\n"
      "POST /v1/scenarios:simulate, GET /healthz, /readyz, /metrics). Prints 'grpc listening on\n"
      "HOST:PORT' and 'http listening on HOST:PORT' (then 'metrics listening on HOST:PORT' with\n"
      "--metrics-listen) once it serves. SIGTERM or SIGINT: not ready, stop accepting, drain the\n"
      "requests in flight, exit 0. SIGHUP: read the TLS files again for new HTTPS connections.\n\n"
      "options (each also from its environment variable; a flag wins):\n";
  for (const Flag& flag : Flags()) {
    std::string head = "  " + std::string(flag.name) + " " + std::string(flag.value_name);
    text += head + "\n      " + std::string(flag.help) + "\n      env " + std::string(flag.env) +
            ", default " + flag.default_text(defaults) + "\n";
  }
  text +=
      "  -h, --help\n      show this help\n"
      "  --version\n      print the version\n";
  return text;
}

}  // namespace radalign::service
