// radalign-server in one object: the worker pool, the gRPC server (AlignmentService, health,
// reflection) and the HTTP server over one ServiceContext. main() and the in-process tests start it
// the same way.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <string>

#include "api/error.h"
#include "service/context.h"
#include "service/options.h"

namespace grpc {
class Server;
}

namespace radalign::service {

class AlignmentService;
class HttpServer;

class Server {
 public:
  // Listens on both addresses and serves; an error when either cannot be bound.
  static api::Result<std::unique_ptr<Server>> Start(const ServerOptions& options);
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;
  ~Server();  // Shutdown with no drain time, if not done

  // HOST:PORT with the bound port.
  const std::string& grpc_address() const { return grpc_address_; }
  const std::string& http_address() const { return http_address_; }

  // Health NOT_SERVING and /readyz 503; gRPC refuses new calls, HTTP refuses new Fit and Simulate
  // requests (503) but still answers probes and scrapes; wait for the requests in flight, cancel
  // what remains shortly before `drain` ends (they answer UNAVAILABLE; a finished result is still
  // delivered; a Fit, which cannot be interrupted, is answered UNAVAILABLE while it runs on),
  // close both listeners, all within `drain`. False when such a Fit still runs at the end: the
  // process should then exit at once (std::_Exit; the destructor would wait for it). Idempotent.
  bool Shutdown(std::chrono::duration<double> drain);

 private:
  explicit Server(const ServerOptions& options);

  ServerOptions options_;
  ComputeOptions compute_;
  Metrics metrics_;
  RequestLog log_;
  InFlight in_flight_;
  std::atomic<bool> ready_{false};
  WorkerPool pool_;
  Admission admission_;  // its budget follows the pool's threads
  ServiceContext context_;
  std::unique_ptr<AlignmentService> service_;
  std::unique_ptr<grpc::Server> grpc_server_;
  std::unique_ptr<HttpServer> http_;
  std::string grpc_address_;
  std::string http_address_;
  bool shut_down_ = false;
};

}  // namespace radalign::service
