#include "security.h"

#include <cstdlib>
#include <fstream>
#include <sstream>

namespace radalign::client {
namespace {

api::Result<std::string> ReadFile(const std::string& path, std::string_view flag) {
  std::ifstream file(path, std::ios::binary);
  std::stringstream text;
  if (file) text << file.rdbuf();
  if (!file || file.bad()) {
    return api::InvalidArgument(std::string(flag) + ": cannot read '" + path + "'");
  }
  return text.str();
}

std::string_view Trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t' || text.back() == '\r')) {
    text.remove_suffix(1);
  }
  return text;
}

// The first line that is neither blank nor a '#' comment: the server's tokens file format.
std::string FirstToken(const std::string& text) {
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    const std::string_view token = Trim(line);
    if (!token.empty() && token.front() != '#') return std::string(token);
  }
  return {};
}

}  // namespace

bool IsSecurityFlag(std::string_view flag) {
  return flag == "--tls-ca" || flag == "--tls-cert" || flag == "--tls-key" ||
         flag == "--token-file";
}

std::optional<api::Error> SetSecurityFlag(std::string_view flag, const std::string& value,
                                          SecuritySpec* spec) {
  if (value.empty()) return api::InvalidArgument(std::string(flag) + ": empty file name");
  if (flag == "--tls-ca") spec->ca_file = value;
  if (flag == "--tls-cert") spec->cert_file = value;
  if (flag == "--tls-key") spec->key_file = value;
  if (flag == "--token-file") spec->token_file = value;
  return std::nullopt;
}

api::Result<Credentials> LoadCredentials(const SecuritySpec& spec, bool https) {
  if (spec.cert_file.empty() != spec.key_file.empty()) {
    return api::InvalidArgument("--tls-cert and --tls-key: give both or neither");
  }
  Credentials credentials;
  credentials.tls = https || !spec.ca_file.empty() || !spec.cert_file.empty();
  const std::pair<const std::string*, std::string*> files[] = {
      {&spec.ca_file, &credentials.ca_pem},
      {&spec.cert_file, &credentials.cert_pem},
      {&spec.key_file, &credentials.key_pem}};
  const char* flags[] = {"--tls-ca", "--tls-cert", "--tls-key"};
  for (int i = 0; i < 3; ++i) {
    if (files[i].first->empty()) continue;
    auto text = ReadFile(*files[i].first, flags[i]);
    if (!text.ok()) return text.error();
    *files[i].second = std::move(text.value());
  }
  if (!spec.token_file.empty()) {
    auto text = ReadFile(spec.token_file, "--token-file");
    if (!text.ok()) return text.error();
    credentials.token = FirstToken(*text);
    if (credentials.token.empty()) {
      return api::InvalidArgument("--token-file: '" + spec.token_file + "' holds no token");
    }
  } else if (const char* token = std::getenv("RADALIGN_TOKEN"); token != nullptr) {
    credentials.token = std::string(Trim(token));
  }
  return credentials;
}

}  // namespace radalign::client
