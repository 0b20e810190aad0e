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

const std::vector<Flag>& ServiceFlags() {
  static const std::vector<Flag> flags = {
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
  return flags;
}

const std::vector<Flag>& Flags() {
  static const std::vector<Flag> flags = [] {
    std::vector<Flag> all = ServiceFlags();
    for (Flag& flag : OverloadFlags()) all.push_back(std::move(flag));
    return all;
  }();
  return flags;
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
  return parsed;
}

std::string Usage() {
  const ServerOptions defaults;
  std::string text =
      "usage: radalign-server [options]\n\n"
      "Serves radalign.v1.AlignmentService over gRPC and HTTP/JSON (POST /v1/alignment:fit,\n"
      "POST /v1/scenarios:simulate, GET /healthz, /readyz, /metrics). Prints 'grpc listening on\n"
      "HOST:PORT' and 'http listening on HOST:PORT' once it serves. SIGTERM or SIGINT: not ready,\n"
      "stop accepting, drain the requests in flight, exit 0.\n\n"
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
