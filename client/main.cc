// radalign: the command line of the alignment service (API.md "Operations").
//
//   radalign fit      [transport] [--deadline-s S] [--format json|table] [FILE|-]
//   radalign simulate [transport] [--deadline-s S] [--paper] [--runs N] [--threads N]
//                     [--print-request] [--csv DIR] [--format json|table] [FILE|-]
//   radalign health   [--grpc HOST:PORT | --http URL] [--deadline-s S]
//
// transport: --grpc HOST:PORT (the default, 127.0.0.1:50051 or $RADALIGN_ADDRESS), --http URL or
// --local. Requests and responses are proto3 JSON. Exit status: 0 success; 1 a failure that is
// not the caller's (internal error, unreachable server, deadline, not serving); 2 bad input or
// usage, with one line on stderr naming the field and the reason; 130 interrupted.
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "api/alignment_api.h"
#include "api/error.h"
#include "api/json/json.h"
#include "radalign/v1/alignment.pb.h"
#include "report.h"
#include "transport.h"

namespace radalign::client {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;
constexpr int kExitUsage = 2;
constexpr int kExitInterrupted = 130;  // 128 + SIGINT, as a shell reports it

constexpr std::uint32_t kPaperDefaultRuns = 500;
constexpr const char* kPaperCsvDir = "radalign-paper";  // --paper's --csv default
constexpr int kMaxThreads = 4096;
constexpr double kMaxDeadlineS = 365.0 * 24 * 3600;

constexpr std::string_view kTopUsage = R"(usage: radalign <command> [options] [FILE|-]

Estimates a radar's orientation biases from reference targets (least squares, Nelder-Mead).
Requests and responses are proto3 JSON (radalign.v1); angles in radians, lengths in metres.

commands:
  fit        fit the biases to the tracks of a FitRequest
  simulate   simulate targets, track and fit them over Monte Carlo runs (paper Fig. 3, 4)
  health     ask a radalign server whether it is serving

The commands ask a radalign server over gRPC at 127.0.0.1:50051 (or $RADALIGN_ADDRESS) unless
--grpc HOST:PORT, --http URL or --local (compute in-process) says otherwise.

options:
  -h, --help     show this help; 'radalign <command> --help' for a command's options
  --version      print the version

Exit status: 0 success, 1 failure, 2 bad input or usage, 130 interrupted.
)";

constexpr std::string_view kFitUsage =
    R"(usage: radalign fit [--grpc HOST:PORT | --http URL | --local] [--deadline-s S]
                    [--format json|table] [FILE|-]

Reads a FitRequest (proto3 JSON) from FILE, or from standard input for '-', and writes the
FitResponse JSON to standard output.

options:
  --grpc HOST:PORT      ask a radalign server over gRPC (the default: $RADALIGN_ADDRESS,
                        else 127.0.0.1:50051)
  --http URL            ask a radalign server over HTTP/JSON, e.g. http://127.0.0.1:8080
  --local               compute in-process, without a server
  --deadline-s S        give up on a server after S seconds (default 60; 0: no deadline)
  --format json|table   the response JSON (default), or a summary in arcseconds and degrees
  -h, --help            show this help
)";

constexpr std::string_view kSimulateUsage =
    R"(usage: radalign simulate [--grpc HOST:PORT | --http URL | --local] [--deadline-s S]
                         [--paper] [--runs N] [--threads N] [--print-request]
                         [--csv DIR] [--format json|table] [FILE|-]

Reads a SimulateRequest (proto3 JSON) from FILE, or from standard input for '-', or builds the
paper's scenario with --paper, and writes the SimulateResponse JSON to standard output.

