#include "api/wire_check.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/wire_format_lite.h>

#include <algorithm>
#include <climits>
#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

namespace radalign::api {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::io::CodedInputStream;
using Wire = google::protobuf::internal::WireFormatLite;

// Protobuf's bound on nested messages and groups together (CodedInputStream's default recursion
// limit, where its parser's depth starts): 100 levels below the top message parse, 101 do not.
constexpr int kMaxDepth = 100;
// Protobuf reads a tag or a length from at most 5 bytes, and a varint from at most 10.
constexpr int kMaxTagBytes = 5;
constexpr int kMaxLengthBytes = 5;
constexpr int kMaxVarintBytes = 10;

// Where a fault is, below the message being scanned ("" for that message itself), and what
// follows the path in the error.
struct Fault {
  std::string path;
  std::string text;
};

// The text of a fault, if there is one.
using Text = std::optional<std::string>;

std::string Join(const std::string& parent, const std::string& child) {
  if (child.empty()) return parent;
  return parent + "." + child;
}

std::string Malformed(int byte, const std::string& reason) {
  return "invalid binary protobuf at byte " + std::to_string(byte) + ": " + reason;
}

std::string Bytes(int count) { return std::to_string(count) + (count == 1 ? " byte" : " bytes"); }

int WireTypeOf(const FieldDescriptor& field) {
  return Wire::WireTypeForFieldType(static_cast<Wire::FieldType>(field.type()));
}

// The wire types that protobuf's parser reads as `field`: its type's, and for a repeated
// number the packed form as well. Any other is kept aside as an unknown field.
bool Reads(const FieldDescriptor& field, int wire_type) {
  return wire_type == WireTypeOf(field) ||
         (field.is_packable() && wire_type == Wire::WIRETYPE_LENGTH_DELIMITED);
}

// The elements of a repeated field that an error names by index (a repeated double's faults
// are in its packed length, which has none).
bool Indexed(const FieldDescriptor& field) {
  const int wire_type = WireTypeOf(field);
  return field.is_repeated() && wire_type != Wire::WIRETYPE_FIXED64 &&
         wire_type != Wire::WIRETYPE_FIXED32;
}

std::string Name(const FieldDescriptor& field, int index) {
  if (!Indexed(field)) return field.name();
  return field.name() + "[" + std::to_string(index) + "]";
}

std::string Name(const FieldDescriptor* field, int number) {
  if (field != nullptr) return field->name();
  std::string name = std::to_string(number);
  return name.insert(0, 1, '#');  // not "#" + ...: GCC 12's -Wrestrict misfires on that
}

// A fault of `field` (its element `index`), if `text` is one: the path is built only then, so a
// request without a fault builds no strings.
std::optional<Fault> At(const FieldDescriptor& field, int index, Text text) {
  if (!text) return std::nullopt;
  return Fault{Name(field, index), *std::move(text)};
}

std::optional<Fault> At(const FieldDescriptor* field, int number, Text text) {
  if (!text) return std::nullopt;
  return Fault{Name(field, number), *std::move(text)};
}

// Whether a message of `type` holds a varint field at any depth; kWideVarints skips one that
// does not by its length. Computed once per type and thread.
bool HoldsVarints(const Descriptor& type) {
  thread_local std::unordered_map<const Descriptor*, bool> known;
  if (const auto it = known.find(&type); it != known.end()) return it->second;
  std::vector<const Descriptor*> todo = {&type};
  std::unordered_set<const Descriptor*> seen = {&type};
  bool holds = false;
  while (!todo.empty() && !holds) {
    const Descriptor* next = todo.back();
    todo.pop_back();
    for (int f = 0; f < next->field_count(); ++f) {
      const FieldDescriptor& field = *next->field(f);
      holds |= WireTypeOf(field) == Wire::WIRETYPE_VARINT;
      if (field.message_type() != nullptr && seen.insert(field.message_type()).second) {
        todo.push_back(field.message_type());
      }
    }
  }
  known.emplace(&type, holds);
  return holds;
}

// The offset of the first ill-formed sequence in `text` by Unicode's table 3-7 of well-formed
// UTF-8 (no overlong forms, no surrogates, nothing past U+10FFFF), the rule protobuf applies to
// a proto3 string; npos if there is none.
std::size_t FirstInvalidUtf8(std::string_view text) {
  std::size_t i = 0;
  while (i < text.size()) {
    const auto lead = static_cast<unsigned char>(text[i]);
    if (lead < 0x80) {
      ++i;
      continue;
    }
    std::size_t tail = 0;
    unsigned char low = 0x80, high = 0xBF;  // the range of the byte after the lead
    if (lead >= 0xC2 && lead <= 0xDF) {
      tail = 1;
    } else if (lead >= 0xE0 && lead <= 0xEF) {
      tail = 2;
      low = lead == 0xE0 ? 0xA0 : low;
      high = lead == 0xED ? 0x9F : high;
    } else if (lead >= 0xF0 && lead <= 0xF4) {
      tail = 3;
      low = lead == 0xF0 ? 0x90 : low;
      high = lead == 0xF4 ? 0x8F : high;
    } else {
      return i;
    }
    if (text.size() - i <= tail) return i;
    for (std::size_t k = 1; k <= tail; ++k) {
      const auto byte = static_cast<unsigned char>(text[i + k]);
      if (byte < (k == 1 ? low : 0x80) || byte > (k == 1 ? high : 0xBF)) return i;
    }
    i += tail + 1;
  }
  return std::string_view::npos;
}

struct Varint {
  std::uint64_t value = 0;
  int bytes = 0;
  bool past_64_bits = false;  // a 10th byte over 1: protobuf drops its high bits
};

enum class VarintRead { kOk, kEnd, kCut, kOver10Bytes };

// One varint, byte by byte: CodedInputStream's ReadVarint64 drops a 10th byte's bits past the
// 64th without a word and does not tell an end of input before the varint from one inside it.
VarintRead ReadVarint(CodedInputStream& in, Varint* out) {
  std::uint64_t value = 0;
  // From the buffer in place while it holds the varint: the common case, and the fast one.
  const void* data = nullptr;
  int size = 0;
  in.GetDirectBufferPointerInline(&data, &size);
  const auto* buffer = static_cast<const std::uint8_t*>(data);
  for (int i = 0; i < std::min(size, kMaxVarintBytes); ++i) {
    value |= std::uint64_t{buffer[i] & 0x7Fu} << (7 * i);
    if (buffer[i] < 0x80) {
      in.Skip(i + 1);
      *out = {value, i + 1, i == kMaxVarintBytes - 1 && buffer[i] > 1};
      return VarintRead::kOk;
    }
  }
  if (size >= kMaxVarintBytes) return VarintRead::kOver10Bytes;
  value = 0;
  for (int i = 0; i < kMaxVarintBytes; ++i) {
    std::uint8_t byte = 0;
    if (!in.ReadRaw(&byte, 1)) return i == 0 ? VarintRead::kEnd : VarintRead::kCut;
    value |= std::uint64_t{byte & 0x7Fu} << (7 * i);
    if (byte < 0x80) {
      *out = {value, i + 1, i == kMaxVarintBytes - 1 && byte > 1};
      return VarintRead::kOk;
    }
  }
  return VarintRead::kOver10Bytes;
}

std::string VarintValue(std::uint64_t value) {
  std::string text = std::to_string(value);
  if (value > std::uint64_t{std::numeric_limits<std::int64_t>::max()}) {
    text += " (int64 " + std::to_string(static_cast<std::int64_t>(value)) + ")";
  }
  return text;
}

// A varint that protobuf cuts to 32 bits loses nothing only in range: uint32 and sint32 (zigzag)
// up to 2^32 - 1; int32 and an enum from -2^31 (sign-extended to 64 bits, as encoders write a
// negative) to 2^31 - 1.
Text Narrow(const FieldDescriptor& field, const Varint& varint, int byte) {
  const char* fits = nullptr;
  const auto as_signed = static_cast<std::int64_t>(varint.value);
  const bool int32 = as_signed >= INT32_MIN && as_signed <= INT32_MAX;
  switch (field.type()) {
    case FieldDescriptor::TYPE_UINT32:
    case FieldDescriptor::TYPE_SINT32:
      if (varint.value <= UINT32_MAX) return std::nullopt;
      fits = field.type() == FieldDescriptor::TYPE_UINT32 ? "a uint32" : "a sint32";
      break;
    case FieldDescriptor::TYPE_INT32:
    case FieldDescriptor::TYPE_ENUM:
      if (int32) return std::nullopt;
      fits = field.type() == FieldDescriptor::TYPE_INT32 ? "an int32" : "an enum (int32)";
      break;
    default:
      return std::nullopt;
  }
  return "varint " + VarintValue(varint.value) + " at byte " + std::to_string(byte) +
         " does not fit " + fits;
}

struct Tag {
  int byte = 0;  // where it starts
  int number = 0;
  int wire_type = 0;
};

class Scanner {
 public:
  Scanner(CodedInputStream& in, WireScan scan)
      : in_(in), every_fault_(scan == WireScan::kEveryFault) {}

