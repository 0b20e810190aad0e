// The security pieces without a socket (README "Security"): the bearer tokens file and its
// check, the security flags, and what each listener serves (ScreenRoute).
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/command_line.h"
#include "service/auth.h"
#include "service/http_router.h"
#include "service/options.h"
#include "service/tls.h"

namespace radalign::service {
namespace {

using api::ErrorCode;

class TempFile {
 public:
  explicit TempFile(const std::string& text) {
    path_ = std::filesystem::temp_directory_path() /
            ("radalign_security_test_" + std::to_string(++counter_) + "_" +
             std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
    std::ofstream(path_) << text;
  }
  ~TempFile() { std::filesystem::remove(path_); }
  std::string path() const { return path_.string(); }

 private:
  static inline int counter_ = 0;
  std::filesystem::path path_;
};

TEST(BearerTokens, TheFileSkipsBlankLinesAndCommentsAndTrims) {
  const TempFile file("# operators\n\n  alpha-token \r\nbeta\n#gamma\n");
  auto tokens = BearerTokens::Load(file.path());
  ASSERT_TRUE(tokens.ok()) << tokens.error().message;
  EXPECT_FALSE(tokens->Check("Bearer alpha-token").has_value());
  EXPECT_FALSE(tokens->Check("Bearer beta").has_value());
  EXPECT_FALSE(tokens->Check("bearer beta").has_value());  // the scheme has no case (RFC 7235)
  EXPECT_TRUE(tokens->Check("Bearer #gamma").has_value());
  EXPECT_TRUE(tokens->Check("Bearer gamma").has_value());
  EXPECT_TRUE(tokens->Check("Bearer operators").has_value());
}

TEST(BearerTokens, RefusesWhatIsNotOneOfTheTokensWithoutEchoingIt) {
  const BearerTokens tokens = BearerTokens::FromList({"s3cret"});
  for (const char* header : {"", "s3cret", "Basic s3cret", "Bearer", "Bearer ", "Bearer s3cre",
                             "Bearer s3cret2", "Bearer S3CRET", "Bearer x"}) {
    SCOPED_TRACE(header);
    const auto refused = tokens.Check(header);
    ASSERT_TRUE(refused.has_value());
    EXPECT_EQ(refused->code, ErrorCode::kUnauthenticated);
    EXPECT_EQ(refused->message.find("s3cre"), std::string::npos) << refused->message;
  }
  EXPECT_FALSE(tokens.Check("Bearer s3cret").has_value());
  EXPECT_FALSE(tokens.Check("Bearer  s3cret ").has_value());
}

TEST(BearerTokens, AnUnreadableOrEmptyFileIsRefused) {
  auto missing = BearerTokens::Load("/nonexistent/radalign/tokens");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().message.rfind("--auth-tokens-file: cannot read", 0), 0u)
      << missing.error().message;
  const TempFile empty("# nothing but comments\n\n   \n");
  auto none = BearerTokens::Load(empty.path());
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().message.find("holds no token"), std::string::npos);
}

using testing::Parse;

TEST(SecurityOptions, OffByDefaultAndSetByFlagOrVariable) {
  auto parsed = Parse({});
  ASSERT_TRUE(parsed.ok());
  EXPECT_TRUE(parsed->options.tls_cert.empty());
  EXPECT_TRUE(parsed->options.auth_tokens_file.empty());
  EXPECT_TRUE(parsed->options.metrics_listen.empty());

  parsed = Parse({"--tls-cert", "c.pem", "--metrics-listen=127.0.0.1:0"},
                 {{"RADALIGN_TLS_CERT", "other.pem"},
                  {"RADALIGN_TLS_KEY", "k.pem"},
                  {"RADALIGN_TLS_CLIENT_CA", "ca.pem"},
                  {"RADALIGN_AUTH_TOKENS_FILE", "tokens"}});
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  EXPECT_EQ(parsed->options.tls_cert, "c.pem");  // the flag wins
  EXPECT_EQ(parsed->options.tls_key, "k.pem");
  EXPECT_EQ(parsed->options.tls_client_ca, "ca.pem");
  EXPECT_EQ(parsed->options.auth_tokens_file, "tokens");
  EXPECT_EQ(parsed->options.metrics_listen, "127.0.0.1:0");

  const std::string usage = Usage();
  for (const char* name :
       {"--tls-cert", "RADALIGN_TLS_CERT", "--tls-key", "RADALIGN_TLS_KEY", "--tls-client-ca",
        "RADALIGN_TLS_CLIENT_CA", "--auth-tokens-file", "RADALIGN_AUTH_TOKENS_FILE",
        "--metrics-listen", "RADALIGN_METRICS_LISTEN"}) {
    EXPECT_NE(usage.find(name), std::string::npos) << name;
  }
}

TEST(SecurityOptions, FlagsThatOnlyWorkTogether) {
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"--tls-cert", "c.pem"}, "--tls-cert and --tls-key: give both or neither"},
      {{"--tls-key", "k.pem"}, "--tls-cert and --tls-key: give both or neither"},
      {{"--tls-client-ca", "ca.pem"}, "--tls-client-ca: needs --tls-cert and --tls-key"},
      {{"--tls-cert", ""}, "--tls-cert: an empty file name"},
      {{"--metrics-listen", "nowhere"}, "--metrics-listen: "},
  };
  for (const auto& [args, prefix] : cases) {
    auto parsed = Parse(args);
    ASSERT_FALSE(parsed.ok()) << prefix;
    EXPECT_EQ(parsed.error().message.rfind(prefix, 0), 0u) << parsed.error().message;
  }
}