options:
  --grpc HOST:PORT      ask a radalign server over gRPC (the default: $RADALIGN_ADDRESS,
                        else 127.0.0.1:50051)
  --http URL            ask a radalign server over HTTP/JSON, e.g. http://127.0.0.1:8080
  --local               compute in-process, without a server
  --deadline-s S        give up on a server after S seconds (default 60; 0: no deadline)
  --paper               the paper's scenario: 4 targets, 100 s at 10 Hz, report every 5 s;
                        prints the table and writes radalign-paper/*.csv unless --format or
                        --csv say otherwise
  --runs N              Monte Carlo runs (overrides the request; --paper default 500)
  --threads N           worker threads for --local (default 0: every core)
  --print-request       print the request JSON and exit (edit it and run 'simulate FILE')
  --csv DIR             also write DIR/fig4.csv (RMS vs time) and DIR/fig3.csv (run 0's tracks)
  --format json|table   the response JSON (default; table with --paper), or the RMS-vs-time
                        table in arcseconds
  -h, --help            show this help
)";

constexpr std::string_view kHealthUsage =
    R"(usage: radalign health [--grpc HOST:PORT | --http URL] [--deadline-s S]

Asks a radalign server whether it serves: grpc.health.v1.Health/Check over gRPC (the default:
$RADALIGN_ADDRESS, else 127.0.0.1:50051), or GET /healthz and /readyz over HTTP. Prints one line
with the answer. Exit status: 0 serving; 1 not serving, unreachable or no answer in time.

options:
  --grpc HOST:PORT      the server's gRPC address
  --http URL            the server's HTTP base URL, e.g. http://127.0.0.1:8080
  --deadline-s S        give up after S seconds (default 60; 0: no deadline)
  -h, --help            show this help
)";

// Why the program stops, and with which exit status.
struct Failure {
  int exit_code = kExitFailure;
  std::string message;
};

Failure Usage(std::string message) { return {kExitUsage, std::move(message)}; }

// The caller's mistakes exit 2; the rest are failures of ours or of the environment.
int ExitCode(api::ErrorCode code) {
  switch (code) {
    case api::ErrorCode::kInvalidArgument:
    case api::ErrorCode::kFailedPrecondition:
    case api::ErrorCode::kResourceExhausted:
    case api::ErrorCode::kNotFound:
    case api::ErrorCode::kUnimplemented:
      return kExitUsage;
    case api::ErrorCode::kDeadlineExceeded:
    case api::ErrorCode::kCancelled:
    case api::ErrorCode::kInternal:
    case api::ErrorCode::kUnavailable:
    case api::ErrorCode::kUnauthenticated:
      break;
  }
  return kExitFailure;
}

Failure FromError(const api::Error& error) { return {ExitCode(error.code), error.message}; }

// Messages are one line by contract; make sure of it for stderr.
int Report(const Failure& failure) {
  std::string line = failure.message;
  for (char& c : line) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  std::cerr << "radalign: " << line << "\n";
  return failure.exit_code;
}

enum class OutputFormat { kJson, kTable };

// gRPC to $RADALIGN_ADDRESS, else to the default address.
TransportSpec DefaultTransport() {
  TransportSpec spec;
  if (const char* address = std::getenv("RADALIGN_ADDRESS"); address != nullptr && *address) {
    spec.address = address;
  }
  return spec;
}

struct CommonOptions {
  bool help = false;
  TransportSpec transport = DefaultTransport();
  std::optional<OutputFormat> format;  // unset: the command's default
  std::optional<std::string> input;    // FILE, "-" or unset (standard input)
};

struct SimulateOptions {
  CommonOptions common;
  bool paper = false;
  std::optional<std::uint32_t> runs;
  int threads = 0;
  bool print_request = false;
  std::optional<std::filesystem::path> csv_dir;
};

template <class T>
std::optional<T> ParseInteger(std::string_view text) {
  T value{};
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return value;
}

// A finite, non-negative number of seconds, at most a year (a deadline, not a date).
std::optional<double> ParseSeconds(std::string_view text) {
  double value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  if (!std::isfinite(value) || value < 0 || value > kMaxDeadlineS) return std::nullopt;
  return value;
}

// Walks argv: "--name value", "--name=value", "-" and positional arguments; "--" ends the flags.
class ArgumentReader {
 public:
  explicit ArgumentReader(std::vector<std::string_view> args) : args_(std::move(args)) {}

  bool done() const { return next_ >= args_.size(); }

  struct Argument {
    bool is_flag = false;
    std::string_view name;                  // "--runs" for a flag, else the argument
    std::optional<std::string_view> value;  // the part after '='
  };

  // std::nullopt for the "--" that ends the flags.
  std::optional<Argument> Next() {
    const std::string_view arg = args_[next_++];
    if (!flags_ended_ && arg == "--") {
      flags_ended_ = true;
      return std::nullopt;
    }
    if (flags_ended_ || arg == "-" || !arg.starts_with("-"))
      return Argument{false, arg, std::nullopt};
    const auto equals = arg.find('=');
    if (equals == std::string_view::npos) return Argument{true, arg, std::nullopt};
    return Argument{true, arg.substr(0, equals), arg.substr(equals + 1)};
  }

  // The value of `flag`: after '=' or the next argument.
  api::Result<std::string> Value(const Argument& flag) {
    if (flag.value) return std::string(*flag.value);
    if (done()) return api::InvalidArgument(std::string(flag.name) + ": missing value");
    return std::string(args_[next_++]);
  }

 private:
  std::vector<std::string_view> args_;
  std::size_t next_ = 0;
  bool flags_ended_ = false;
};

// Flags that every command takes; false when `arg` is not one of them.
api::Result<bool> ParseCommonFlag(ArgumentReader& reader, const ArgumentReader::Argument& arg,
                                  CommonOptions& options) {
  if (arg.name == "-h" || arg.name == "--help") {
    options.help = true;
  } else if (arg.name == "--local") {
    options.transport.kind = TransportSpec::Kind::kLocal;
    options.transport.address.clear();
  } else if (arg.name == "--grpc" || arg.name == "--http") {
    auto address = reader.Value(arg);
    if (!address.ok()) return address.error();
    if (address->empty()) return api::InvalidArgument(std::string(arg.name) + ": empty address");
    options.transport.kind =
        arg.name == "--grpc" ? TransportSpec::Kind::kGrpc : TransportSpec::Kind::kHttp;
    options.transport.address = std::move(address).value();
  } else if (IsSecurityFlag(arg.name)) {
    auto file = reader.Value(arg);
    if (!file.ok()) return file.error();
    if (auto bad = SetSecurityFlag(arg.name, *file, &options.transport.security)) return *bad;
  } else if (arg.name == "--deadline-s") {
    auto text = reader.Value(arg);
    if (!text.ok()) return text.error();
    const auto seconds = ParseSeconds(*text);
    if (!seconds) {
      return api::InvalidArgument("--deadline-s: '" + *text +
                                  "' is not a number of seconds >= 0 (0: no deadline)");
    }
    options.transport.deadline_s = *seconds;
  } else if (arg.name == "--format") {
    auto format = reader.Value(arg);
    if (!format.ok()) return format.error();
    if (*format == "json") {
      options.format = OutputFormat::kJson;
    } else if (*format == "table") {
      options.format = OutputFormat::kTable;
    } else {
      return api::InvalidArgument("--format: unknown format '" + *format +
                                  "', expected json or table");
    }
  } else if (!arg.is_flag) {
    if (options.input) {
      return api::InvalidArgument("unexpected argument '" + std::string(arg.name) +
                                  "': only one FILE may be given");
    }
    options.input = std::string(arg.name);
  } else {
    return false;
  }
  return true;
}

api::Error UnknownFlag(std::string_view command, std::string_view flag) {
  return api::InvalidArgument(std::string(flag) + ": unknown option of '" + std::string(command) +
                              "'; see 'radalign " + std::string(command) + " --help'");
}

api::Result<CommonOptions> ParseFitArguments(std::vector<std::string_view> args) {
  ArgumentReader reader(std::move(args));
  CommonOptions options;
  while (!reader.done()) {
    const auto next = reader.Next();
    if (!next) continue;
    auto known = ParseCommonFlag(reader, *next, options);
    if (!known.ok()) return known.error();
    if (!*known) return UnknownFlag("fit", next->name);
  }
  return options;
}

api::Result<SimulateOptions> ParseSimulateArguments(std::vector<std::string_view> args) {
  ArgumentReader reader(std::move(args));
  SimulateOptions options;
  while (!reader.done()) {
    const auto next = reader.Next();
    if (!next) continue;
    const ArgumentReader::Argument& arg = *next;
    auto known = ParseCommonFlag(reader, arg, options.common);
    if (!known.ok()) return known.error();
    if (*known) continue;
    if (arg.name == "--paper") {
      options.paper = true;
    } else if (arg.name == "--print-request") {
      options.print_request = true;
    } else if (arg.name == "--runs") {
      auto text = reader.Value(arg);
      if (!text.ok()) return text.error();
      const auto runs = ParseInteger<std::uint32_t>(*text);
      if (!runs || *runs == 0) {
        return api::InvalidArgument("--runs: '" + *text + "' is not a positive integer");
      }
      options.runs = *runs;
    } else if (arg.name == "--threads") {
      auto text = reader.Value(arg);
      if (!text.ok()) return text.error();
      const auto threads = ParseInteger<int>(*text);
      if (!threads || *threads < 0 || *threads > kMaxThreads) {
        return api::InvalidArgument("--threads: '" + *text + "' is not an integer in [0, " +
                                    std::to_string(kMaxThreads) + "]");
      }
      options.threads = *threads;
    } else if (arg.name == "--csv") {
      auto dir = reader.Value(arg);
      if (!dir.ok()) return dir.error();
      if (dir->empty()) return api::InvalidArgument("--csv: empty directory name");
      options.csv_dir = std::filesystem::path(*dir);
    } else {
      return UnknownFlag("simulate", arg.name);
    }
  }
  if (options.paper && options.common.input) {
    return api::InvalidArgument("--paper builds the request; do not give FILE '" +
                                *options.common.input + "' as well");
  }
  return options;
}

// The whole of FILE, or of standard input for "-" (or no FILE when input is piped).
std::optional<Failure> ReadInput(const std::optional<std::string>& path, std::string* text) {
  const bool from_stdin = !path || *path == "-";
  if (!path && isatty(STDIN_FILENO)) {
    return Usage("no request: give FILE, or '-' to read standard input");
  }
  const std::string name = from_stdin ? std::string("<stdin>") : *path;
  std::FILE* file = from_stdin ? stdin : std::fopen(path->c_str(), "rb");
  if (file == nullptr) return Usage(name + ": cannot open (" + std::strerror(errno) + ")");
  text->clear();
  char buffer[1 << 16];
  std::size_t got = 0;
  while ((got = std::fread(buffer, 1, sizeof buffer, file)) > 0) text->append(buffer, got);
  const bool failed = std::ferror(file) != 0;
  const int read_errno = errno;
  if (!from_stdin) std::fclose(file);
  if (failed) return Usage(name + ": cannot read (" + std::strerror(read_errno) + ")");
  return std::nullopt;
}

std::optional<Failure> PrintMessage(const google::protobuf::Message& message) {
  auto json = api::PrintJson(message, api::JsonStyle::kPretty);
  if (!json.ok()) return FromError(json.error());
  std::cout << *json;
  if (!json->ends_with('\n')) std::cout << '\n';
  std::cout.flush();
  if (!std::cout) return Failure{kExitFailure, "standard output: write failed"};
  return std::nullopt;
}

int RunFit(std::vector<std::string_view> args) {
  auto options = ParseFitArguments(std::move(args));
  if (!options.ok()) return Report(FromError(options.error()));
  if (options->help) {
    std::cout << kFitUsage << kSecurityUsage;
    return kExitOk;
  }
  auto transport = MakeTransport(options->transport);
  if (!transport.ok()) return Report(FromError(transport.error()));

  std::string text;
  if (auto failure = ReadInput(options->input, &text)) return Report(*failure);
  auto request = api::ParseJsonAs<v1::FitRequest>(text);
  if (!request.ok()) return Report(FromError(request.error()));

  auto response = (*transport)->Fit(*request);
  if (!response.ok()) return Report(FromError(response.error()));

  if (options->format.value_or(OutputFormat::kJson) == OutputFormat::kTable) {
    WriteFitTable(*request, *response, std::cout);
    return kExitOk;
  }
  if (auto failure = PrintMessage(*response)) return Report(*failure);
  return kExitOk;
}

int RunHealth(std::vector<std::string_view> args) {
  ArgumentReader reader(std::move(args));
  CommonOptions options;
  while (!reader.done()) {
    const auto next = reader.Next();
    if (!next) continue;
    if (!next->is_flag) {
      return Report(
          Usage("unexpected argument '" + std::string(next->name) + "': health takes no FILE"));
    }
    if (next->name == "--format") return Report(FromError(UnknownFlag("health", next->name)));
    auto known = ParseCommonFlag(reader, *next, options);
    if (!known.ok()) return Report(FromError(known.error()));
    if (!*known) return Report(FromError(UnknownFlag("health", next->name)));
  }
  if (options.help) {
    std::cout << kHealthUsage << kSecurityUsage;
    return kExitOk;
  }
  if (options.transport.kind == TransportSpec::Kind::kLocal) {
    return Report(Usage("--local: health checks a server; use --grpc HOST:PORT or --http URL"));
  }
  auto transport = MakeTransport(options.transport);
  if (!transport.ok()) return Report(FromError(transport.error()));
  auto report = (*transport)->Health();
  // A server that cannot say that it serves (unreachable, no answer in time) is not serving.
  if (!report.ok()) return Report({kExitFailure, report.error().message});
  std::cout << report->detail << "\n";
  return report->serving ? kExitOk : kExitFailure;
}

// Ctrl-C asks the Monte Carlo to stop; a second one kills as usual (SA_RESETHAND).
std::atomic<bool> g_interrupted{false};
static_assert(std::atomic<bool>::is_always_lock_free, "set from a signal handler");

extern "C" void OnInterrupt(int /*signal*/) { g_interrupted.store(true); }

