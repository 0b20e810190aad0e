// The JSON number reader (api/json/number_reader.h) on its own: every token shape rounded bit for
// bit as C strtod rounds it, by each reader (the SSE2 column token, the plain token, the column
// scan) and through api::ParseJson in three layouts; and the checks that mirror protobuf 3.21's
// (numeric strings, integer ranges, the JSON number grammar).
#include "api/json/number_reader.h"

#include <google/protobuf/repeated_field.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "api/json/json.h"
#include "json_test_support.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api::json {
namespace {

using json_test::Outcome;
using json_test::Protobuf;

const google::protobuf::Message& kFit = v1::FitRequest::default_instance();

// What strtod gives for `token`, except that protobuf reads an integer token "-0" as the integer
// zero.
double StrtodValue(const std::string& token) {
  const double value = std::strtod(token.c_str(), nullptr);
  if (value == 0 && token.find_first_of(".eE") == std::string::npos) return 0.0;
  return value;
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// `text` followed by the parser's padding, as the readers see a document.
std::string Padded(const std::string& text) { return text + std::string(kJsonPadding_bytes, ' '); }

// Number tokens of every shape: the shortest forms of random doubles, integers of 1 to 22
// digits, int.frac with leading zeros and up to 24 digits, maybe an exponent; and the edges.
std::vector<std::string> TokensOfEveryShape() {
  std::mt19937_64 rng(20261214);
  const auto digits = [&rng](int n, bool first_nonzero) {
    std::string out;
    for (int i = 0; i < n; ++i) {
      out += static_cast<char>('0' + (i == 0 && first_nonzero ? 1 + rng() % 9 : rng() % 10));
    }
    return out;
  };
  std::vector<std::string> tokens;
  for (int i = 0; i < 60000; ++i) {
    std::string t = rng() % 3 == 0 ? "-" : "";
    const int shape = static_cast<int>(rng() % 5);
    if (shape == 0) {  // the shortest form of a random double, as printers write it
      double v;
      do {
        const std::uint64_t bits = rng();
        std::memcpy(&v, &bits, sizeof v);
      } while (!std::isfinite(v));
      char buf[40];
      std::snprintf(buf, sizeof buf, "%.17g", std::abs(v));
      t += buf;
    } else if (shape == 1) {  // an integer of 1 to 22 digits
      t += digits(1 + static_cast<int>(rng() % 22), true);
    } else {  // int.frac with leading zeros, up to 24 digits, maybe an exponent
      t += rng() % 2 ? "0" : digits(1 + static_cast<int>(rng() % 10), true);
      t += '.';
      t.append(rng() % 4 == 0 ? rng() % 12 : 0, '0');
      t += digits(1 + static_cast<int>(rng() % 14), false);
      if (shape == 4) {
        t += (rng() % 2 ? "e" : "E");
        t += (rng() % 3 == 0 ? "+" : rng() % 2 ? "-" : "");
        t += std::to_string(rng() % 330);
      }
    }
    const double reference = std::strtod(t.c_str(), nullptr);
    if (std::isfinite(reference)) tokens.push_back(std::move(t));
  }
  for (const char* edge :
       {"0", "-0", "0.0", "-0.0", "0e0", "-0e-5", "4.9406564584124654e-324",
        "2.2250738585072011e-308", "2.2250738585072014e-308", "1.7976931348623157e308",
        "9007199254740993", "9999999999999999999", "18446744073709551615",
        "0.1000000000000000055511151231257827", "1e-400", "123456789012345678e-5",
        // the edges of the SSE2 reader: 19 and 20 digits, the dot anywhere, zeros
        "1234567890.123456789", "0.123456789012345678", "-9999999999999999999",
        "12345678901234567890", "1234567890.1234567890", "12345678901234567.8",
        "1.234567890123456789", "-0.000000000000000001", "0.00", "-0.00", "5", "-5", "0.5"}) {
    tokens.emplace_back(edge);
  }
  return tokens;
}

// Number tokens of every shape the hot path reads itself (up to 19 significant digits, 8 at a
// time) and of those it leaves to simdjson and strtod: each column value bit for bit as C strtod
// rounds it, and the message equal to protobuf's.
TEST(FastJsonNumbers, EveryTokenShapeRoundsAsStrtod) {
  const std::vector<std::string> tokens = TokensOfEveryShape();
  // Three layouts: all in one array (whose exotic tokens send it element by element through
  // simdjson), one token an array (the plain ones read straight from the text), and the plain ones
  // in one array with every kind of space (the same, past the spaces).
  const auto is_plain = [](const std::string& t) {
    return t.find_first_of("eE") == std::string::npos && t.size() <= 20;
  };
  std::string one_array = R"({"tracks": [{"rangeM": [)", one_each = R"({"tracks": [)",
              spaced = R"({"tracks": [{"rangeM": [)";
  std::vector<std::string> plain;
  for (std::size_t i = 0; i < tokens.size(); ++i) {
    one_array.append(i ? ", " : "").append(tokens[i]);
    one_each.append(i ? "," : "").append(R"({"rangeM":[)").append(tokens[i]).append("]}");
    if (is_plain(tokens[i])) {
      static constexpr const char* kSpaces[] = {"", " ", "\n", "\t ", "\r\n  "};
      spaced.append(plain.empty() ? "" : ",").append(kSpaces[plain.size() % 5]);
      spaced.append(tokens[i]).append(kSpaces[(plain.size() + 2) % 5]);
      plain.push_back(tokens[i]);
    }
  }
  one_array += "]}]}";
  one_each += "]}";
  spaced += "]}]}";
  ASSERT_GT(plain.size(), tokens.size() / 2);

  const auto expect_strtod = [](const std::string& token, double got) {
    double expected = std::strtod(token.c_str(), nullptr);
    // protobuf reads an integer token "-0" as the integer zero.
    if (expected == 0 && token.find_first_of(".eE") == std::string::npos) expected = 0.0;
    if (std::memcmp(&got, &expected, sizeof got) == 0) return true;
    ADD_FAILURE() << token << ": " << got << " (expected " << expected << ")";
    return false;
  };
  for (const std::string* json : {&one_array, &one_each, &spaced}) {
    const auto parsed = ParseJsonAs<v1::FitRequest>(*json);
    ASSERT_TRUE(parsed.ok()) << parsed.error().message;
    std::vector<double> got;
    for (const v1::Track& t : parsed->tracks())
      got.insert(got.end(), t.range_m().begin(), t.range_m().end());
    const std::vector<std::string>& expected = json == &spaced ? plain : tokens;
    ASSERT_EQ(got.size(), expected.size());
    int mismatches = 0;
    for (std::size_t i = 0; i < expected.size() && mismatches < 5; ++i) {
      mismatches += !expect_strtod(expected[i], got[i]);
    }
    EXPECT_EQ(mismatches, 0);
    const Outcome reference = Protobuf(kFit, *json);
    ASSERT_TRUE(reference.ok) << reference.error;
    EXPECT_EQ(parsed->SerializeAsString(), reference.message->SerializeAsString());
  }
}

// Each reader on each token alone: what it takes it rounds exactly as strtod does, and it takes
// nearly all the tokens meant for it (RoundDecimal declines the rare ones Eisel-Lemire cannot
// decide, and those with more than 19 digits).
TEST(JsonNumberReader, EachReaderRoundsEveryTokenItTakesAsStrtod) {
  // Taken of those meant for the reader (plain tokens of at most 19 significant digits; for the
  // SSE2 reader at most 19 digits in all, leading zeros of a fraction included).
  int plain_taken = 0, plain_meant = 0, short_taken = 0, short_meant = 0, mismatches = 0;
  for (const std::string& token : TokensOfEveryShape()) {
    const double expected = StrtodValue(token);
    const std::string text = Padded(token + ",");
    const char* const end = text.data() + token.size() + 1;
    const bool exponent = token.find_first_of("eE") != std::string::npos;
    const bool meant = SignificantDigits(token) <= 19 && !exponent;
    std::size_t digit_count = 0;
    for (const char c : token) digit_count += c >= '0' && c <= '9';
    const bool meant_short = meant && digit_count <= 19;
    plain_meant += meant;
    short_meant += meant_short;
    double v = 0;
    if (const char* stop = ReadPlainNumber(text.data(), end, &v)) {
      plain_taken += meant;
      EXPECT_EQ(stop, text.data() + token.size()) << token;
      if (!SameBits(v, expected) && ++mismatches < 5) ADD_FAILURE() << token << ": " << v;
    }
    if (const char* stop = ReadShortNumber(text.data(), end, &v)) {
      short_taken += meant_short;
      EXPECT_EQ(*stop, ',') << token;
      EXPECT_EQ(stop, text.data() + token.size()) << token;
      if (!SameBits(v, expected) && ++mismatches < 5) ADD_FAILURE() << token << ": " << v;
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(plain_taken, plain_meant * 99 / 100);
#if defined(__SSE2__)
  EXPECT_GT(short_taken, short_meant * 99 / 100);
#endif
  std::printf("plain reader: %d of %d; SSE2 reader: %d of %d\n", plain_taken, plain_meant,
              short_taken, short_meant);
}

// A column scan reads a whole array of plain tokens with any spaces, and at the first token it
// does not take leaves the column as it was.
TEST(JsonNumberReader, ScanDoublesReadsAColumnOrLeavesItAsItWas) {
  google::protobuf::RepeatedField<double> column;
  column.Add(7.0);
  const std::string text = Padded("[ 1.5,-0.25 ,\n3 ,\t0.1]");
  ASSERT_TRUE(ScanDoubles(text.data(), text.data() + text.size() - kJsonPadding_bytes, &column));
  ASSERT_EQ(column.size(), 5);
  EXPECT_EQ(column[0], 7.0);
  EXPECT_EQ(column[1], 1.5);
  EXPECT_EQ(column[2], -0.25);
  EXPECT_EQ(column[3], 3.0);
  EXPECT_TRUE(SameBits(column[4], 0.1));
  const std::string empty = Padded("[ ]");
  EXPECT_TRUE(ScanDoubles(empty.data(), empty.data() + 3, &column));
  EXPECT_EQ(column.size(), 5);
  for (const char* bad : {"[1, \"x\"]", "[1, null]", "[1,]", "[1 2]", "[01.5]", "[1e400]",
                          "[0.1000000000000000055511151231257827]", "[1, 2"}) {
    const std::string padded = Padded(bad);
    EXPECT_FALSE(ScanDoubles(padded.data(), padded.data() + std::strlen(bad), &column)) << bad;
    EXPECT_EQ(column.size(), 5) << bad;
  }
}

// The sign of a zero, the table range and an exact value.
TEST(JsonNumberReader, RoundDecimal) {
  double v = 1;
  ASSERT_TRUE(RoundDecimal(0, 0, true, true, &v));
  EXPECT_FALSE(std::signbit(v));  // "-0": protobuf's integer zero
  ASSERT_TRUE(RoundDecimal(0, -1, true, false, &v));
  EXPECT_TRUE(std::signbit(v));  // "-0.0"
  ASSERT_TRUE(RoundDecimal(15, -1, true, false, &v));
  EXPECT_EQ(v, -1.5);
  EXPECT_FALSE(RoundDecimal(1, -400, false, false, &v));
  EXPECT_FALSE(RoundDecimal(1, 400, false, false, &v));
}

TEST(JsonNumberReader, IsJsonNumberIsRfc8259) {
  for (const char* good : {"0", "-0", "1", "-1.5", "0.5", "1e5", "1E+5", "1.5e-5", "10"}) {
    EXPECT_TRUE(IsJsonNumber(good)) << good;
  }
  for (const char* bad :
       {"", "-", "+1", "01", "-01", "1.", ".5", "-.5", "1e", "1e+", "0x10", "1.5.", "NaN", " 1"}) {
    EXPECT_FALSE(IsJsonNumber(bad)) << bad;
  }
  EXPECT_EQ(SignificantDigits("-0.00123e5"), 3);
  EXPECT_EQ(SignificantDigits("1200"), 4);
}

// As protobuf 3.21's safe_strto32 and friends.
TEST(JsonNumberReader, StringToIntegerAsProtobuf) {
  std::int32_t i32 = 0;
  EXPECT_TRUE(StringToInteger("+7", &i32) && i32 == 7);
  EXPECT_TRUE(StringToInteger("007", &i32) && i32 == 7);
  EXPECT_TRUE(StringToInteger("-2147483648", &i32) && i32 == -2147483647 - 1);
  EXPECT_FALSE(StringToInteger("2147483648", &i32));
  EXPECT_FALSE(StringToInteger("1e2", &i32));
  EXPECT_FALSE(StringToInteger(" 1", &i32));
  EXPECT_FALSE(StringToInteger("+-1", &i32));
  EXPECT_FALSE(StringToInteger("", &i32));
  std::uint32_t u32 = 0;
  EXPECT_FALSE(StringToInteger("-0", &u32));
  EXPECT_TRUE(StringToInteger("4294967295", &u32) && u32 == 4294967295u);
  std::int64_t i64 = 0;
  EXPECT_TRUE(StringToInteger("-9223372036854775808", &i64) &&
              i64 == std::numeric_limits<std::int64_t>::min());
  EXPECT_FALSE(StringToInteger("-9223372036854775809", &i64));
  std::uint64_t u64 = 0;
  EXPECT_TRUE(StringToInteger("18446744073709551615", &u64) &&
              u64 == std::numeric_limits<std::uint64_t>::max());
  EXPECT_FALSE(StringToInteger("18446744073709551616", &u64));
}

// As protobuf 3.21's DataPiece::ToDouble: strtod over the whole string, trailing whitespace
// allowed, no leading space, finite.
TEST(JsonNumberReader, StringToDoubleAsProtobuf) {
  double v = 0;
  EXPECT_TRUE(StringToDouble("1.5", &v) && v == 1.5);
  EXPECT_TRUE(StringToDouble("+1", &v) && v == 1);
  EXPECT_TRUE(StringToDouble(".5", &v) && v == 0.5);
  EXPECT_TRUE(StringToDouble("1\n", &v) && v == 1);
  EXPECT_TRUE(StringToDouble("0x10", &v) && v == 16);
  EXPECT_TRUE(StringToDouble("1e-400", &v) && v == 0);
  EXPECT_FALSE(StringToDouble(" 1", &v));
  EXPECT_FALSE(StringToDouble("1 ", &v));
  EXPECT_FALSE(StringToDouble("", &v));
  EXPECT_FALSE(StringToDouble("x", &v));
  EXPECT_FALSE(StringToDouble("1e400", &v));
  EXPECT_FALSE(StringToDouble("inf", &v));
  EXPECT_TRUE(StringToDouble(std::string_view("1\0"
                                              "2",
                                              3),
                             &v) &&
              v == 1);  // up to a NUL
}

// As protobuf's tokenizer and DataPiece::ToInt32 and friends: integer tokens as integers where
// they fit, doubles only if integral and in range.
TEST(JsonNumberReader, NumberTokensToIntegersAsProtobuf) {
  const Number big = ReadNumberToken("18446744073709551615");
  EXPECT_EQ(big.kind, Number::Kind::kUint64);
  const Number beyond = ReadNumberToken("18446744073709551616");
  EXPECT_EQ(beyond.kind, Number::Kind::kDouble);
  EXPECT_TRUE(std::isinf(ReadNumberToken("1e400").d));
  std::uint64_t u64 = 0;
  EXPECT_TRUE(NumberToInteger(big, &u64) && u64 == std::numeric_limits<std::uint64_t>::max());
  EXPECT_FALSE(NumberToInteger(beyond, &u64));
  std::int32_t i32 = 0;
  EXPECT_TRUE(NumberToInteger(ReadNumberToken("-0"), &i32) && i32 == 0);
  EXPECT_TRUE(NumberToInteger(ReadNumberToken("1e2"), &i32) && i32 == 100);
  EXPECT_TRUE(NumberToInteger(ReadNumberToken("-2147483648.0"), &i32));
  EXPECT_FALSE(NumberToInteger(ReadNumberToken("2147483648.0"), &i32));
  EXPECT_FALSE(NumberToInteger(ReadNumberToken("1.5"), &i32));
  EXPECT_FALSE(NumberToInteger(ReadNumberToken("-2147483649"), &i32));
  std::uint32_t u32 = 0;
  EXPECT_FALSE(NumberToInteger(ReadNumberToken("-1"), &u32));
  EXPECT_FALSE(NumberToInteger(ReadNumberToken("-1.0"), &u32));
}

}  // namespace
}  // namespace radalign::api::json
