#include "service/tls.h"

#include <boost/asio/ssl/context.hpp>
#include <fstream>
#include <sstream>

#include "service/options.h"

namespace radalign::service {
namespace {

namespace ssl = boost::asio::ssl;

api::Result<std::string> ReadPem(const std::string& path, const std::string& flag) {
  std::ifstream file(path, std::ios::binary);
  std::stringstream text;
  if (file) text << file.rdbuf();
  if (!file || file.bad()) return api::InvalidArgument(flag + ": cannot read '" + path + "'");
  std::string pem = text.str();
  if (pem.find("-----BEGIN ") == std::string::npos) {
    return api::InvalidArgument(flag + ": '" + path + "' holds no PEM block");
  }
  return pem;
}

}  // namespace

api::Result<std::shared_ptr<ssl::context>> MakeTlsContext(const TlsFiles& files) {
  auto context = std::make_shared<ssl::context>(ssl::context::tls_server);
  // TLS 1.2 and 1.3 only; the older versions and compression have known attacks.
  context->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                       ssl::context::no_sslv3 | ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 |
                       ssl::context::no_compression | ssl::context::single_dh_use);
  boost::system::error_code ec;
  const auto fail = [&](std::string_view flag) {
    return api::InvalidArgument(std::string(flag) + ": " + ec.message());
  };
  context->use_certificate_chain(boost::asio::buffer(files.cert_pem), ec);
  if (ec) return fail("--tls-cert");
  context->use_private_key(boost::asio::buffer(files.key_pem), ssl::context::pem, ec);
  if (ec) return fail("--tls-key");
  if (!files.client_ca_pem.empty()) {
    context->add_certificate_authority(boost::asio::buffer(files.client_ca_pem), ec);
    if (ec) return fail("--tls-client-ca");
    context->set_verify_mode(ssl::verify_peer | ssl::verify_fail_if_no_peer_cert, ec);
    if (ec) return fail("--tls-client-ca");
  }
  return context;
}

api::Result<std::optional<TlsFiles>> ReadTlsFiles(const ServerOptions& options) {
  if (options.tls_cert.empty()) return std::optional<TlsFiles>();
  TlsFiles files;
  auto cert = ReadPem(options.tls_cert, "--tls-cert");
  if (!cert.ok()) return cert.error();
  files.cert_pem = std::move(cert.value());
  auto key = ReadPem(options.tls_key, "--tls-key");
  if (!key.ok()) return key.error();
  files.key_pem = std::move(key.value());
  if (!options.tls_client_ca.empty()) {
    auto ca = ReadPem(options.tls_client_ca, "--tls-client-ca");
    if (!ca.ok()) return ca.error();
    files.client_ca_pem = std::move(ca.value());
  }
  return std::optional<TlsFiles>(std::move(files));
}

}  // namespace radalign::service
