// radalign-server: the alignment service over gRPC and HTTP/JSON (API.md "Operations").
//
// Prints "grpc listening on HOST:PORT" and "http listening on HOST:PORT" on stdout once both serve
// (tests parse them). SIGTERM or SIGINT starts the graceful shutdown (Server::Shutdown) and the
// process exits 0. Exit status 2: bad flags or environment; 1: cannot start.
#include <malloc.h>
#include <sched.h>
#include <signal.h>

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

int Main(int argc, char** argv) {
  KeepFreedMemory();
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

  // The signals are taken by sigwait below; every thread started from here on inherits the mask.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  auto server = radalign::service::Server::Start(parsed->options);
  if (!server.ok()) {
    std::cerr << "radalign-server: " << server.error().message << "\n";
    return 1;
  }
  std::cout << "grpc listening on " << (*server)->grpc_address() << "\n"
            << "http listening on " << (*server)->http_address() << std::endl;

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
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