  // The fields of a message of `type` up to the input's current limit; `depth` more levels of
  // messages and groups may nest inside it.
  std::optional<Fault> Message(const Descriptor& type, int depth);

 private:
  // Sets *end at the end of the message; else reads a tag.
  Text ReadTag(Tag* tag, bool* end);
  Text ReadValue(Varint* varint);
  Text ReadLength(int* length);
  Text Skip(int bytes);
  // A field that protobuf keeps aside (unknown, or of another wire type): skipped as it does.
  Text SkipValue(const Tag& tag, int depth);
  Text SkipGroup(const Tag& start, int depth);
  std::optional<Fault> Field(const FieldDescriptor& field, const Tag& tag, int& count, int depth);
  std::optional<Fault> Delimited(const FieldDescriptor& field, int& count, int depth);
  std::optional<Fault> Packed(const FieldDescriptor& field, int length, int byte, int& count);
  std::optional<Fault> Nested(const FieldDescriptor& field, int length, int index, int depth);
  Text Utf8(int length);
  // HoldsVarints, with the last answer at hand: a million tracks ask it a million times.
  bool Enters(const Descriptor& type) {
    if (&type != last_type_) {
      last_type_ = &type;
      last_enters_ = HoldsVarints(type);
    }
    return last_enters_;
  }