TEST(SecurityOptions, TlsFilesThatCannotBeReadOrUsedNameTheirFlag) {
  ServerOptions options;
  EXPECT_FALSE(ReadTlsFiles(options)->has_value());  // TLS off
  options.tls_cert = "/nonexistent/cert.pem";
  options.tls_key = "/nonexistent/key.pem";
  auto missing = ReadTlsFiles(options);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().message.rfind("--tls-cert: cannot read", 0), 0u);

  const TempFile not_pem("hello\n");
  options.tls_cert = not_pem.path();
  auto garbage = ReadTlsFiles(options);
  ASSERT_FALSE(garbage.ok());
  EXPECT_NE(garbage.error().message.find("holds no PEM block"), std::string::npos);

  const std::string bad_pem = "-----BEGIN CERTIFICATE-----\nAAAA\n-----END CERTIFICATE-----\n";
  const auto context = MakeTlsContext({bad_pem, bad_pem, ""});
  ASSERT_FALSE(context.ok());
  EXPECT_EQ(context.error().message.rfind("--tls-cert: ", 0), 0u) << context.error().message;
}

// --- what each listener serves -------------------------------------------------------------------

RouteDecision Screened(std::string_view method, std::string_view target,
                       std::string_view content_type, std::string_view authorization,
                       const ListenerPolicy& policy) {
  RouteDecision decision = RouteRequest(method, target, content_type, 10, 1000);
  ScreenRoute(target, authorization, policy, &decision);
  return decision;
}

TEST(ScreenRoute, TokensGuardFitAndSimulateOnly) {
  const BearerTokens tokens = BearerTokens::FromList({"t"});
  const ListenerPolicy policy{true, true, &tokens};
  for (const char* path : {"/v1/alignment:fit", "/v1/scenarios:simulate"}) {
    SCOPED_TRACE(path);
    auto d = Screened("POST", path, "application/json", "", policy);
    ASSERT_TRUE(d.error.has_value());
    EXPECT_EQ(d.error->code, ErrorCode::kUnauthenticated);
    d = Screened("POST", path, "application/json", "Bearer wrong", policy);
    ASSERT_TRUE(d.error.has_value());
    EXPECT_EQ(d.error->code, ErrorCode::kUnauthenticated);
    // Nothing more is learnt without a token: not even that the content type is wrong.
    d = Screened("POST", path, "text/plain", "", policy);
    EXPECT_EQ(d.error->code, ErrorCode::kUnauthenticated);
    EXPECT_FALSE(Screened("POST", path, "application/json", "Bearer t", policy).error);
    // A 405 stays a 405.
    d = Screened("GET", path, "", "", policy);
    EXPECT_EQ(d.error->code, ErrorCode::kUnimplemented);
  }
  for (const char* path : {"/healthz", "/readyz", "/metrics"}) {
    EXPECT_FALSE(Screened("GET", path, "", "", policy).error) << path;
  }
}

TEST(ScreenRoute, MetricsListenerSplitsTheRoutes) {
  const ListenerPolicy api{true, false, nullptr};
  const ListenerPolicy metrics{false, true, nullptr};
  auto d = Screened("GET", "/metrics?x=1", "", "", api);
  ASSERT_TRUE(d.error.has_value());
  EXPECT_EQ(d.error->code, ErrorCode::kNotFound);
  EXPECT_EQ(d.route, HttpRoute::kUnmatched);
  EXPECT_EQ(d.error->message, "no route for /metrics on this listener");
  EXPECT_FALSE(Screened("GET", "/metrics", "", "", metrics).error);
  d = Screened("POST", "/v1/alignment:fit", "application/json", "", metrics);
  EXPECT_EQ(d.error->code, ErrorCode::kNotFound);
  for (const char* path : {"/healthz", "/readyz"}) {
    EXPECT_FALSE(Screened("GET", path, "", "", api).error) << path;
    EXPECT_FALSE(Screened("GET", path, "", "", metrics).error) << path;
  }
}

}  // namespace
}  // namespace radalign::service
