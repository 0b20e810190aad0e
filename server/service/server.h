// radalign-server in one object: the worker pool, the gRPC server (AlignmentService, health,
// reflection) and the HTTP server over one ServiceContext. main() and the in-process tests start it
// the same way.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <optional>
#include <string>

#include "api/error.h"
#include "service/context.h"
#include "service/options.h"
#include "service/tls.h"

namespace grpc {
class Server;
}

namespace radalign::service {

class AlignmentService;
class HttpServer;

// What the security flags name, read and checked before the server starts (README "Security").
struct Security {
  std::optional<BearerTokens> tokens;  // --auth-tokens-file
  std::optional<TlsFiles> tls;         // --tls-cert, --tls-key, --tls-client-ca
};

class Server {
 public:
  // INVALID_ARGUMENT naming the flag of a file that cannot be read or used (the caller's mistake,
  // as a bad flag is).
  static api::Result<Security> LoadSecurity(const ServerOptions& options);
  // Listens on both addresses (and --metrics-listen's) and serves; an error when one cannot be
  // bound.
  static api::Result<std::unique_ptr<Server>> Start(const ServerOptions& options,
                                                    Security security);
  // LoadSecurity, then Start.
  static api::Result<std::unique_ptr<Server>> Start(const ServerOptions& options);
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;
  ~Server();  // Shutdown with no drain time, if not done

  // HOST:PORT with the bound port.
  const std::string& grpc_address() const { return grpc_address_; }
  const std::string& http_address() const { return http_address_; }
  // Empty without --metrics-listen.
  const std::string& metrics_address() const { return metrics_address_; }

  // SIGHUP: reads the TLS files again; HTTPS connections accepted from now on use them. gRPC keeps
  // the credentials it started with (SslServerCredentials cannot change them). An error (the old
  // files stay in use) when they cannot be read or used; nothing to do without TLS.
  std::optional<api::Error> ReloadTls();

  // Health NOT_SERVING and /readyz 503; gRPC refuses new calls, HTTP refuses new Fit and Simulate
  // requests (503) but still answers probes and scrapes; wait for the requests in flight, cancel
  // what remains shortly before `drain` ends (they answer UNAVAILABLE; a finished result is still
  // delivered; work still running after its cancel, a Monte Carlo run, is answered UNAVAILABLE
  // while it runs on), close both listeners, all within `drain`. False when such work still runs
  // at the end: the process should then exit at once (std::_Exit; the destructor would wait for
  // it). Idempotent.
  bool Shutdown(std::chrono::duration<double> drain);

 private:
  Server(const ServerOptions& options, Security security);
  std::optional<api::Error> StartGrpc();
  std::optional<api::Error> StartHttp();

  ServerOptions options_;
  ComputeOptions compute_;
  Metrics metrics_;
  RequestLog log_;
  InFlight in_flight_;
  Security security_;
  std::atomic<bool> ready_{false};
  WorkerPool pool_;
  Admission admission_;  // its budget follows the pool's threads
  ServiceContext context_;
  std::unique_ptr<AlignmentService> service_;
  std::unique_ptr<grpc::Server> grpc_server_;
  std::unique_ptr<HttpServer> http_;
  std::unique_ptr<HttpServer> metrics_http_;  // --metrics-listen
  std::string grpc_address_;
  std::string http_address_;
  std::string metrics_address_;
  bool shut_down_ = false;
};

}  // namespace radalign::service