  CodedInputStream& in_;
  const bool every_fault_;
  std::string string_;  // a string field's bytes, for its UTF-8 check
  const Descriptor* last_type_ = nullptr;
  bool last_enters_ = false;
};

Text Scanner::ReadTag(Tag* tag, bool* end) {
  tag->byte = in_.CurrentPosition();
  Varint varint;
  switch (ReadVarint(in_, &varint)) {
    case VarintRead::kEnd:
      *end = true;
      return std::nullopt;
    case VarintRead::kCut:
      return Malformed(tag->byte, "truncated tag");
    case VarintRead::kOver10Bytes:
      return Malformed(tag->byte, "tag over 5 bytes");
    case VarintRead::kOk:
      break;
  }
  if (varint.bytes > kMaxTagBytes) return Malformed(tag->byte, "tag over 5 bytes");
  // Protobuf wraps a tag past 32 bits round, into another field's perhaps.
  if (varint.value > UINT32_MAX) {
    return "tag at byte " + std::to_string(tag->byte) + " does not fit 32 bits";
  }
  tag->number = static_cast<int>(varint.value >> 3);
  tag->wire_type = static_cast<int>(varint.value & 7);
  if (tag->number == 0) return Malformed(tag->byte, "field number 0");
  return std::nullopt;
}

Text Scanner::ReadValue(Varint* varint) {
  const int byte = in_.CurrentPosition();
  switch (ReadVarint(in_, varint)) {
    case VarintRead::kEnd:
    case VarintRead::kCut:
      return Malformed(byte, "truncated varint");
    case VarintRead::kOver10Bytes:
      return Malformed(byte, "varint over 10 bytes");
    case VarintRead::kOk:
      break;
  }
  if (varint->past_64_bits) {
    return "varint at byte " + std::to_string(byte) + " does not fit 64 bits";
  }
  return std::nullopt;
}

Text Scanner::ReadLength(int* length) {
  const int byte = in_.CurrentPosition();
  Varint varint;
  const VarintRead read = ReadVarint(in_, &varint);
  if (read == VarintRead::kEnd || read == VarintRead::kCut) {
    return Malformed(byte, "truncated length");
  }
  if (read == VarintRead::kOver10Bytes || varint.bytes > kMaxLengthBytes) {
    return Malformed(byte, "length varint over 5 bytes");
  }
  const int left = in_.BytesUntilLimit();
  if (varint.value > static_cast<std::uint64_t>(left)) {
    return Malformed(byte, "length " + std::to_string(varint.value) + " past the end (" +
                               Bytes(left) + " left)");
  }
  *length = static_cast<int>(varint.value);
  return std::nullopt;
}

Text Scanner::Skip(int bytes) {
  const int byte = in_.CurrentPosition();
  const int left = in_.BytesUntilLimit();
  if (in_.Skip(bytes)) return std::nullopt;
  return Malformed(byte, Bytes(bytes) + " past the end (" + Bytes(left) + " left)");
}

Text Scanner::SkipValue(const Tag& tag, int depth) {
  Varint varint;
  int length = 0;
  switch (tag.wire_type) {
    case Wire::WIRETYPE_VARINT:
      return ReadValue(&varint);
    case Wire::WIRETYPE_FIXED64:
      return Skip(8);
    case Wire::WIRETYPE_FIXED32:
      return Skip(4);
    case Wire::WIRETYPE_LENGTH_DELIMITED:
      if (auto text = ReadLength(&length)) return text;
      return Skip(length);
    case Wire::WIRETYPE_START_GROUP:
      return SkipGroup(tag, depth);
    case Wire::WIRETYPE_END_GROUP:
      return Malformed(tag.byte, "end-group tag with no group open");
    default:
      return Malformed(tag.byte, "wire type " + std::to_string(tag.wire_type) + " does not exist");
  }
}

Text Scanner::SkipGroup(const Tag& start, int depth) {
  if (depth == 0) return Malformed(start.byte, "nested deeper than 100 messages and groups");
  for (;;) {
    Tag tag;
    bool end = false;
    if (auto text = ReadTag(&tag, &end)) return text;
    if (end) {
      return Malformed(start.byte, "group of field " + std::to_string(start.number) +
                                       " not closed before the end");
    }
    if (tag.wire_type != Wire::WIRETYPE_END_GROUP) {
      if (auto text = SkipValue(tag, depth - 1)) return text;
      continue;
    }
    if (tag.number == start.number) return std::nullopt;
    return Malformed(tag.byte, "end-group tag of field " + std::to_string(tag.number) +
                                   " in the group of field " + std::to_string(start.number));
  }
}

std::optional<Fault> Scanner::Message(const Descriptor& type, int depth) {
  std::vector<int> counts;  // elements so far of each repeated field named by index
  int unindexed = 0;
  for (;;) {
    Tag tag;
    bool end = false;
    if (auto text = ReadTag(&tag, &end)) return Fault{"", *std::move(text)};
    if (end) return std::nullopt;
    if (tag.wire_type == Wire::WIRETYPE_END_GROUP) {
      return Fault{"", Malformed(tag.byte, "end-group tag with no group open")};
    }
    const FieldDescriptor* field = type.FindFieldByNumber(tag.number);
    if (field == nullptr || !Reads(*field, tag.wire_type)) {
      if (auto fault = At(field, tag.number, SkipValue(tag, depth))) return fault;
      continue;
    }
    int* count = &unindexed;
    if (Indexed(*field)) {
      counts.resize(static_cast<std::size_t>(type.field_count()));
      count = &counts[static_cast<std::size_t>(field->index())];
    }
    if (auto fault = Field(*field, tag, *count, depth)) return fault;
  }
}

std::optional<Fault> Scanner::Field(const FieldDescriptor& field, const Tag& tag, int& count,
                                    int depth) {
  Varint varint;
  const int byte = in_.CurrentPosition();
  switch (tag.wire_type) {
    case Wire::WIRETYPE_VARINT: {
      const int index = count++;
      if (auto text = ReadValue(&varint)) return At(field, index, std::move(text));
      return At(field, index, Narrow(field, varint, byte));
    }
    case Wire::WIRETYPE_LENGTH_DELIMITED:
      return Delimited(field, count, depth);
    default:  // fixed-width, or a proto2 group: nothing to check inside
      return At(field, 0, SkipValue(tag, depth));
  }
}

std::optional<Fault> Scanner::Delimited(const FieldDescriptor& field, int& count, int depth) {
  const int byte = in_.CurrentPosition();
  int length = 0;
  if (field.is_packable()) {
    if (auto text = ReadLength(&length)) return Fault{field.name(), *std::move(text)};
    return Packed(field, length, byte, count);
  }
  const int index = count++;
  if (auto text = ReadLength(&length)) return At(field, index, std::move(text));
  if (field.type() == FieldDescriptor::TYPE_MESSAGE) return Nested(field, length, index, depth);
  if (field.type() == FieldDescriptor::TYPE_STRING && every_fault_) {
    return At(field, index, Utf8(length));
  }
  return At(field, index, Skip(length));
}

std::optional<Fault> Scanner::Packed(const FieldDescriptor& field, int length, int byte,
                                     int& count) {
  const int wire_type = WireTypeOf(field);
  if (wire_type != Wire::WIRETYPE_VARINT) {
    const int size = wire_type == Wire::WIRETYPE_FIXED64 ? 8 : 4;
    if (length % size != 0) {
      return Fault{field.name(),
                   Malformed(byte, "packed length " + std::to_string(length) +
                                       " is not a multiple of " + std::to_string(size))};
    }
    return At(field, 0, Skip(length));
  }
  const auto limit = in_.PushLimit(length);
  std::optional<Fault> fault;
  while (!fault && in_.BytesUntilLimit() > 0) {
    const int at = in_.CurrentPosition();
    const int index = count++;
    Varint varint;
    Text text = ReadValue(&varint);
    fault = At(field, index, text ? std::move(text) : Narrow(field, varint, at));
  }
  in_.PopLimit(limit);
  return fault;
}

std::optional<Fault> Scanner::Nested(const FieldDescriptor& field, int length, int index,
                                     int depth) {
  const Descriptor& type = *field.message_type();
  if (!every_fault_ && !Enters(type)) return At(field, index, Skip(length));
  if (depth == 0) {
    return At(field, index,
              Malformed(in_.CurrentPosition(), "nested deeper than 100 messages and groups"));
  }
  const auto limit = in_.PushLimit(length);
  std::optional<Fault> fault = Message(type, depth - 1);
  in_.PopLimit(limit);
  if (fault) fault->path = Join(Name(field, index), fault->path);
  return fault;
}

Text Scanner::Utf8(int length) {
  const int byte = in_.CurrentPosition();
  if (!in_.ReadString(&string_, length)) return Skip(length);  // reports the shortfall
  const std::size_t bad = FirstInvalidUtf8(string_);
  if (bad == std::string_view::npos) return std::nullopt;
  return Malformed(byte + static_cast<int>(bad), "invalid UTF-8");
}

// Protobuf refuses a message of 2 GiB or more (gRPC's limit is far below).
std::optional<Error> OverTwoGiB(std::size_t size) {
  if (size <= static_cast<std::size_t>(INT_MAX)) return std::nullopt;
  return InvalidArgument("invalid binary protobuf: " + std::to_string(size) +
                         " bytes, over protobuf's limit of 2 GiB");
}

}  // namespace

std::optional<Error> CheckWire(google::protobuf::io::ZeroCopyInputStream& bytes, std::size_t size,
                               const Descriptor& type, WireScan scan) {
  if (auto error = OverTwoGiB(size)) return error;
  CodedInputStream in(&bytes);
  in.PushLimit(static_cast<int>(size));
  Scanner scanner(in, scan);
  const std::optional<Fault> fault = scanner.Message(type, kMaxDepth);
  if (!fault) return std::nullopt;
  // With no field to name, the message type says what the bytes were read as.
  if (fault->path.empty()) return InvalidArgument(fault->text + ", reading a " + type.full_name());
  return InvalidArgument(fault->path + ": " + fault->text);
}

std::optional<Error> CheckWire(std::string_view bytes, const Descriptor& type, WireScan scan) {
  if (auto error = OverTwoGiB(bytes.size())) return error;
  google::protobuf::io::ArrayInputStream stream(bytes.data(), static_cast<int>(bytes.size()));
  return CheckWire(stream, bytes.size(), type, scan);
}

}  // namespace radalign::api
