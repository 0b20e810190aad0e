// TLS and bearer tokens for the remote transports (README "Security"): --tls-ca FILE (trust; turns
// TLS on for --grpc), --tls-cert FILE --tls-key FILE (a client certificate, for mutual TLS), and
// the token from --token-file FILE, else $RADALIGN_TOKEN, sent as `authorization: Bearer <token>`.
// --http https://... speaks TLS with the system's CAs unless --tls-ca names others.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "api/error.h"

namespace radalign::client {

struct SecuritySpec {
  std::string ca_file;     // --tls-ca
  std::string cert_file;   // --tls-cert
  std::string key_file;    // --tls-key
  std::string token_file;  // --token-file
};

// What the files and the environment hold, read once before the first call.
struct Credentials {
  bool tls = false;      // --grpc: any --tls-* given; --http: an https:// URL
  std::string ca_pem;    // empty: the system's trust store
  std::string cert_pem;  // client certificate chain (with key_pem)
  std::string key_pem;
  std::string token;  // empty: no authorization header
};

// True for --tls-ca, --tls-cert, --tls-key and --token-file.
bool IsSecurityFlag(std::string_view flag);
// Stores `value` of such a flag; an error for an empty file name.
std::optional<api::Error> SetSecurityFlag(std::string_view flag, const std::string& value,
                                          SecuritySpec* spec);

// Reads the files (an error names the flag of one that cannot be read, or a certificate without
// its key) and $RADALIGN_TOKEN. `https`: the --http URL asks for TLS.
api::Result<Credentials> LoadCredentials(const SecuritySpec& spec, bool https);

// The options above, for the remote commands' --help.
inline constexpr std::string_view kSecurityUsage =
    R"(
TLS and tokens (remote transports):
  --tls-ca FILE         trust these CA certificates (PEM); turns TLS on for --grpc;
                        --http https://... uses the system's CAs without it
  --tls-cert FILE       client certificate (PEM), with --tls-key, for mutual TLS
  --tls-key FILE        its private key (PEM)
  --token-file FILE     send its first token as 'authorization: Bearer <token>'
                        (default: $RADALIGN_TOKEN, if set)
)";

}  // namespace radalign::client
