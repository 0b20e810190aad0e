// radalign-server: the alignment service over gRPC and HTTP/JSON (API.md "Operations").
//
// Prints "grpc listening on HOST:PORT" and "http listening on HOST:PORT" (then "metrics listening
// on HOST:PORT" with --metrics-listen) on stdout once they serve (tests parse them). SIGTERM or
// SIGINT starts the graceful shutdown (Server::Shutdown) and the process exits 0; SIGHUP reloads
// the TLS files (Server::ReloadTls). Exit status 2: bad flags or environment, or a security file
// that cannot be read or used; 1: cannot start.
#include <malloc.h>
#include <sched.h>
#include <signal.h>
#include <sys/resource.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "service/options.h"
#include "service/request_log.h"
#include "service/server.h"

namespace {

// glibc returns freed memory above 128 KiB to the kernel, so every large request paid again for the
// pages of its buffers: 3,500 page faults and half the server's CPU per 100,000-sample gRPC Fit
// (BENCHMARKS.md "Service load"). The pages are kept instead, up to the trim threshold.
void KeepFreedMemory() {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);  // glibc's ceiling for a thread's arena
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

// SCHED_BATCH: a woken thread of ours does not preempt the one running on its core, and waits for
// its turn instead. Its share of the CPU is unchanged, but gRPC's receiving thread, which otherwise
// woke for every 16 KB frame of a large request, now reads many at once: on a machine whose cores
// are busy (BENCHMARKS.md "Service load", in its own session as a container is in its own cgroup)
// 230 -> 11 context switches and 5.0 -> 3.4 ms of CPU per 100,000-sample gRPC Fit. On an idle core
// a woken thread runs at once either way. Threads started later inherit the policy.
void ApplyScheduling(bool batch) {
  if (!batch) return;
  const sched_param param{};
  if (sched_setscheduler(0, SCHED_BATCH, &param) != 0) {
    radalign::service::LogEvent("warning", std::string("SCHED_BATCH refused (") +
                                               std::strerror(errno) + "); running as SCHED_OTHER");
  }
}

// Every connection holds a descriptor; the soft limit (often 1024) is only a default, and the hard
// one is what the operator granted (README "Connections").
void RaiseDescriptorLimit() {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur >= limit.rlim_max) return;
  const rlim_t soft = limit.rlim_cur;
  limit.rlim_cur = limit.rlim_max;
  if (setrlimit(RLIMIT_NOFILE, &limit) != 0) {
    radalign::service::LogEvent("warning", "cannot raise the descriptor limit from " +
                                               std::to_string(soft) + " (" + std::strerror(errno) +
                                               ")");
  }
}

int Main(int argc, char** argv) {
  radalign::service::RouteProtobufLog();
  KeepFreedMemory();
  RaiseDescriptorLimit();
  using radalign::service::ParsedCommandLine;
  const std::vector<std::string> args(argv + 1, argv + argc);
  auto parsed = radalign::service::ParseCommandLine(
      args, [](const std::string& name) -> std::optional<std::string> {
        const char* value = std::getenv(name.c_str());
        if (value == nullptr) return std::nullopt;
        return std::string(value);
      });
  if (!parsed.ok()) {
    std::cerr << "radalign-server: " << parsed.error().message << "\n";
    return 2;
  }
  if (parsed->action == ParsedCommandLine::Action::kHelp) {
    std::cout << radalign::service::Usage();
    return 0;
  }
  if (parsed->action == ParsedCommandLine::Action::kVersion) {
    std::cout << "radalign-server " << RADALIGN_VERSION << "\n";
    return 0;
  }

  ApplyScheduling(parsed->options.batch_scheduling);

  auto security = radalign::service::Server::LoadSecurity(parsed->options);
  if (!security.ok()) {
    std::cerr << "radalign-server: " << security.error().message << "\n";
    return 2;
  }

  // The signals are taken by sigwait below; every thread started from here on inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  auto server = radalign::service::Server::Start(parsed->options, std::move(security.value()));
  if (!server.ok()) {
    std::cerr << "radalign-server: " << server.error().message << "\n";
    return 1;
  }
  std::cout << "grpc listening on " << (*server)->grpc_address() << "\n"
            << "http listening on " << (*server)->http_address() << "\n";
  if (!(*server)->metrics_address().empty()) {
    std::cout << "metrics listening on " << (*server)->metrics_address() << "\n";
  }
  std::cout << std::flush;

  int signal_number = 0;
  for (;;) {
    sigwait(&signals, &signal_number);
    if (signal_number != SIGHUP) break;
    if (auto failed = (*server)->ReloadTls()) {
      radalign::service::LogEvent("warning", "SIGHUP: TLS files kept: " + failed->message);
    } else {
      radalign::service::LogEvent("info", "SIGHUP: TLS files reloaded for new HTTPS connections");
    }
  }
  radalign::service::LogEvent("info", std::string(signal_number == SIGTERM ? "SIGTERM" : "SIGINT") +
                                          ": draining for up to " +
                                          std::to_string(parsed->options.drain_timeout_s) + " s");
  if (!(*server)->Shutdown(std::chrono::duration<double>(parsed->options.drain_timeout_s))) {
    // A Fit cannot be interrupted yet; its worker must not outlive the objects it uses.
    radalign::service::LogEvent("warning",
                                "a request was still running at the end of the drain; exiting");
    std::_Exit(0);
  }
  radalign::service::LogEvent("info", "stopped");
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return Main(argc, argv); }
