// The server's TLS material (--tls-cert, --tls-key, --tls-client-ca), read from its files as PEM:
// at start, and again on SIGHUP for the HTTP listener (README "Security").
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "api/error.h"

namespace boost::asio::ssl {
class context;
}

namespace radalign::service {

struct TlsFiles {
  std::string cert_pem;       // the server's certificate chain
  std::string key_pem;        // its private key
  std::string client_ca_pem;  // empty: no client certificate asked; else required and verified
};

struct ServerOptions;

// std::nullopt when TLS is off (no --tls-cert); an error naming the flag of a file that cannot be
// read, or holds no PEM block.
api::Result<std::optional<TlsFiles>> ReadTlsFiles(const ServerOptions& options);

// The HTTPS listener's context: TLS 1.2 or 1.3, these files; with a client CA, a client
// certificate is required and verified. An error names the flag whose file is refused.
api::Result<std::shared_ptr<boost::asio::ssl::context>> MakeTlsContext(const TlsFiles& files);

}  // namespace radalign::service