void CatchInterrupt() {
  struct sigaction action {};
  action.sa_handler = OnInterrupt;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &action, nullptr);
}

// "run 120/500" on one rewritten line; only for a person watching a terminal, so that logs and
// pipes stay clean.
class ProgressLine {
 public:
  explicit ProgressLine(bool enabled) : enabled_(enabled) {}
  ProgressLine(const ProgressLine&) = delete;
  ProgressLine& operator=(const ProgressLine&) = delete;
  ~ProgressLine() {
    if (shown_) std::fputs("\n", stderr);
  }

  std::function<void(int, int)> Callback() {
    if (!enabled_) return {};
    return [this](int done, int total) {
      const int percent = total > 0 ? 100 * done / total : 100;
      if (percent == last_percent_ && done != total) return;  // keep the terminal quiet
      last_percent_ = percent;
      shown_ = true;
      std::fprintf(stderr, "\rradalign: simulate: run %d/%d (%d%%)", done, total, percent);
      std::fflush(stderr);
    };
  }

 private:
  bool enabled_;
  bool shown_ = false;
  int last_percent_ = -1;
};

int RunSimulate(std::vector<std::string_view> args) {
  auto parsed = ParseSimulateArguments(std::move(args));
  if (!parsed.ok()) return Report(FromError(parsed.error()));
  const SimulateOptions& options = *parsed;
  if (options.common.help) {
    std::cout << kSimulateUsage << kSecurityUsage;
    return kExitOk;
  }

  v1::SimulateRequest request;
  if (options.paper) {
    request = api::PaperScenario(options.runs.value_or(kPaperDefaultRuns));
  } else {
    std::string text;
    if (auto failure = ReadInput(options.common.input, &text)) return Report(*failure);
    auto parsed_request = api::ParseJsonAs<v1::SimulateRequest>(text);
    if (!parsed_request.ok()) return Report(FromError(parsed_request.error()));
    request = std::move(parsed_request).value();
    if (options.runs) request.set_monte_carlo_runs(*options.runs);
  }
  if (options.print_request) {
    if (auto failure = PrintMessage(request)) return Report(*failure);
    return kExitOk;
  }

  auto transport = MakeTransport(options.common.transport);
  if (!transport.ok()) return Report(FromError(transport.error()));

  // --paper reproduces the paper's figures: its table and CSV unless the flags say otherwise.
  const OutputFormat format =
      options.common.format.value_or(options.paper ? OutputFormat::kTable : OutputFormat::kJson);
  std::optional<std::filesystem::path> csv_dir = options.csv_dir;
  if (!csv_dir && options.paper) csv_dir = kPaperCsvDir;

  // Before the run, so that a bad directory does not cost a Monte Carlo.
  if (csv_dir) {
    std::error_code ec;
    std::filesystem::create_directories(*csv_dir, ec);
    if (ec) {
      return Report(Usage("--csv: " + csv_dir->string() + ": cannot create directory (" +
                          ec.message() + ")"));
    }
  }

  api::Result<v1::SimulateResponse> response = api::Error{};
  {
    ProgressLine progress(isatty(STDERR_FILENO) == 1);
    CatchInterrupt();
    api::SimulateControl control;
    control.threads = options.threads;
    control.cancel = &g_interrupted;
    control.progress = progress.Callback();
    response = (*transport)->Simulate(request, control);
    std::signal(SIGINT, SIG_DFL);
  }
  if (!response.ok()) {
    if (response.error().code == api::ErrorCode::kCancelled && g_interrupted.load()) {
      return Report({kExitInterrupted, "interrupted: " + response.error().message});
    }
    return Report(FromError(response.error()));
  }

  if (csv_dir) {
    if (auto error = WriteFigureCsv(*response, *csv_dir)) {
      return Report({kExitFailure, "--csv: " + *error});
    }
    if (!options.csv_dir) {
      std::cerr << "radalign: wrote " << (*csv_dir / "fig4.csv").string() << " and "
                << (*csv_dir / "fig3.csv").string() << "\n";
    }
  }
  if (format == OutputFormat::kTable) {
    WriteSimulateTable(request, *response, std::cout);
    return kExitOk;
  }
  if (auto failure = PrintMessage(*response)) return Report(*failure);
  return kExitOk;
}

int Main(int argc, char** argv) {
  std::vector<std::string_view> args(argv + 1, argv + argc);
  if (args.empty()) return Report(Usage("no command given; see 'radalign --help'"));
  const std::string_view command = args.front();
  std::vector<std::string_view> rest(args.begin() + 1, args.end());
  if (command == "-h" || command == "--help" || command == "help") {
    std::cout << kTopUsage;
    return kExitOk;
  }
  if (command == "--version") {
    std::cout << "radalign " << RADALIGN_VERSION << "\n";
    return kExitOk;
  }
  if (command == "fit") return RunFit(std::move(rest));
  if (command == "simulate") return RunSimulate(std::move(rest));
  if (command == "health") return RunHealth(std::move(rest));
  return Report(Usage("unknown command '" + std::string(command) + "'; see 'radalign --help'"));
}

}  // namespace
}  // namespace radalign::client

int main(int argc, char** argv) { return radalign::client::Main(argc, argv); }
