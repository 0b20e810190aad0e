// What a hostile or buggy client can send that the HTTP server refuses before any body byte
// (CheckFraming, HeaderTooLarge), what the request log makes of the strings it echoes, and the
// settings that bound connections.
#include <gtest/gtest.h>

#include <string>
#include <string_view>

#include "service/error_mapping.h"
#include "service/http_router.h"
#include "service/options.h"
#include "service/request_log.h"

namespace radalign::service {
namespace {

// The status a framing refusal is answered with; 0 when the request is accepted.
int FramingStatus(const RequestFraming& framing) {
  const auto refusal = CheckFraming(framing);
  return refusal ? ToHttpReply(*refusal).status : 0;
}

TEST(CheckFraming, FollowsRfc9112) {
  struct Row {
    std::string_view what;
    RequestFraming framing;
    int status;
  };
  const Row rows[] = {
      {"plain HTTP/1.1", {11, 1, "", true}, 0},
      {"chunked", {11, 1, "chunked", false}, 0},
      {"chunked in another case, with spaces", {11, 1, " Chunked ", false}, 0},
      {"HTTP/1.0 without Host", {10, 0, "", false}, 0},
      {"HTTP/1.1 without Host", {11, 0, "", false}, 400},
      {"two Host fields", {11, 2, "", false}, 400},
      {"Content-Length and Transfer-Encoding", {11, 1, "chunked", true}, 400},
      {"chunked not last", {11, 1, "chunked, gzip", false}, 400},
      {"no chunked at all", {11, 1, "gzip", false}, 400},
      {"chunked twice", {11, 1, "chunked, chunked", false}, 400},
      {"Transfer-Encoding in HTTP/1.0", {10, 1, "chunked", false}, 400},
      {"an unknown coding before chunked", {11, 1, "gzip, chunked", false}, 501},
      {"identity, removed by RFC 9112", {11, 1, "identity, chunked", false}, 501},
      {"a coding with a parameter", {11, 1, "x-custom;a=1, chunked", false}, 501},
  };
  for (const Row& row : rows) {
    EXPECT_EQ(FramingStatus(row.framing), row.status) << row.what;
  }
}

TEST(HeaderTooLarge, IsA414WhileTheRequestLineIsIncompleteElseA431) {
  EXPECT_EQ(ToHttpReply(HeaderTooLarge(false, 16384)).status, 414);
  EXPECT_EQ(ToHttpReply(HeaderTooLarge(true, 16384)).status, 431);
  EXPECT_EQ(ToHttpReply(BodiesInFlightOver(1 << 20)).status, 429);
}

// The text that LogLine makes of one value, without "ts=... key=".
std::string Logged(std::string_view value) {
  LogLine line;
  line.Add("k", value);
  const std::string& text = line.text();
  return text.substr(text.find(" k=") + 3);
}

TEST(LogLine, EscapesWhatIsNotPrintableUtf8) {
  EXPECT_EQ(Logged("plain"), "plain");
  EXPECT_EQ(Logged(""), "\"\"");
  EXPECT_EQ(Logged("a b"), "\"a b\"");
  EXPECT_EQ(Logged("say \"hi\"\\"), R"("say \"hi\"\\")");
  EXPECT_EQ(Logged("line\nnext\r\t"), R"("line\nnext\r\t")");
  EXPECT_EQ(Logged(std::string_view("nul\0bell\a", 9)), R"("nul\x00bell\x07")");
  EXPECT_EQ(Logged("del\x7f"), R"("del\x7f")");
  // Well-formed UTF-8 stays as it is; a byte that is not is escaped, and so is a surrogate.
  EXPECT_EQ(Logged("Zürich"), "Zürich");
  EXPECT_EQ(Logged("\xff\xfe"), R"("\xff\xfe")");
  EXPECT_EQ(Logged("cut \xc3"), R"("cut \xc3")");
  EXPECT_EQ(Logged("\xed\xa0\x80"), R"("\xed\xa0\x80")");
  EXPECT_EQ(Logged("\xc0\xaf"), R"("\xc0\xaf")");  // overlong '/'
}

TEST(LogLine, CutsALongValueAndSaysHowLongItWas) {
  const std::string url(16 * 1024, 'a');
  const std::string logged = Logged(url);
  EXPECT_EQ(logged, "\"" + std::string(512, 'a') + "...(16384 bytes)\"");
  // A line with it is short.
  LogLine line;
  line.Add("route", url).Add("error", "no route for GET /" + url);
  EXPECT_LT(line.text().size(), 1300u);
}

TEST(ConnectionOptions, BodiesInFlightMustHoldTheLargestBody) {
  const auto no_environment = [](const std::string&) -> std::optional<std::string> {
    return std::nullopt;
  };
  const auto defaults = ParseCommandLine({}, no_environment);
  ASSERT_TRUE(defaults.ok());
  EXPECT_EQ(defaults->options.http_body_bytes_in_flight, 0u);  // 4 x the message limit
  EXPECT_EQ(defaults->options.max_http_connections, 0);        // from the descriptor limit
  const auto refused = ParseCommandLine(
      {"--max-message-bytes", "2048", "--http-body-bytes-in-flight", "2047"}, no_environment);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message.find("--http-body-bytes-in-flight"), std::string::npos);
  EXPECT_TRUE(
      ParseCommandLine({"--max-message-bytes", "2048", "--http-body-bytes-in-flight", "2048",
                        "--max-http-connections", "5", "--grpc-max-connection-idle-s", "0.5"},
                       no_environment)
          .ok());
}

}  // namespace
}  // namespace radalign::service
