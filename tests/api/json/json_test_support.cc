#include "json_test_support.h"

#include <google/protobuf/reflection.h>
#include <google/protobuf/util/field_comparator.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <simdjson.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>

#include "api/json/json.h"
#include "json_test_types.pb.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api::json_test {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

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

void RandomMessages::Fill(Message* message, int depth) {
  const Descriptor* type = message->GetDescriptor();
  for (int i = 0; i < type->field_count(); ++i) {
    const FieldDescriptor* field = type->field(i);
    if (Int(0, 2) == 0) continue;  // leave a third of the fields unset
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE && depth >= 2) continue;
    if (field->is_repeated()) {
      for (int n = Int(0, 3); n > 0; --n) AddElement(message, field, depth);
    } else {
      FillSingular(message, field, depth);
    }
  }
}

double RandomMessages::Double() {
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

template <class T>
T RandomMessages::Integer() {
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

std::string RandomMessages::Text() {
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

int RandomMessages::EnumNumber(const FieldDescriptor* field) {
  const auto* type = field->enum_type();
  if (Int(0, 5) == 0) return static_cast<int>(Int(-5, 50));  // open enums keep unknown numbers
  return type->value(static_cast<int>(Int(0, type->value_count() - 1)))->number();
}

void RandomMessages::FillSingular(Message* m, const FieldDescriptor* f, int depth) {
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
    case FieldDescriptor::CPPTYPE_BOOL:
      return r->SetBool(m, f, Int(0, 1) == 1);
    case FieldDescriptor::CPPTYPE_ENUM:
      return r->SetEnumValue(m, f, EnumNumber(f));
    case FieldDescriptor::CPPTYPE_STRING:
      return r->SetString(m, f, Text());
    case FieldDescriptor::CPPTYPE_MESSAGE:
      return Fill(r->MutableMessage(m, f), depth + 1);
    case FieldDescriptor::CPPTYPE_FLOAT:
      ADD_FAILURE() << f->full_name() << ": the codec has no floats";
  }
}

void RandomMessages::AddElement(Message* m, const FieldDescriptor* f, int depth) {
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
    case FieldDescriptor::CPPTYPE_BOOL:
      return r->AddBool(m, f, Int(0, 1) == 1);
    case FieldDescriptor::CPPTYPE_ENUM:
      return r->AddEnumValue(m, f, EnumNumber(f));
    case FieldDescriptor::CPPTYPE_STRING:
      return r->AddString(m, f, Text());
    case FieldDescriptor::CPPTYPE_MESSAGE:
      return Fill(r->AddMessage(m, f), depth + 1);
    case FieldDescriptor::CPPTYPE_FLOAT:
      ADD_FAILURE() << f->full_name() << ": the codec has no floats";
  }
}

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

std::vector<const Message*> EveryMessageType() {
  std::vector<const Message*> out;
  const auto* file = v1::FitRequest::descriptor()->file();
  for (int i = 0; i < file->message_type_count(); ++i) {
    out.push_back(
        google::protobuf::MessageFactory::generated_factory()->GetPrototype(file->message_type(i)));
  }
  out.push_back(&test::AllTypes::default_instance());
  return out;
}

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

}  // namespace radalign::api::json_test
