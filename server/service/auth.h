// Bearer tokens (--auth-tokens-file, API.md "Security and overload"): Fit and Simulate need
// `authorization: Bearer <token>` with one of the file's tokens; health, readiness and metrics stay
// open. Only SHA-256 digests of the tokens are kept, and a presented token is compared by its
// digest with CRYPTO_memcmp against every one, so neither a token's bytes nor its length shows in
// the time an answer takes.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "api/error.h"

namespace radalign::service {

class BearerTokens {
 public:
  using Digest = std::array<unsigned char, 32>;

  // One token a line; blank lines and lines starting with '#' are skipped, surrounding spaces
  // and a CR trimmed. An unreadable file, or one without a token, is an error naming the file.
  static api::Result<BearerTokens> Load(const std::string& path);
  static BearerTokens FromList(const std::vector<std::string>& tokens);

  // `authorization` is the header's value (empty when absent). OK, or UNAUTHENTICATED saying
  // what was wrong, never echoing what was sent.
  std::optional<api::Error> Check(std::string_view authorization) const;

 private:
  std::vector<Digest> digests_;
};

// The WWW-Authenticate value sent with every UNAUTHENTICATED answer (RFC 6750).
inline constexpr std::string_view kBearerChallenge = "Bearer";

}  // namespace radalign::service
