#include "service/auth.h"

#include <openssl/crypto.h>
#include <openssl/sha.h>

#include <fstream>
#include <sstream>

namespace radalign::service {
namespace {

BearerTokens::Digest Sha256(std::string_view text) {
  BearerTokens::Digest digest{};
  SHA256(reinterpret_cast<const unsigned char*>(text.data()), text.size(), digest.data());
  return digest;
}

std::string_view Trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t' || text.back() == '\r')) {
    text.remove_suffix(1);
  }
  return text;
}

bool StartsWithIgnoreCase(std::string_view text, std::string_view prefix) {
  if (text.size() < prefix.size()) return false;
  for (std::size_t i = 0; i < prefix.size(); ++i) {
    const auto lower = [](char c) { return c >= 'A' && c <= 'Z' ? char(c - 'A' + 'a') : c; };
    if (lower(text[i]) != lower(prefix[i])) return false;
  }
  return true;
}

}  // namespace

api::Result<BearerTokens> BearerTokens::Load(const std::string& path) {
  std::ifstream file(path);
  std::stringstream text;
  if (file) text << file.rdbuf();
  if (!file || file.bad()) {
    return api::InvalidArgument("--auth-tokens-file: cannot read '" + path + "'");
  }
  std::vector<std::string> tokens;
  std::string line;
  while (std::getline(text, line)) {
    const std::string_view token = Trim(line);
    if (token.empty() || token.front() == '#') continue;
    tokens.emplace_back(token);
  }
  if (tokens.empty()) {
    return api::InvalidArgument("--auth-tokens-file: '" + path + "' holds no token");
  }
  return FromList(tokens);
}

BearerTokens BearerTokens::FromList(const std::vector<std::string>& tokens) {
  BearerTokens result;
  for (const std::string& token : tokens) result.digests_.push_back(Sha256(token));
  return result;
}

std::optional<api::Error> BearerTokens::Check(std::string_view authorization) const {
  constexpr std::string_view kScheme = "Bearer ";
  if (!StartsWithIgnoreCase(authorization, kScheme)) {
    return api::Error{api::ErrorCode::kUnauthenticated,
                      "authorization: send 'authorization: Bearer <token>'"};
  }
  const Digest presented = Sha256(Trim(authorization.substr(kScheme.size())));
  // Every digest is compared, so the time does not tell which one (if any) matched.
  int matches = 0;
  for (const Digest& digest : digests_) {
    matches |= CRYPTO_memcmp(presented.data(), digest.data(), digest.size()) == 0;
  }
  if (matches != 0) return std::nullopt;
  return api::Error{api::ErrorCode::kUnauthenticated, "authorization: the token is not accepted"};
}

}  // namespace radalign::service
