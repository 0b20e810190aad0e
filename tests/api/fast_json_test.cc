// api::ParseJson (simdjson driven by the message descriptors) against protobuf's own JSON parser,
// the reference: on the shared vectors byte for byte, on every message of alignment.proto and of a
// schema with every kind of field (tests/api/json_test_types.proto), on a table of malformed and
// tricky inputs, and on randomly mutated documents. The two must agree (both accept with equal
// messages, or both refuse) except where api/json/json.h documents that ParseJson is stricter. And
// api::PrintJson against protobuf's printer: the same bytes, and parse(print(m)) == m.
#include <google/protobuf/descriptor.h>
#include <google/protobuf/duration.pb.h>
#include <google/protobuf/reflection.h>
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/timestamp.pb.h>
#include <google/protobuf/util/field_comparator.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <google/protobuf/wrappers.pb.h>
#include <gtest/gtest.h>
#include <simdjson.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "api/alignment_api.h"
#include "api/json/json.h"
#include "common/vectors.h"
#include "json_test_types.pb.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// The outcome of one parser on one document.
struct Outcome {
  bool ok = false;
  std::string error;
  std::unique_ptr<Message> message;
};

Outcome Fast(const Message& prototype, std::string_view json) {
  Outcome out{false, "", std::unique_ptr<Message>(prototype.New())};
  std::optional<Error> error;
  try {
    error = ParseJson(json, out.message.get());
  } catch (const std::exception& e) {
    ADD_FAILURE() << "ParseJson throws " << e.what() << " on " << json;
    throw;
  }
  if (error) {
    EXPECT_EQ(error->code, ErrorCode::kInvalidArgument) << json;
    EXPECT_EQ(error->message.find('\n'), std::string::npos) << error->message;
    out.error = error->message;
  } else {
    out.ok = true;
  }
  return out;
}

Outcome Protobuf(const Message& prototype, std::string_view json) {
  Outcome out{false, "", std::unique_ptr<Message>(prototype.New())};
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  google::protobuf::util::Status status;
  try {
    status = google::protobuf::util::JsonStringToMessage(
        google::protobuf::StringPiece(json.data(), json.size()), out.message.get(), options);
  } catch (const std::exception& e) {
    // protobuf 3.21 CHECK-fails on some inputs, e.g. an Any with a field before "@type".
    out.error = std::string("threw ") + e.what();
    return out;
  }
  out.ok = status.ok();
  if (!out.ok) out.error = std::string(status.message().data(), status.message().size());
  return out;
}

// Field by field, NaN equal to NaN, doubles exactly.
::testing::AssertionResult SameMessage(const Message& got, const Message& want) {
  google::protobuf::util::DefaultFieldComparator comparator;
  comparator.set_treat_nan_as_equal(true);
  google::protobuf::util::MessageDifferencer differencer;
  differencer.set_field_comparator(&comparator);
  std::string report;
  differencer.ReportDifferencesToString(&report);
  if (differencer.Compare(got, want)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "messages differ:\n" << report;
}

// Both accept with equal messages, or both refuse.
::testing::AssertionResult Agree(const Message& prototype, std::string_view json) {
  const Outcome fast = Fast(prototype, json);
  const Outcome reference = Protobuf(prototype, json);
  if (fast.ok != reference.ok) {
    return ::testing::AssertionFailure()
           << "on " << json.substr(0, 300)
           << "\n  ParseJson: " << (fast.ok ? "accepted" : "refused: " + fast.error)
           << "\n  protobuf:  " << (reference.ok ? "accepted" : "refused: " + reference.error);
  }
  if (!fast.ok) return ::testing::AssertionSuccess();
  auto same = SameMessage(*fast.message, *reference.message);
  if (!same) same << "on " << json.substr(0, 300);
  return same;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  EXPECT_TRUE(in) << "cannot open " << path;
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// ---------------------------------------------------------------------------------------------
// The shared vectors: the request parts of each file, as the bytes stand in the file.

// The raw JSON text of every object at `path` ("a/b" or "a/*/b" over an array) in `file`.
std::vector<std::string> RawObjects(const std::string& file, const std::vector<std::string>& path) {
  std::vector<std::string> out;
  simdjson::ondemand::parser ondemand;
  const simdjson::padded_string text(file);
  simdjson::ondemand::document doc = ondemand.iterate(text);
  // Walks the path; on-demand gives each object's raw text.
  std::function<void(simdjson::ondemand::value, std::size_t)> walk =
      [&](simdjson::ondemand::value value, std::size_t depth) {
        if (depth == path.size()) {
          simdjson::ondemand::object object;
          std::string_view raw;
          if (value.get_object().get(object) == simdjson::SUCCESS &&
              object.raw_json().get(raw) == simdjson::SUCCESS) {
            out.emplace_back(raw);
          }
          return;
        }
        if (path[depth] == "*") {
          for (auto element : value.get_array()) walk(element.value(), depth + 1);
          return;
        }
        simdjson::ondemand::value child;
        if (value.find_field_unordered(path[depth]).get(child) == simdjson::SUCCESS) {
          walk(child, depth + 1);
        }
      };
  simdjson::ondemand::value root = doc.get_value();
  walk(root, 0);
  return out;
}

// Which parts of a shared file are which message. A file without an entry fails the test, so a
// new shared file cannot slip past.
struct VectorPart {
  std::vector<std::string> path;
  const Message* prototype;
};

// The real-reference vectors use names of issue 13 that the schema does not have yet; the CLI test
// checks that they are refused by name.
bool IsRealReferenceVector(const std::string& name) {
  return name == "fit_geodetic_reference.json" || name == "fit_reference_radar.json";
}

std::vector<VectorPart> PartsOf(const std::string& name) {
  if (name.starts_with("fit_")) return {{{"request"}, &v1::FitRequest::default_instance()}};
  if (name == "transforms.json") {
    return {{{"cases", "*", "orientationRad"}, &v1::Orientation::default_instance()}};
  }
  return {};
}

TEST(FastJsonVectors, EverySharedFileParsesAsProtobufParsesIt) {
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(RADALIGN_VECTORS_DIR)) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".json" || IsRealReferenceVector(name)) continue;
    SCOPED_TRACE(name);
    ++files;
    const std::string text = ReadFile(entry.path().string());
    const auto parts = PartsOf(name);
    ASSERT_FALSE(parts.empty()) << "no request parts known for " << name << "; add it to PartsOf";
    for (const VectorPart& part : parts) {
      const auto raws = RawObjects(text, part.path);
      ASSERT_FALSE(raws.empty()) << "nothing at the part's path";
      for (const std::string& raw : raws) {
        const Outcome fast = Fast(*part.prototype, raw);
        ASSERT_TRUE(fast.ok) << fast.error;
        const Outcome reference = Protobuf(*part.prototype, raw);
        ASSERT_TRUE(reference.ok) << reference.error;
        EXPECT_TRUE(SameMessage(*fast.message, *reference.message));
        // Byte for byte as well: no sign of zero or NaN payload differs in these files.
        EXPECT_EQ(fast.message->SerializeAsString(), reference.message->SerializeAsString());
      }
    }
    // The whole file is not a request: its "name" is an unknown field to both parsers.
    for (const VectorPart& part : parts) EXPECT_TRUE(Agree(*part.prototype, text));
  }
  EXPECT_GE(files, 3);
}

TEST(FastJsonVectors, FitRequestHasTheFileSamples) {
  const std::string text = ReadFile(testing::VectorPath("fit_noisy_raw.json"));
  const auto raw = RawObjects(text, {"request"});
  ASSERT_EQ(raw.size(), 1u);
  auto request = ParseJsonAs<v1::FitRequest>(raw[0]);
  ASSERT_TRUE(request.ok()) << request.error().message;
  // Against the test helper's independent read (protobuf's Struct mapping).
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  ASSERT_EQ(request->tracks_size(), static_cast<int>(c.tracks.size()));
  for (int i = 0; i < request->tracks_size(); ++i) {
    const auto& track = request->tracks(i);
    ASSERT_EQ(track.range_m_size(), static_cast<int>(c.tracks[i].radar.size()));
    for (int k = 0; k < track.range_m_size(); ++k) {
      EXPECT_EQ(track.range_m(k), c.tracks[i].radar[k].range_m);
      EXPECT_EQ(track.ref_east_m(k), c.tracks[i].reference_m[k].z());
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Random messages of every type, printed by protobuf in each of its styles.

class RandomMessages {
 public:
  explicit RandomMessages(std::uint64_t seed) : rng_(seed) {}
  // At most one entry per map and Struct, whose order protobuf's printer takes from its hash map.
  void set_small_maps(bool small) { small_maps_ = small; }
  // No -0.0: both parsers read the "-0" that protobuf prints for it as +0.
  void set_no_negative_zero(bool no) { no_negative_zero_ = no; }

  void Fill(Message* message, int depth) {
    const Descriptor* type = message->GetDescriptor();
    const std::string& name = type->full_name();
    if (name == "google.protobuf.Timestamp") {
      auto* ts = static_cast<google::protobuf::Timestamp*>(message);
      ts->set_seconds(Int(0, 4'000'000'000));
      ts->set_nanos(static_cast<int>(Int(0, 999'999)) * 1000);
      return;
    }
    if (name == "google.protobuf.Duration") {
      auto* d = static_cast<google::protobuf::Duration*>(message);
      d->set_seconds(Int(0, 100'000));
      d->set_nanos(static_cast<int>(Int(0, 999)) * 1'000'000);
      return;
    }
    if (name == "google.protobuf.Value") {
      FillValue(static_cast<google::protobuf::Value*>(message), depth);
      return;
    }
    if (name == "google.protobuf.Struct") {
      auto* st = static_cast<google::protobuf::Struct*>(message);
      for (int i = Int(0, small_maps_ ? 1 : 2); i > 0; --i) {
        FillValue(&(*st->mutable_fields())[Key()], depth + 1);
      }
      return;
    }
    if (name == "google.protobuf.ListValue") {
      auto* list = static_cast<google::protobuf::ListValue*>(message);
      for (int i = Int(0, 2); i > 0; --i) FillValue(list->add_values(), depth + 1);
      return;
    }
    if (name == "google.protobuf.FieldMask") {
      auto paths = message->GetReflection()->GetMutableRepeatedFieldRef<std::string>(
          message, type->FindFieldByName("paths"));
      for (int i = Int(0, 2); i > 0; --i) paths.Add(Key() + "_" + Key());
      return;
    }
    if (name == "google.protobuf.Any") {
      google::protobuf::Duration d;
      Fill(&d, depth + 1);
      static_cast<google::protobuf::Any*>(message)->PackFrom(d);
      return;
    }
    const Reflection* reflection = message->GetReflection();
    for (int i = 0; i < type->field_count(); ++i) {
      const FieldDescriptor* field = type->field(i);
      if (Int(0, 2) == 0) continue;  // leave a third of the fields unset
      if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE && depth >= 2) continue;
      if (field->containing_oneof() && !field->containing_oneof()->is_synthetic() &&
          reflection->HasOneof(*message, field->containing_oneof())) {
        continue;
      }
      if (field->is_map()) {
        for (int n = Int(0, small_maps_ ? 1 : 2); n > 0; --n) {
          Message* entry = reflection->AddMessage(message, field);
          FillSingular(entry, field->message_type()->map_key(), depth + 1);
          FillSingular(entry, field->message_type()->map_value(), depth + 1);
        }
      } else if (field->is_repeated()) {
        for (int n = Int(0, 3); n > 0; --n) AddElement(message, field, depth);
      } else {
        FillSingular(message, field, depth);
      }
    }
  }

  double Double() {
    switch (Int(0, 9)) {
      case 0:
        return Int(0, 1) || no_negative_zero_ ? 0.0 : -0.0;
      case 1:
        return static_cast<double>(Int(-1000, 1000));
      case 2:
        return std::ldexp(Uniform(), static_cast<int>(Int(-1074, 1023)));  // any binade
      case 3:
        return std::numeric_limits<double>::quiet_NaN();
      case 4:
        return Int(0, 1) ? std::numeric_limits<double>::infinity()
                         : -std::numeric_limits<double>::infinity();
      case 5:
        return Int(0, 1) ? std::numeric_limits<double>::max()
                         : std::numeric_limits<double>::denorm_min();
      default:
        return (Uniform() - 0.5) * std::pow(10.0, static_cast<double>(Int(-8, 8)));
    }
  }
  std::int64_t Int(std::int64_t lo, std::int64_t hi) {
    return std::uniform_int_distribution<std::int64_t>(lo, hi)(rng_);
  }
  std::uint64_t Bits() { return rng_(); }
  std::mt19937_64& rng() { return rng_; }

 private:
  double Uniform() { return std::uniform_real_distribution<double>(0.0, 1.0)(rng_); }
  template <class T>
  T Integer() {
    switch (Int(0, 3)) {
      case 0:
        return std::numeric_limits<T>::min();
      case 1:
        return std::numeric_limits<T>::max();
      case 2:
        return static_cast<T>(Int(-100, 100));
      default:
        return static_cast<T>(Bits());
    }
  }
  std::string Key() {
    static constexpr std::string_view kLetters = "abcdefghij";
    std::string key;
    for (int n = Int(1, 4); n > 0; --n) key += kLetters[Int(0, kLetters.size() - 1)];
    return key;
  }
  std::string Text() {
    static const std::vector<std::string> kPieces = {"a",
                                                     "Z",
                                                     " ",
                                                     "\"",
                                                     "\\",
                                                     "/",
                                                     "\n",
                                                     "\t",
                                                     std::string(1, '\0'),
                                                     "\x7f",
                                                     "\xc3\xa9",
                                                     "\xe4\xb8\xad",
                                                     "\xf0\x9f\x98\x80",
                                                     "\xe2\x80\xa8",
                                                     "<",
                                                     ">",
                                                     "&",
                                                     "'",
                                                     "=",
                                                     "T1"};
    std::string text;
    for (int n = Int(0, 6); n > 0; --n) text += kPieces[Int(0, kPieces.size() - 1)];
    return text;
  }
  void FillValue(google::protobuf::Value* value, int depth) {
    switch (Int(0, depth >= 3 ? 3 : 5)) {
      case 0:
        value->set_null_value(google::protobuf::NULL_VALUE);
        break;
      case 1: {
        const double d = Double();
        value->set_number_value(std::isfinite(d) ? d : 1.5);  // Value holds finite numbers only
        break;
      }
      case 2:
        value->set_string_value(Text());
        break;
      case 3:
        value->set_bool_value(Int(0, 1) == 1);
        break;
      case 4:
        Fill(value->mutable_struct_value(), depth + 1);
        break;
      default:
        Fill(value->mutable_list_value(), depth + 1);
        break;
    }
  }
  int EnumNumber(const FieldDescriptor* field) {
    const auto* type = field->enum_type();
    if (type->full_name() == "google.protobuf.NullValue") return 0;  // JSON has only null
    if (Int(0, 5) == 0) return static_cast<int>(Int(-5, 50));  // open enums keep unknown numbers
    return type->value(static_cast<int>(Int(0, type->value_count() - 1)))->number();
  }
  void FillSingular(Message* m, const FieldDescriptor* f, int depth) {
    const Reflection* r = m->GetReflection();
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_INT32:
        return r->SetInt32(m, f, Integer<std::int32_t>());
      case FieldDescriptor::CPPTYPE_INT64:
        return r->SetInt64(m, f, Integer<std::int64_t>());
      case FieldDescriptor::CPPTYPE_UINT32:
        return r->SetUInt32(m, f, Integer<std::uint32_t>());
      case FieldDescriptor::CPPTYPE_UINT64:
        return r->SetUInt64(m, f, Integer<std::uint64_t>());
      case FieldDescriptor::CPPTYPE_DOUBLE:
        return r->SetDouble(m, f, Double());
      case FieldDescriptor::CPPTYPE_FLOAT:
        return r->SetFloat(m, f, static_cast<float>(Int(0, 1) ? Double() : Uniform()));
      case FieldDescriptor::CPPTYPE_BOOL:
        return r->SetBool(m, f, Int(0, 1) == 1);
      case FieldDescriptor::CPPTYPE_ENUM:
        return r->SetEnumValue(m, f, EnumNumber(f));
      case FieldDescriptor::CPPTYPE_STRING:
        return r->SetString(m, f, f->type() == FieldDescriptor::TYPE_BYTES ? RawBytes() : Text());
      case FieldDescriptor::CPPTYPE_MESSAGE:
        return Fill(r->MutableMessage(m, f), depth + 1);
    }
  }
  void AddElement(Message* m, const FieldDescriptor* f, int depth) {
    const Reflection* r = m->GetReflection();
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_INT32:
        return r->AddInt32(m, f, Integer<std::int32_t>());
      case FieldDescriptor::CPPTYPE_INT64:
        return r->AddInt64(m, f, Integer<std::int64_t>());
      case FieldDescriptor::CPPTYPE_UINT32:
        return r->AddUInt32(m, f, Integer<std::uint32_t>());
      case FieldDescriptor::CPPTYPE_UINT64:
        return r->AddUInt64(m, f, Integer<std::uint64_t>());
      case FieldDescriptor::CPPTYPE_DOUBLE:
        return r->AddDouble(m, f, Double());
      case FieldDescriptor::CPPTYPE_FLOAT:
        return r->AddFloat(m, f, static_cast<float>(Uniform()));
      case FieldDescriptor::CPPTYPE_BOOL:
        return r->AddBool(m, f, Int(0, 1) == 1);
      case FieldDescriptor::CPPTYPE_ENUM:
        return r->AddEnumValue(m, f, EnumNumber(f));
      case FieldDescriptor::CPPTYPE_STRING:
        return r->AddString(m, f, f->type() == FieldDescriptor::TYPE_BYTES ? RawBytes() : Text());
      case FieldDescriptor::CPPTYPE_MESSAGE:
        if (f->message_type()->full_name() == "google.protobuf.Value") {
          return FillValue(static_cast<google::protobuf::Value*>(r->AddMessage(m, f)), depth + 1);
        }
        return Fill(r->AddMessage(m, f), depth + 1);
    }
  }
  std::string RawBytes() {
    std::string bytes;
    for (int n = Int(0, 7); n > 0; --n) bytes += static_cast<char>(Int(0, 255));
    return bytes;
  }

  std::mt19937_64 rng_;
  bool small_maps_ = false;
  bool no_negative_zero_ = false;
};

// protobuf's printer in each of its styles.
std::vector<std::string> Printed(const Message& message) {
  std::vector<std::string> out;
  for (int style = 0; style < 4; ++style) {
    google::protobuf::util::JsonPrintOptions options;
    options.add_whitespace = (style & 1) != 0;
    options.preserve_proto_field_names = (style & 2) != 0;  // the snake_case names
    options.always_print_primitive_fields = style == 3;
    std::string json;
    EXPECT_TRUE(google::protobuf::util::MessageToJsonString(message, &json, options).ok());
    out.push_back(std::move(json));
  }
  return out;
}

// Every message type of alignment.proto and of the test schema.
std::vector<const Message*> EveryMessageType() {
  std::vector<const Message*> out;
  for (const auto* file :
       {v1::FitRequest::descriptor()->file(), test::AllTypes::descriptor()->file()}) {
    for (int i = 0; i < file->message_type_count(); ++i) {
      out.push_back(google::protobuf::MessageFactory::generated_factory()->GetPrototype(
          file->message_type(i)));
    }
  }
  return out;
}

TEST(FastJsonMessages, EveryMessageTypeRoundTripsAsInProtobuf) {
  RandomMessages random(20240611);
  random.set_no_negative_zero(true);  // protobuf prints -0.0 as "-0", which reads back as +0
  int compared = 0;
  for (const Message* prototype : EveryMessageType()) {
    SCOPED_TRACE(prototype->GetTypeName());
    for (int trial = 0; trial < 40; ++trial) {
      std::unique_ptr<Message> message(prototype->New());
      random.Fill(message.get(), 0);
      // A binary round trip keeps the last of any map keys drawn twice, as JSON will.
      ASSERT_TRUE(message->ParseFromString(message->SerializeAsString()));
      for (const std::string& json : Printed(*message)) {
        const Outcome fast = Fast(*prototype, json);
        ASSERT_TRUE(fast.ok) << fast.error << "\n" << json;
        EXPECT_TRUE(SameMessage(*fast.message, *message)) << json;
        EXPECT_TRUE(Agree(*prototype, json));
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 1000);
}

TEST(FastJsonMessages, ApiResponsesParseAsInProtobuf) {
  // Real responses: a fit with residuals and a simulation with its tracks.
  const std::string text = ReadFile(testing::VectorPath("fit_noiseless.json"));
  auto request = ParseJsonAs<v1::FitRequest>(RawObjects(text, {"request"}).at(0));
  ASSERT_TRUE(request.ok()) << request.error().message;
  request.value().set_include_residuals(true);
  const auto fit = Fit(*request);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  v1::SimulateRequest scenario = PaperScenario(2);
  scenario.set_duration_s(20);
  scenario.clear_report_times_s();
  scenario.add_report_times_s(10);
  scenario.add_report_times_s(20);
  const auto simulated = Simulate(scenario);
  ASSERT_TRUE(simulated.ok()) << simulated.error().message;
  for (const Message* message :
       {static_cast<const Message*>(&*fit), static_cast<const Message*>(&*simulated),
        static_cast<const Message*>(&scenario)}) {
    for (const std::string& json : Printed(*message)) {
      const Outcome fast = Fast(*message, json);
      ASSERT_TRUE(fast.ok) << fast.error;
      EXPECT_TRUE(SameMessage(*fast.message, *message));
      EXPECT_TRUE(Agree(*message, json));
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Malformed and tricky inputs: both accept with equal messages, or both refuse.

const Message& kFit = v1::FitRequest::default_instance();
const Message& kSimulate = v1::SimulateRequest::default_instance();
const Message& kAll = test::AllTypes::default_instance();

struct Case {
  const Message* prototype;
  std::string json;
};

std::string Nested(int objects) {  // `objects` nested AllTypes objects, the root included
  std::string json;
  for (int i = 1; i < objects; ++i) json += R"({"child": )";
  json += "{}";
  for (int i = 1; i < objects; ++i) json += "}";
  return json;
}

std::string NestedStruct(int objects) {  // the root, "st" and then Struct objects
  std::string json = R"({"st": )";
  for (int i = 2; i < objects; ++i) json += R"({"a": )";
  json += "{}";
  for (int i = 2; i < objects; ++i) json += "}";
  return json + "}";
}

std::vector<Case> AgreementCases() {
  std::vector<Case> cases = {
      // Both name forms, alone, mixed and given twice (the later wins; messages merge; repeated
      // fields append).
      {&kFit, R"({"includeResiduals": true, "options": {"maxEvaluations": 7}})"},
      {&kFit, R"({"include_residuals": true, "options": {"max_evaluations": 7}})"},
      {&kFit, R"({"nominal": {"betaARad": 1, "beta_a_rad": 2}})"},
      {&kFit, R"({"nominal": {"tauRad": 1}, "nominal": {"epsilonRad": 2}})"},
      {&kFit, R"({"tracks": [{"rangeM": [1]}], "tracks": [{"rangeM": [2]}]})"},
      {&kFit, R"({"includeResiduals": true, "include_residuals": false})"},
      {&kAll, R"({"rI32": [1], "r_i32": [2]})"},
      {&kAll, R"({"customName": "x"})"},
      {&kAll, R"({"custom": "x"})"},
      {&kAll, R"({"customname": "x"})"},
      {&kAll, R"({"I32": 1})"},
      {&kAll, R"({"\u0069\u0033\u0032": 5})"},  // an escaped key
      // Unknown fields, at depth.
      {&kFit, R"({"tracs": []})"},
      {&kFit, R"({"tracks": [{}, {"foo": 1}]})"},
      {&kFit, R"({"nominal": {"foo": {"bar": 1}}})"},
      {&kFit, R"({"Nominal": {}})"},
      {&kSimulate, R"({"fit": {"solver": "NELDER_MEAD", "bogus": null}})"},
      {&kAll, R"({"child": {"child": {"nope": 1}}})"},
      {&kAll, R"({"m_b_child": {"true": {"foo": 1}}})"},
      // null is the default.
      {&kFit, R"({"nominal": null, "tracks": null, "includeResiduals": null})"},
      {&kFit, R"({"tracks": [{"targetId": null, "rangeM": null}]})"},
      {&kFit, R"({"options": {"solver": null}})"},
      {&kAll, R"({"i32": 1, "i32": null})"},
      {&kAll, R"({"child": {"i32": 1}, "child": null})"},
      {&kAll, R"({"str": "x", "str": null})"},
      {&kAll, R"({"byt": null, "flt": null, "u64": null, "color": null})"},
      // Empty arrays and objects.
      {&kFit, R"({"tracks": []})"},
      {&kFit, R"({"tracks": [{}]})"},
      {&kFit, R"({"tracks": [{"rangeM": []}]})"},
      {&kAll, R"({"child": {}, "r_child": [{}], "m_str_i32": {}})"},
      // Doubles: numbers, the three special strings and numeric strings.
      {&kFit,
       R"({"nominal": {"epsilonRad": "NaN", "tauRad": "Infinity", "betaARad": "-Infinity"}})"},
      {&kFit, R"({"tracks": [{"rangeM": ["NaN", "Infinity", "-Infinity", "1.5", "-2e3", 7]}]})"},
      {&kFit, R"({"nominal": {"epsilonRad": "nan"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "inf"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "infinity"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "-NaN"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": " 1"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1 "}})"},
      {&kFit, R"({"nominal": {"epsilonRad": ""}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "x"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1e400"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1e-400"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "+1"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": ".5"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "0x10"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "\t1"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1\n"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1\u00002"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": true}})"},
      {&kFit, R"({"nominal": {"epsilonRad": [1]}})"},
      {&kFit, R"({"nominal": {"epsilonRad": {}}})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, "x"]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, true]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, {}]}]})"},
      // Huge and tiny exponents, long mantissas, integers beyond 64 bits.
      {&kFit, R"({"nominal": {"epsilonRad": 1e308}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1e309}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -1e400}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1e-400}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 2.4703282292062328e-324}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 4.9e-324}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1E+2}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1e0000000000000000000000001}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 0.1000000000000000055511151231257827}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 18446744073709551616}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 123456789012345678901234567890}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -123456789012345678901234567890}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 9007199254740993}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -0.0}})"},
      {&kFit, R"({"tracks": [{"rangeM": [1e400]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [123456789012345678901234567890, -1e-400]}]})"},
      // Numbers that are not JSON.
      {&kFit, R"({"nominal": {"epsilonRad": 01}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -01}})"},
      {&kFit, R"({"nominal": {"epsilonRad": +1}})"},
      {&kFit, R"({"nominal": {"epsilonRad": .5}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1.5e}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1x}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 0x10}})"},
      {&kFit, R"({"nominal": {"epsilonRad": NaN}})"},
      {&kFit, R"({"nominal": {"epsilonRad": Infinity}})"},
      // 32-bit integers.
      {&kFit, R"({"options": {"maxEvaluations": 4294967295}})"},
      {&kFit, R"({"options": {"maxEvaluations": 4294967296}})"},
      {&kFit, R"({"options": {"maxEvaluations": -1}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1.0}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1e2}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1.5}})"},
      {&kFit, R"({"options": {"maxEvaluations": -0}})"},
      {&kFit, R"({"options": {"maxEvaluations": -0.0}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1e400}})"},
      {&kFit, R"({"options": {"maxEvaluations": "7"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "+7"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "007"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "-0"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "1e2"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "1.0"}})"},
      {&kFit, R"({"options": {"maxEvaluations": " 1"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "0x10"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "4294967296"}})"},
      {&kFit, R"({"options": {"maxEvaluations": true}})"},
      {&kFit, R"({"options": {"maxEvaluations": [1]}})"},
      {&kSimulate, R"({"randomTargets": 3, "monteCarloRuns": "5"})"},
      {&kAll, R"({"i32": 2147483647, "s32": -2147483648, "sf32": "-2147483648"})"},
      {&kAll, R"({"i32": 2147483648})"},
      {&kAll, R"({"i32": -2147483649})"},
      {&kAll, R"({"i32": 2147483647.0})"},
      {&kAll, R"({"i32": 2147483648.0})"},
      {&kAll, R"({"i32": -2147483648.0})"},
      {&kAll, R"({"i32": 1e10})"},
      {&kAll, R"({"i32": "2147483648"})"},
      {&kAll, R"({"i32": "-2147483649"})"},
      {&kAll, R"({"i32": "\t1"})"},
      {&kAll, R"({"i32": "1\n"})"},
      {&kAll, R"({"i32": "+-1"})"},
      {&kAll, R"({"i32": "-"})"},
      {&kAll, R"({"i32": ""})"},
      {&kAll, R"({"u32": "4294967295", "f32": 4294967295})"},
      {&kAll, R"({"r_i32": [1, 2.0, "3", -4e0]})"},
      // 64-bit integers: numbers and decimal strings.
      {&kAll, R"({"i64": "9223372036854775807", "u64": "18446744073709551615"})"},
      {&kAll, R"({"i64": 9223372036854775807, "u64": 18446744073709551615})"},
      {&kAll, R"({"i64": "9223372036854775808"})"},
      {&kAll, R"({"i64": 9223372036854775808})"},
      {&kAll, R"({"i64": -9223372036854775808, "s64": "-9223372036854775808"})"},
      {&kAll, R"({"i64": -9223372036854775809})"},
      {&kAll, R"({"i64": "-9223372036854775809"})"},
      {&kAll, R"({"i64": 9223372036854775807.0})"},
      {&kAll, R"({"i64": 9.2233720368547748e18})"},
      {&kAll, R"({"i64": 1e18, "sf64": -1e18})"},
      {&kAll, R"({"i64": "1e18"})"},
      {&kAll, R"({"i64": " 5"})"},
      {&kAll, R"({"u64": 18446744073709551616})"},
      {&kAll, R"({"u64": 1.8446744073709552e19})"},
      {&kAll, R"({"u64": 9.2233720368547758e18})"},
      {&kAll, R"({"u64": "-1"})"},
      {&kAll, R"({"u64": -1})"},
      {&kAll, R"({"u64": -1.0})"},
      {&kAll, R"({"f64": "18446744073709551615", "r_u64": ["1", 2, 3.0]})"},
      {&kAll, R"({"r_i64": ["-9223372036854775808", 9007199254740993]})"},
      // Floats.
      {&kAll, R"({"flt": 3.4028234663852886e38})"},
      {&kAll, R"({"flt": 3.4028235677973366e38})"},
      {&kAll, R"({"flt": -3.5e38})"},
      {&kAll, R"({"flt": "3.5e38"})"},
      {&kAll, R"({"flt": "3.4028234663852886e38"})"},
      {&kAll, R"({"flt": "NaN", "r_flt": ["Infinity", "-Infinity", 0.1, "0.1"]})"},
      {&kAll, R"({"flt": 16777217})"},
      {&kAll, R"({"flt": 3.40282352677973366e38})"},  // rounds to FLT_MAX
      {&kAll, R"({"flt": -3.4028235677973362e38})"},
      {&kAll, R"({"flt": 3.4028235677973366e38})"},  // halfway: rounds to infinity
      {&kAll, R"({"flt": "3.4028234663852887e38"})"},
      {&kAll, R"({"flt": "3.40282350e38"})"},
      {&kAll, R"({"flt": 1e-46, "r_flt": ["1e-46", -1e-50]})"},
      {&kAll, R"({"flt": 1e-50})"},
      {&kAll, R"({"flt": 18446744073709551615})"},
      // Bools.
      {&kFit, R"({"includeResiduals": true})"},
      {&kFit, R"({"includeResiduals": false})"},
      {&kFit, R"({"includeResiduals": 1})"},
      {&kFit, R"({"includeResiduals": 0})"},
      {&kFit, R"({"includeResiduals": "2"})"},
      {&kFit, R"({"includeResiduals": tru})"},
      {&kFit, R"({"includeResiduals": True})"},
      {&kAll, R"({"r_b": [true, false, true]})"},
      // Enums by name or number.
      {&kFit, R"({"options": {"solver": "CLOSED_FORM"}})"},
      {&kFit, R"({"options": {"solver": 1}})"},
      {&kFit, R"({"options": {"solver": 1.0}})"},
      {&kFit, R"({"options": {"solver": "1"}})"},
      {&kFit, R"({"options": {"solver": 7}})"},
      {&kFit, R"({"options": {"solver": -7}})"},
      {&kFit, R"({"options": {"solver": "7"}})"},
      {&kFit, R"({"options": {"solver": 1.5}})"},
      {&kFit, R"({"options": {"solver": 2147483648}})"},
      {&kFit, R"({"options": {"solver": "closed_form"}})"},
      {&kFit, R"({"options": {"solver": "closedForm"}})"},
      {&kFit, R"({"options": {"solver": "CLOSED_FORM "}})"},
      {&kFit, R"({"options": {"solver": "BOGUS"}})"},
      {&kFit, R"({"options": {"solver": true}})"},
      {&kFit, R"({"options": {"solver": ["CLOSED_FORM"]}})"},
      {&kSimulate, R"({"smoother": "RTS_SMOOTHER", "fit": {"input": "RAW"}})"},
      {&kAll, R"({"r_color": ["RED", 2, "1", 9]})"},
      {&kAll, R"({"r_color": ["RED", "bogus"]})"},
      {&kAll, R"({"null_enum": null, "r_null_enum": [null, 0, "NULL_VALUE"]})"},
      // Strings: escapes, UTF-8, surrogates.
      {&kFit, R"({"tracks": [{"targetId": "T1 \"quoted\" \\ \/ \b\f\n\r\t"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\u00e9\u4e2d\ud83d\ude00 é中😀"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "a\u0000b"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\ud83d"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\ude00"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\ud83d\u0041"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\u12"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\uZZZZ"}]})"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xff\"}]}"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xc3\"}]}"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xed\xa0\x80\"}]}"},  // a surrogate in UTF-8
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xc0\xaf\"}]}"},      // overlong
      {&kFit, R"({"tracks": [{"targetId": 1}]})"},
      {&kFit, R"({"tracks": [{"targetId": ["x"]}]})"},
      {&kAll, R"({"r_str": ["a", "", "b"]})"},
      // Bytes: base64, standard or URL-safe, padding optional.
      {&kAll, R"({"byt": "AQID"})"},
      {&kAll, R"({"byt": "AQI="})"},
      {&kAll, R"({"byt": "AQI"})"},
      {&kAll, R"({"byt": "-_8="})"},
      {&kAll, R"({"byt": "+/8="})"},
      {&kAll, R"({"byt": "A"})"},
      {&kAll, R"({"byt": "!!"})"},
      {&kAll, R"({"byt": "AQ ID"})"},
      {&kAll, R"({"byt": 5})"},
      {&kAll, R"({"r_byt": ["AQID", ""]})"},
      // Messages and repeated fields given the wrong JSON type.
      {&kFit, R"({"nominal": 1})"},
      {&kFit, R"({"nominal": "x"})"},
      {&kFit, R"({"nominal": []})"},
      {&kFit, R"({"nominal": true})"},
      {&kFit, R"({"tracks": [1]})"},
      {&kFit, R"({"tracks": ["x"]})"},
      {&kFit, R"({"tracks": "x"})"},
      {&kFit, R"({"tracks": true})"},
      {&kFit, R"({"tracks": [{"rangeM": "x"}]})"},
      {&kFit, R"({"tracks": [{"rangeM": {"a": 1}}]})"},
      {&kAll, R"({"str": ["x"]})"},
      {&kAll, R"({"r_i32": {"x": 1}})"},
      // Maps.
      {&kAll, R"({"m_str_i32": {"a": 1, "b": "2"}})"},
      {&kAll, R"({"m_str_i32": {"a": 1, "a": 2}})"},
      {&kAll, R"({"m_str_i32": {"a": 1}, "m_str_i32": {"a": 2}})"},
      {&kAll, R"({"m_str_i32": {"a": 1}, "mStrI32": {"b": 2}})"},
      {&kAll, R"({"m_str_i32": {"a": null}})"},
      {&kAll, R"({"m_str_i32": null})"},
      {&kAll, R"({"m_str_i32": []})"},
      {&kAll, R"({"m_str_i32": {"a": [1]}})"},
      {&kAll, R"({"m_str_i32": {"a": 1.5}})"},
      {&kAll, R"({"m_i32_str": {"1": "x", "-2": "y", "+3": "z", "004": "w"}})"},
      {&kAll, R"({"m_i32_str": {"1": "x", "+1": "y", "01": "z"}})"},
      {&kAll, R"({"m_i32_str": {"1": "x"}, "m_i32_str": {"2": "y", "+1": "z"}})"},
      {&kAll, R"({"m_i32_str": {"1.0": "x"}})"},
      {&kAll, R"({"m_i32_str": {" 1": "x"}})"},
      {&kAll, R"({"m_i32_str": {"x": "x"}})"},
      {&kAll, R"({"m_i32_str": {"2147483648": "x"}})"},
      {&kAll, R"({"m_b_child": {"true": {"i32": 1}, "false": {}}})"},
      {&kAll, R"({"m_b_child": {"true": null}})"},
      {&kAll, R"({"m_b_child": {"true": 1}})"},
      {&kAll, R"({"m_u64_color": {"18446744073709551615": "RED", "2": 7}})"},
      {&kAll, R"({"m_u64_color": {"-1": "RED"}})"},
      {&kAll, R"({"m_u64_color": {"1": "bogus"}})"},
      {&kAll, R"({"m_i64_dbl": {"-9223372036854775808": "NaN", "5": 1e300}})"},
      {&kAll, R"({"m_str_val": {"a": null, "b": [1, "x", {"c": true}]}})"},
      // Oneofs, including a proto3 optional field's synthetic one.
      {&kAll, R"({"o_str": "a"})"},
      {&kAll, R"({"o_str": "a", "o_i32": 1})"},
      {&kAll, R"({"o_str": "a", "o_str": "b"})"},
      {&kAll, R"({"oStr": "a", "o_str": "b"})"},
      {&kAll, R"({"o_child": {"i32": 1}, "o_child": {"i64": 2}})"},
      {&kAll, R"({"o_str": null, "o_i32": 1})"},
      {&kAll, R"({"o_str": "a", "o_i32": null})"},
      {&kAll, R"({"o_child": null})"},
      {&kAll, R"({"child": {"o_str": "a"}, "child": {"o_i32": 1}})"},
      {&kAll, R"({"opt_i32": 0})"},
      {&kAll, R"({"opt_i32": null})"},
      {&kAll, R"({"opt_i32": 1, "optI32": 2})"},
      // Well-known types.
      {&kAll, R"({"ts": "2020-01-01T00:00:00Z", "dur": "1.5s", "fm": "a.b,cD"})"},
      {&kAll, R"({"ts": "2020-01-01T00:00:00.5+01:00"})"},
      {&kAll, R"({"ts": "bogus"})"},
      {&kAll, R"({"ts": null, "dur": null, "st": null, "lv": null, "w_dbl": null})"},
      {&kAll, R"({"ts": {}})"},
      {&kAll, R"({"ts": {"seconds": 5}})"},
      {&kAll, R"({"ts": "2020-01-01T00:00:00Z", "ts": "2021-01-01T00:00:00Z"})"},
      {&kAll, R"({"dur": "1.5"})"},
      {&kAll, R"({"w_str": "RED", "w_str": ""})"},  // protobuf writes explicit defaults
      {&kAll, R"({"w_dbl": 1, "w_dbl": 0, "w_i64": "5", "w_i64": null})"},
      {&kAll, R"({"ts": "2020-01-01T00:00:00.5Z", "ts": "2021-01-01T00:00:00Z"})"},
      {&kAll, R"({"dur": "1.5s", "dur": "2s", "fm": "a", "fm": "b"})"},
      {&kAll, R"({"ts": "2020-01-01T00:00:00Z", "ts": {}})"},
      {&kAll, R"({"val": {"a": 1}, "val": {"b": 2}})"},
      {&kAll, R"({"st": {"a": 1, "b": {"c": null}}})"},
      {&kAll, R"({"st": {"a": 1}, "st": {"b": 2}})"},
      {&kAll, R"({"st": {"a": 1, "a": 2}})"},
      {&kAll, R"({"st": []})"},
      {&kAll, R"({"val": null})"},
      {&kAll, R"({"val": 1})"},
      {&kAll, R"({"val": "x"})"},
      {&kAll, R"({"val": [1, {}, null]})"},
      {&kAll, R"({"val": 1, "val": "x"})"},
      {&kAll, R"({"lv": [1, null]})"},
      {&kAll, R"({"lv": [1], "lv": [2]})"},
      {&kAll, R"({"lv": {}})"},
      {&kAll, R"({"lv": {"values": [1, "x"]}})"},
      {&kAll, R"({"lv": {"a": 1}})"},
      {&kAll, R"({"lv": [[1], 2]})"},
      {&kAll, R"({"val": {}})"},
      {&kAll, R"({"r_val": [[1], {}]})"},
      {&kAll, R"({"st": 1})"},
      {&kAll, R"({"ts": 5})"},
      {&kAll, R"({"fm": ["a"]})"},
      {&kAll, R"({"w_dbl": 1.5, "w_i64": "5", "w_str": "x"})"},
      {&kAll, R"({"w_dbl": "NaN"})"},
      {&kAll, R"({"w_dbl": {"value": 1}})"},
      {&kAll, R"({"w_dbl": true})"},
      {&kAll,
       R"({"any": {"@type": "type.googleapis.com/google.protobuf.Duration", "value": "1s"}})"},
      {&kAll, R"({"any": {"@type": "type.googleapis.com/radalign.test.AllTypes", "i32": 1}})"},
      {&kAll, R"({"any": {"@type": "type.googleapis.com/radalign.test.AllTypes", "nope": 1}})"},
      {&kAll, R"({"any": {}})"},
      {&kAll, R"({"r_ts": ["2020-01-01T00:00:00Z"]})"},
      {&kAll, R"({"r_val": [null, 1, "x"]})"},
      // Broken and truncated JSON; trailing garbage.
      {&kFit, ""},
      {&kFit, "   "},
      {&kFit, "{"},
      {&kFit, "}"},
      {&kFit, "{}"},
      {&kFit, " \n\t{}\r\n "},
      {&kFit, "{} x"},
      {&kFit, "{}{}"},
      {&kFit, "{} {"},
      {&kFit, "{}}"},
      {&kFit, "{},"},
      {&kFit, "null"},
      {&kFit, "[]"},
      {&kFit, "[{}]"},
      {&kFit, R"("x")"},
      {&kFit, "1"},
      {&kFit, "true"},
      {&kFit, R"({"tracks": [{"rangeM": [1)"},
      {&kFit, R"({"tracks": [{"rangeM": [1, 2]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, 2]}])"},
      {&kFit, R"({"tracks": [{"targetId": "abc)"},
      {&kFit, R"({"tracks": [{"targetId": "abc\)"},
      {&kFit, R"({"tracks": [{"rangeM": [1,, 2]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1 2]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [,1]}]})"},
      {&kFit, R"({"nominal" {}})"},
      {&kFit, R"({"nominal": {},, "tracks": []})"},
      {&kFit, R"({"nominal": {} "tracks": []})"},
      {&kFit, R"({, "nominal": {}})"},
      {&kFit, R"({"nominal": })"},
      {&kFit, R"({"nominal"})"},
      {&kFit, R"({"nominal": {]})"},
      {&kFit, R"({"nominal": [}})"},
      {&kFit, R"({"includeResiduals": nul})"},
      {&kFit, R"({"includeResiduals": truex})"},
      {&kFit, R"({"includeResiduals": true false})"},
      {&kFit, "\xef\xbb\xbf{}"},  // a byte order mark
      {&kFit, "{}\xef\xbb\xbf"},
      {&kFit, "{\"nominal\": {}}\x00"},
      {&kFit, "\xff"},
      // Nesting depth: protobuf allows 100 objects, the root included.
      {&kAll, Nested(99)},
      {&kAll, Nested(100)},
      {&kAll, Nested(101)},
      {&kAll, Nested(300)},
      {&kAll, NestedStruct(100)},
      {&kAll, NestedStruct(101)},
      {&kAll, R"({"m_b_child": )" + Nested(99).replace(0, 1, R"({"true": {)") + "}}"},
  };
  return cases;
}

TEST(FastJsonTable, MalformedAndTrickyInputsAgreeWithProtobuf) {
  for (const Case& c : AgreementCases()) {
    EXPECT_TRUE(Agree(*c.prototype, c.json));
  }
}

// Where ParseJson is stricter than protobuf 3.21 (api/json/json.h): protobuf accepts these and
// ParseJson refuses them, naming the field.
struct Stricter {
  const Message* prototype;
  std::string json;
  std::string error_prefix;  // what ParseJson's message starts with
};

std::vector<Stricter> StricterCases() {
  return {
      // Not JSON (RFC 8259) at all.
      {&kFit, R"({"tracks": [{"rangeM": [1,]}]})", "tracks[0].range_m[1]: invalid JSON at byte "},
      {&kFit, R"({"nominal": {},})", "invalid JSON at byte "},
      {&kFit, R"({tracks: []})", "invalid JSON at byte "},
      {&kFit, R"({'tracks': []})", "invalid JSON at byte "},
      {&kFit, R"({"tracks": [{"targetId": 'x'}]})", "tracks[0].target_id: invalid JSON"},
      {&kFit, R"({"tracks": [{"targetId": "a\qb"}]})", "tracks[0].target_id: invalid JSON"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"a\x01\"}]}", "invalid JSON: "},
      {&kFit, R"({"nominal": {"epsilonRad": 5.}})", "nominal.epsilon_rad: invalid number"},
      {&kFit, R"({"nominal": {"epsilonRad": -.5}})", "nominal.epsilon_rad: invalid"},
      {&kFit, R"({"nominal": {"epsilonRad": 00.5}})", "nominal.epsilon_rad: invalid number"},
      {&kFit, R"({"nominal": {"epsilonRad": 0x1.8}})", "nominal.epsilon_rad: invalid number"},
      // Outside the proto3 JSON mapping: bools are true or false.
      {&kFit, R"({"includeResiduals": "true"})",
       "include_residuals: expected true or false, got the string \"true\""},
      {&kFit, R"({"includeResiduals": "yes"})", "include_residuals: expected true or false"},
      {&kAll, R"({"m_b_child": {"yes": {}}})", "m_b_child[\"yes\"]: invalid map key"},
      // A repeated field is an array of non-null values; protobuf drops a null element, wraps a
      // scalar or object into one element and flattens nested arrays.
      {&kFit, R"({"tracks": [{"rangeM": [1, null, 2]}]})", "tracks[0].range_m[1]: null is not"},
      {&kFit, R"({"tracks": [null]})", "tracks[0]: null is not allowed"},
      {&kAll, R"({"r_ts": ["2020-01-01T00:00:00Z", null]})", "r_ts[1]: null is not allowed"},
      {&kFit, R"({"tracks": [{"rangeM": 1}]})", "tracks[0].range_m: expected an array"},
      {&kFit, R"({"tracks": {}})", "tracks: expected an array, got an object"},
      {&kAll, R"({"r_str": "x"})", "r_str: expected an array"},
      {&kFit, R"({"tracks": [{"rangeM": [[1]]}]})",
       "tracks[0].range_m[0]: expected a number, got an array"},
      {&kFit, R"({"tracks": [[]]})", "tracks[0]: expected an object, got an array"},
      // An empty key, which protobuf ignores with a null value inside an array's element (and
      // refuses elsewhere).
      {&kFit, R"({"tracks": [{"": null}]})", R"(tracks[0][""]: unknown field)"},
      {&kAll, R"({"r_ts": [["2020-01-01T00:00:00Z"]]})",
       "r_ts[0]: expected a google.protobuf.Timestamp, got an array"},
  };
}

TEST(FastJsonTable, StricterThanProtobufWhereDocumented) {
  for (const Stricter& c : StricterCases()) {
    SCOPED_TRACE(c.json);
    const Outcome reference = Protobuf(*c.prototype, c.json);
    EXPECT_TRUE(reference.ok) << "protobuf refuses it too now: " << reference.error;
    const Outcome fast = Fast(*c.prototype, c.json);
    ASSERT_FALSE(fast.ok);
    EXPECT_EQ(fast.error.rfind(c.error_prefix, 0), 0u) << fast.error;
  }
}

// The messages name the field path in proto field names and the reason.
TEST(FastJsonErrors, NameTheFieldAndTheReason) {
  const std::pair<std::string, std::string> cases[] = {
      {R"({"tracks": [{"timeS": [0]}, {"foo": 1}]})", "tracks[1].foo: unknown field"},
      {R"({"tracs": []})", "tracs: unknown field"},
      {R"({"nominal": {"tau\nRad": 1}})", R"(nominal["tau\u000aRad"]: unknown field)"},
      {R"({"tracks": [{"sinPhiB": [0.1, "x"]}]})", R"(tracks[0].sin_phi_b[1]: invalid number "x")"},
      {R"({"tracks": [{"sinPhiB": [0.1, true]}]})",
       R"(tracks[0].sin_phi_b[1]: expected a number, got true)"},
      {R"({"tracks": [{"sinPhiB": [0.1, "1e9999"]}]})",
       R"(tracks[0].sin_phi_b[1]: invalid number "1e9999")"},
      {R"({"tracks": [{"sinPhiB": [0.1, 1e9999]}]})",
       R"(tracks[0].sin_phi_b[1]: the number "1e9999" exceeds a double's range)"},
      {R"({"options": {"maxEvaluations": 4294967296}})",
       "options.max_evaluations: 4294967296 is out of range for uint32"},
      {R"({"options": {"maxEvaluations": 2.5}})",
       "options.max_evaluations: expected an integer, got 2.5"},
      {R"({"options": {"solver": "BOGUS"}})",
       R"(options.solver: unknown value "BOGUS" of enum radalign.v1.Solver)"},
      {R"({"nominal": []})", "nominal: expected an object, got an array"},
      {R"({"tracks": [{"targetId": 7}]})",
       "tracks[0].target_id: expected a string, got the number 7"},
      {"[1]", "the top level must be a JSON object (radalign.v1.FitRequest)"},
      {"", "invalid JSON: empty input"},
      {"{} {}", "invalid JSON at byte 3: trailing content after the top-level object"},
  };
  for (const auto& [json, want] : cases) {
    const auto parsed = ParseJsonAs<v1::FitRequest>(json);
    ASSERT_FALSE(parsed.ok()) << json;
    EXPECT_EQ(parsed.error().code, ErrorCode::kInvalidArgument);
    EXPECT_EQ(parsed.error().message, want) << json;
  }
  const auto truncated = ParseJsonAs<v1::FitRequest>(R"({"tracks": [{"rangeM": [1, 2)");
  ASSERT_FALSE(truncated.ok());
  EXPECT_NE(truncated.error().message.find("truncated JSON"), std::string::npos)
      << truncated.error().message;
  const auto deep = ParseJsonAs<test::AllTypes>(Nested(101));
  ASSERT_FALSE(deep.ok());
  EXPECT_NE(deep.error().message.find("more than 100 nested objects"), std::string::npos)
      << deep.error().message;
  const auto twice = ParseJsonAs<test::AllTypes>(R"({"m_str_i32": {"a": 1, "a": 2}})");
  ASSERT_FALSE(twice.ok());
  EXPECT_EQ(twice.error().message, R"(m_str_i32["a"]: map key given twice)");
}

// A failed parse leaves the message empty; a successful one replaces what was there.
TEST(FastJsonErrors, ParseJsonReplacesTheMessage) {
  v1::FitRequest request;
  request.set_include_residuals(true);
  EXPECT_TRUE(ParseJson(R"({"nominal": {"tauRad": 1}, "bogus": 1})", &request).has_value());
  EXPECT_EQ(request.ByteSizeLong(), 0u);
  request.set_include_residuals(true);
  EXPECT_FALSE(ParseJson(R"({"nominal": {"tauRad": 1}})", &request).has_value());
  EXPECT_FALSE(request.include_residuals());
  EXPECT_EQ(request.nominal().tau_rad(), 1.0);
}

// "-0" is the integer zero to protobuf's tokenizer, so +0.0 in a double field; "-0.0" keeps its
// sign.
TEST(FastJsonNumbers, NegativeZeroAsProtobufReadsIt) {
  const std::string json = R"({"nominal": {"tauRad": -0, "epsilonRad": -0.0},)"
                           R"( "tracks": [{"rangeM": [-0, -0.0, -0e0]}]})";
  const auto parsed = ParseJsonAs<v1::FitRequest>(json);
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  EXPECT_FALSE(std::signbit(parsed->nominal().tau_rad()));
  EXPECT_TRUE(std::signbit(parsed->nominal().epsilon_rad()));
  EXPECT_FALSE(std::signbit(parsed->tracks(0).range_m(0)));
  EXPECT_TRUE(std::signbit(parsed->tracks(0).range_m(1)));
  EXPECT_TRUE(std::signbit(parsed->tracks(0).range_m(2)));
  const Outcome reference = Protobuf(kFit, json);
  ASSERT_TRUE(reference.ok);
  EXPECT_EQ(parsed->SerializeAsString(), reference.message->SerializeAsString());
}

// Tokens that are not JSON numbers (protobuf takes "01.5" and "1."; README: JSON), after a good
// one in a column with and without spaces: refused, and the error names the element, whichever
// reader met them first.
TEST(FastJsonNumbers, MalformedColumnTokensNameTheElement) {
  for (const char* token :
       {"01.5", "1.", ".5", "1.2.3", "--1", "-", "+1", "1-", "0x1", "1e", "00", "-01", "1.5."}) {
    for (const char* format :
         {R"({"tracks": [{"rangeM": [2.5,%s]}]})", R"({"tracks": [{"rangeM": [ 2.5 , %s ]}]})"}) {
      char json[128];
      std::snprintf(json, sizeof json, format, token);
      const auto parsed = ParseJsonAs<v1::FitRequest>(json);
      ASSERT_FALSE(parsed.ok()) << json;
      EXPECT_NE(parsed.error().message.find("tracks[0].range_m[1]"), std::string::npos)
          << json << ": " << parsed.error().message;
    }
  }
}

// Number tokens of every shape the hot path reads itself (up to 19 significant digits, 8 at a
// time) and of those it leaves to simdjson and strtod: each column value bit for bit as C strtod
// rounds it, and the message equal to protobuf's.
TEST(FastJsonNumbers, EveryTokenShapeRoundsAsStrtod) {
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

// ---------------------------------------------------------------------------------------------
// Randomly mutated documents. Whatever ParseJson accepts, protobuf accepts with the same message;
// whatever protobuf accepts and ParseJson refuses is outside strict JSON or one of the documented
// stricter rules.

bool IsStrictJson(const std::string& text) {
  simdjson::dom::parser parser;
  return parser.parse(text).error() == simdjson::SUCCESS;
}

bool IsDocumentedStricterRule(const std::string& error) {
  for (const std::string_view rule : {"null is not allowed as an element", "null is not a number",
                                      "expected an array", "expected true or false, got the string",
                                      "got an array", "invalid map key", "[\"\"]: unknown field"}) {
    if (error.find(rule) != std::string::npos) return true;
  }
  return false;
}

// Byte edits, mostly breaking the syntax.
void MutateBytes(RandomMessages& random, std::string* json) {
  static constexpr std::string_view kAlphabet = "{}[],:\" \\-+.0123456789eEnulltruefalseNaIy'x";
  const std::size_t at = random.Int(0, json->size() - 1);
  const char c = kAlphabet[random.Int(0, kAlphabet.size() - 1)];
  switch (random.Int(0, 4)) {
    case 0:
      json->erase(at, 1);
      break;
    case 1:
      json->insert(at, 1, c);
      break;
    case 2:
      (*json)[at] = c;
      break;
    case 3:
      json->resize(at);  // truncated
      break;
    default: {  // a span repeated, e.g. a key or an element given twice
      const std::size_t length = random.Int(1, std::min<std::size_t>(24, json->size() - at));
      json->insert(at, json->substr(at, length));
    }
  }
}

// Values that probe the conversions.
constexpr std::string_view kValues[] = {"0",
                                        "-0",
                                        "1",
                                        "-1",
                                        "1.5",
                                        "1e2",
                                        "-2.5e-3",
                                        "1e400",
                                        "1e-400",
                                        "2147483648",
                                        "-2147483649",
                                        "4294967296",
                                        "9223372036854775808",
                                        "18446744073709551616",
                                        "123456789012345678901234567890",
                                        "0.1000000000000000055511151231257827",
                                        "\"NaN\"",
                                        "\"Infinity\"",
                                        "\"-Infinity\"",
                                        "\"1\"",
                                        "\"-1\"",
                                        "\"+1\"",
                                        "\"1.5\"",
                                        "\"1e2\"",
                                        "\"x\"",
                                        "\"\"",
                                        "\"AQID\"",
                                        "\"RED\"",
                                        "\"CLOSED_FORM\"",
                                        "\"RTS_SMOOTHER\"",
                                        "\"true\"",
                                        "\"2020-01-01T00:00:00Z\"",
                                        "\"1s\"",
                                        "null",
                                        "true",
                                        "false",
                                        "[]",
                                        "{}",
                                        "[1]",
                                        "[null]",
                                        "[\"x\"]",
                                        "[{}]",
                                        "{\"a\": 1}"};

// Token edits that keep the JSON well formed: a scalar value replaced, or a member inserted with
// a field name of the schema (either form), a misspelt one, or a key given twice.
void MutateTokens(RandomMessages& random, const Descriptor& root, std::string* json) {
  std::vector<std::size_t> scalars, objects;
  char previous = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < json->size(); ++i) {
    const char c = (*json)[i];
    if (in_string) {
      if (c == '\\') ++i;
      if (c == '"') in_string = false;
      continue;
    }
    if (c == ' ' || c == '\n') continue;
    if ((previous == ':' || previous == '[' || previous == ',') && c != '{' && c != '[' &&
        c != ']') {
      scalars.push_back(i);
    }
    if (c == '{') objects.push_back(i + 1);
    if (c == '"') in_string = true;
    previous = c;
  }
  const std::string_view value = kValues[random.Int(0, std::size(kValues) - 1)];
  if (!scalars.empty() && random.Int(0, 1) == 0) {
    const std::size_t at = scalars[random.Int(0, scalars.size() - 1)];
    std::size_t end = at;
    if ((*json)[at] == '"') {
      for (++end; end < json->size() && (*json)[end] != '"'; ++end) {
        if ((*json)[end] == '\\') ++end;
      }
      ++end;
    } else {
      while (end < json->size() &&
             std::string_view(",]} \n").find((*json)[end]) == std::string_view::npos) {
        ++end;
      }
    }
    json->replace(at, end - at, value);
    return;
  }
  if (objects.empty()) return;
  // A field name from anywhere in the schema: the member may land in any object.
  std::vector<std::string> names = {"nope", "tracs"};
  const google::protobuf::FileDescriptor* file = root.file();
  for (int m = 0; m < file->message_type_count(); ++m) {
    for (int f = 0; f < file->message_type(m)->field_count(); ++f) {
      names.push_back(file->message_type(m)->field(f)->name());
      names.push_back(file->message_type(m)->field(f)->json_name());
    }
  }
  const std::string& name = names[random.Int(0, names.size() - 1)];
  const std::size_t at = objects[random.Int(0, objects.size() - 1)];
  const bool empty_object = at < json->size() && (*json)[at] == '}';
  json->insert(at, "\"" + name + "\": " + std::string(value) + (empty_object ? "" : ", "));
}

TEST(FastJsonFuzz, MutatedDocumentsNeverDisagreeBeyondTheDocumentedRules) {
  RandomMessages random(77);
  random.set_small_maps(true);  // protobuf's map order varies from run to run; the seeds must not
  std::vector<std::pair<const Message*, std::string>> seeds;
  for (const Case& c : AgreementCases()) seeds.emplace_back(c.prototype, c.json);
  for (const Message* prototype : EveryMessageType()) {
    for (int i = 0; i < 5; ++i) {
      std::unique_ptr<Message> m(prototype->New());
      random.Fill(m.get(), 1);
      for (const std::string& json : Printed(*m)) seeds.emplace_back(prototype, json);
    }
  }
  int both_accept = 0, both_refuse = 0, only_protobuf = 0;
  constexpr int kMutants = 8000;
  for (int n = 0; n < kMutants; ++n) {
    const auto& [prototype, seed] = seeds[random.Int(0, seeds.size() - 1)];
    std::string json = seed;
    for (int edits = random.Int(1, 2); edits > 0 && !json.empty(); --edits) {
      if (random.Int(0, 3) == 0) {
        MutateBytes(random, &json);
      } else {
        MutateTokens(random, *prototype->GetDescriptor(), &json);
      }
    }
    const Outcome fast = Fast(*prototype, json);
    const Outcome reference = Protobuf(*prototype, json);
    if (fast.ok) {
      ASSERT_TRUE(reference.ok) << "only ParseJson accepts " << json;
      ASSERT_TRUE(SameMessage(*fast.message, *reference.message)) << json;
      ++both_accept;
    } else if (!reference.ok) {
      ++both_refuse;
    } else {
      ++only_protobuf;
      EXPECT_TRUE(!IsStrictJson(json) || IsDocumentedStricterRule(fast.error))
          << "only protobuf accepts " << json << "\n  ParseJson: " << fast.error;
    }
  }
  // The mutations must exercise both sides, or the comparison says little.
  EXPECT_GT(both_accept, kMutants / 20);
  EXPECT_GT(both_refuse, kMutants / 20);
  std::printf("mutants: %d both accept, %d both refuse, %d only protobuf accepts\n", both_accept,
              both_refuse, only_protobuf);
}

// ---------------------------------------------------------------------------------------------
// api::PrintJson against protobuf's printer: the same bytes, and parse(print(m)) == m.

std::string ProtobufPrinted(const Message& message, JsonStyle style) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = style == JsonStyle::kPretty;
  std::string json;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(message, &json, options).ok());
  return json;
}

::testing::AssertionResult PrintsAsProtobuf(const Message& message) {
  for (const JsonStyle style : {JsonStyle::kCompact, JsonStyle::kPretty}) {
    const auto printed = PrintJson(message, style);
    if (!printed.ok()) return ::testing::AssertionFailure() << printed.error().message;
    const std::string want = ProtobufPrinted(message, style);
    if (*printed != want) {
      std::size_t at = 0;
      while (at < want.size() && at < printed->size() && want[at] == (*printed)[at]) ++at;
      const std::size_t from = at < 60 ? 0 : at - 60;
      return ::testing::AssertionFailure()
             << "differs at byte " << at << "\n  PrintJson: ..." << printed->substr(from, 120)
             << "\n  protobuf:  ..." << want.substr(from, 120);
    }
  }
  return ::testing::AssertionSuccess();
}

TEST(FastJsonPrint, EveryMessageTypePrintsAsProtobuf) {
  RandomMessages random(4242);
  random.set_small_maps(true);
  for (const Message* prototype : EveryMessageType()) {
    SCOPED_TRACE(prototype->GetTypeName());
    for (int trial = 0; trial < 60; ++trial) {
      std::unique_ptr<Message> message(prototype->New());
      random.Fill(message.get(), 0);
      ASSERT_TRUE(PrintsAsProtobuf(*message));
    }
  }
}

TEST(FastJsonPrint, RoundTripsWithBothParsers) {
  RandomMessages random(99);  // maps with several entries too
  random.set_no_negative_zero(true);
  for (const Message* prototype : EveryMessageType()) {
    SCOPED_TRACE(prototype->GetTypeName());
    for (int trial = 0; trial < 30; ++trial) {
      std::unique_ptr<Message> message(prototype->New());
      random.Fill(message.get(), 0);
      ASSERT_TRUE(message->ParseFromString(message->SerializeAsString()));  // one entry per key
      for (const JsonStyle style : {JsonStyle::kCompact, JsonStyle::kPretty}) {
        const auto printed = PrintJson(*message, style);
        ASSERT_TRUE(printed.ok()) << printed.error().message;
        const Outcome fast = Fast(*prototype, *printed);
        ASSERT_TRUE(fast.ok) << fast.error;
        EXPECT_TRUE(SameMessage(*fast.message, *message));
        const Outcome reference = Protobuf(*prototype, *printed);
        ASSERT_TRUE(reference.ok) << reference.error;
        EXPECT_TRUE(SameMessage(*reference.message, *message));
      }
    }
  }
}

TEST(FastJsonPrint, ApiResponsesPrintAsProtobuf) {
  const std::string text = ReadFile(testing::VectorPath("fit_noisy_raw.json"));
  auto request = ParseJsonAs<v1::FitRequest>(RawObjects(text, {"request"}).at(0));
  ASSERT_TRUE(request.ok()) << request.error().message;
  EXPECT_TRUE(PrintsAsProtobuf(*request));
  request.value().set_include_residuals(true);
  const auto fit = Fit(*request);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  EXPECT_GT(fit->tracks(0).residual_north_m_size(), 0);
  EXPECT_TRUE(PrintsAsProtobuf(*fit));
  v1::SimulateRequest scenario = PaperScenario(3);
  EXPECT_TRUE(PrintsAsProtobuf(scenario));
  scenario.set_duration_s(20);
  scenario.clear_report_times_s();
  scenario.add_report_times_s(10);
  scenario.add_report_times_s(20);
  const auto simulated = Simulate(scenario);
  ASSERT_TRUE(simulated.ok()) << simulated.error().message;
  EXPECT_TRUE(PrintsAsProtobuf(*simulated));
}

TEST(FastJsonPrint, NumbersPrintAsProtobuf) {
  const double doubles[] = {0.0,
                            -0.0,
                            0.1,
                            0.30000000000000004,
                            1.0 / 3,
                            2.0 / 3,
                            100,
                            1e-4,
                            1e-5,
                            1.5e-5,
                            123456789012345.0,
                            1234567890123456.0,
                            12345678901234567.0,
                            1e15,
                            1e16,
                            1e17,
                            1e20,
                            1e21,
                            1e22,
                            1e23,
                            9007199254740993.0,
                            5e-324,
                            2.2250738585072014e-308,
                            2.2250738585072009e-308,
                            1.7976931348623157e308,
                            0.1 + 0.7,
                            1.2345678901234567e-300,
                            std::numeric_limits<double>::quiet_NaN(),
                            std::numeric_limits<double>::infinity(),
                            -std::numeric_limits<double>::infinity()};
  test::AllTypes message;
  for (const double d : doubles) {
    message.add_r_dbl(d);
    message.add_r_dbl(-d);
    message.add_r_flt(static_cast<float>(d));
    message.add_r_flt(std::nextafter(static_cast<float>(d), 0.0f));
  }
  // Every binade, with many digits.
  std::mt19937_64 rng(5);
  for (int e = -1074; e <= 1023; e += 3) {
    message.add_r_dbl(std::ldexp(1.0 + std::uniform_real_distribution<double>(0, 1)(rng), e));
  }
  for (int e = -149; e <= 127; ++e) {
    message.add_r_flt(std::ldexp(1.0f + std::uniform_real_distribution<float>(0, 1)(rng), e));
  }
  for (const std::int64_t i : {std::numeric_limits<std::int64_t>::min(), std::int64_t{-1},
                               std::int64_t{0}, std::numeric_limits<std::int64_t>::max()}) {
    message.add_r_i64(i);
    message.add_r_i32(static_cast<std::int32_t>(i));
    message.add_r_u64(static_cast<std::uint64_t>(i));
    message.add_r_u32(static_cast<std::uint32_t>(i));
  }
  EXPECT_TRUE(PrintsAsProtobuf(message));
  for (const double d : doubles) {
    test::AllTypes one;
    one.set_dbl(d);
    one.set_flt(static_cast<float>(d));
    EXPECT_TRUE(PrintsAsProtobuf(one)) << d;
  }
}

// protobuf prints -0.0 as "-0", which both parsers read as +0: the one value that does not come
// back, and in a singular field not even as present.
TEST(FastJsonPrint, NegativeZeroComesBackAsPositiveZero) {
  v1::FitRequest request;
  request.mutable_nominal()->set_tau_rad(-0.0);
  request.add_tracks()->add_range_m(-0.0);
  EXPECT_TRUE(PrintsAsProtobuf(request));
  const auto printed = PrintJson(request, JsonStyle::kCompact);
  ASSERT_TRUE(printed.ok());
  EXPECT_EQ(*printed, R"({"nominal":{"tauRad":-0},"tracks":[{"rangeM":[-0]}]})");
  const auto back = ParseJsonAs<v1::FitRequest>(*printed);
  ASSERT_TRUE(back.ok());
  EXPECT_FALSE(std::signbit(back->nominal().tau_rad()));
  EXPECT_FALSE(std::signbit(back->tracks(0).range_m(0)));
  EXPECT_EQ(back->SerializeAsString(), Protobuf(kFit, *printed).message->SerializeAsString());
}

TEST(FastJsonPrint, StringsPrintAsProtobuf) {
  std::string every_ascii;
  for (int c = 0; c < 128; ++c) every_ascii += static_cast<char>(c);
  const std::string texts[] = {
      every_ascii,
      "T1",
      "\xc2\x80\xc2\x9f\xc2\xa0\xc2\xad\xc3\xa9",                      // C1, NBSP, soft hyphen
      "\xd8\x80\xdb\x9d\xdc\x8f\xe1\x9e\xb4\xe2\x80\x8b\xe2\x80\xa8",  // invisible ones
      "\xe2\x81\xa0\xe2\x81\xaa\xef\xbb\xbf\xef\xbf\xb9\xe4\xb8\xad",
      "\xf0\x9f\x98\x80\xf0\x9d\x85\xb3\xf3\xa0\x80\x81\xf3\xa0\x80\xa0",  // astral
      "<script>&amp;</script>",
  };
  for (const std::string& text : texts) {
    test::AllTypes message;
    message.set_str(text);
    message.add_r_str(text);
    (*message.mutable_m_str_i32())[text] = 1;
    message.set_byt(text);
    EXPECT_TRUE(PrintsAsProtobuf(message)) << text;
  }
}

TEST(FastJsonPrint, MalformedUtf8IsDroppedAsProtobufDropsIt) {
  // protobuf logs an error when it serializes these; its printer drops what it cannot read.
  for (const std::string text : {"a\xff b", "\xc3", "a\xc3(b", "\xe2\x82", "\xed\xa0\x80x",
                                 "\xf4\x90\x80\x80y", "\xc0\xaf", "\x80\x80z"}) {
    test::AllTypes message;
    message.set_str(text);
    EXPECT_TRUE(PrintsAsProtobuf(message)) << ::testing::PrintToString(text);
  }
}

// ---------------------------------------------------------------------------------------------
// Sizes and threads.

// A FitRequest of `tracks` x `samples`, printed by protobuf.
std::string LargeFitRequest(int tracks, int samples, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  v1::FitRequest request;
  request.mutable_nominal()->set_beta_a_rad(0.5235987755982988);
  for (int t = 0; t < tracks; ++t) {
    auto* track = request.add_tracks();
    std::string id = "T";
    id += std::to_string(t);
    track->set_target_id(id);
    for (int k = 0; k < samples; ++k) {
      track->add_time_s(0.1 * k);
      track->add_range_m(40e3 + 100 * k + noise(rng));
      track->add_sin_phi_b(0.3 + 1e-3 * noise(rng));
      track->add_sin_phi_h(-0.1 + 1e-3 * noise(rng));
      track->add_ref_north_m(30e3 + noise(rng));
      track->add_ref_up_m(5e3 + noise(rng));
      track->add_ref_east_m(20e3 + noise(rng));
    }
  }
  std::string json;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(request, &json).ok());
  return json;
}

TEST(FastJsonSizes, LargeRequestsParseAsInProtobuf) {
  // Over the size up to which a thread reuses its parser (16 MiB), then under it, then small again
  // on the same thread.
  const std::string large = LargeFitRequest(4, 36000, 3);
  ASSERT_GT(large.size(), std::size_t{16} << 20);
  EXPECT_TRUE(Agree(kFit, large));
  const std::string medium = LargeFitRequest(4, 5000, 3);
  ASSERT_GT(medium.size(), std::size_t{1} << 20);
  EXPECT_TRUE(Agree(kFit, medium));
  EXPECT_TRUE(Agree(kFit, LargeFitRequest(2, 10, 4)));
  EXPECT_TRUE(Agree(kFit, medium.substr(0, medium.size() - 1)));  // truncated
}

// A body read into a string with room for the padding is parsed where it is: what lies in the
// capacity past its size (here the rest of another document) is not read as text.
TEST(FastJsonSizes, InPlaceParseReadsOnlyTheText) {
  const std::string json = LargeFitRequest(2, 300, 5);
  const std::string trailing = R"(, "unknownField": 1} garbage)";
  for (const bool padded : {true, false}) {
    std::string body;
    if (padded) {
      body.reserve(json.size() + trailing.size() + kJsonPadding_bytes);
      body.append(json).append(trailing);
      body.resize(json.size());
    } else {
      body = json;
      body.shrink_to_fit();
    }
    ASSERT_EQ(padded, body.capacity() - body.size() >= kJsonPadding_bytes);
    v1::FitRequest in_place, copied;
    ASSERT_FALSE(ParseJsonInPlace(body, &in_place).has_value()) << padded;
    ASSERT_FALSE(ParseJson(json, &copied).has_value());
    EXPECT_EQ(in_place.SerializeAsString(), copied.SerializeAsString()) << padded;
    // A malformed body gets the same error either way.
    std::string bad = json.substr(0, json.size() - 1);
    bad.reserve(bad.size() + kJsonPadding_bytes);
    const auto error = ParseJsonInPlace(bad, &in_place);
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(error->message, ParseJson(bad, &copied)->message);
  }
}

TEST(FastJsonSizes, ThreadsParseIndependently) {
  std::vector<std::string> documents;
  for (int i = 0; i < 4; ++i) documents.push_back(LargeFitRequest(2, 50 + 400 * i, 10 + i));
  std::vector<std::thread> threads;
  std::vector<int> mismatches(documents.size(), 0);
  for (std::size_t i = 0; i < documents.size(); ++i) {
    threads.emplace_back([&, i] {
      const Outcome reference = Protobuf(kFit, documents[i]);
      for (int round = 0; round < 20; ++round) {
        const Outcome fast = Fast(kFit, documents[(i + round) % documents.size()]);
        if (round % documents.size() == 0 &&
            (!fast.ok || !SameMessage(*fast.message, *reference.message))) {
          ++mismatches[i];
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  for (int m : mismatches) EXPECT_EQ(m, 0);
}

}  // namespace
}  // namespace radalign::api
