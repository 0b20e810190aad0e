// A scan of binary protobuf (the wire format: protobuf.dev/programming-guides/encoding) against a
// message type's descriptor, for what protobuf's parser (3.21) does not say:
//   - where and why it refuses bytes: it reports only that it failed;
//   - a varint wider than its field: protobuf keeps the low 32 bits of an int32, uint32, sint32
//     or enum, and the low 64 of a 10-byte varint, without an error.
// An error names the field by the schema's path, as validation.cc does (tracks[2].target_id,
// options.parameters[1], #99 for a field number the schema lacks) and the byte offset in the
// message where the faulty item (a tag, a varint, a length, a string's bad byte) starts:
//   "tracks[0].target_id: invalid binary protobuf at byte 7: invalid UTF-8"
//   "monte_carlo_runs: varint 4294967297 at byte 1 does not fit a uint32"
//   "invalid binary protobuf at byte 0: truncated tag, reading a radalign.v1.FitRequest"
// A field the schema lacks, or a known field with another wire type, is skipped as protobuf
// skips it, not refused: validation refuses it after the parse, with one answer for both.
#pragma once

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/zero_copy_stream.h>

#include <cstddef>
#include <optional>
#include <string_view>

#include "api/error.h"

namespace radalign::api {

enum class WireScan {
  // Only the varints that protobuf would cut: for bytes that protobuf has parsed. A nested
  // message whose type holds no 32-bit varint field at any depth (a FitRequest's tracks) is
  // skipped by its length, so a request of a million samples costs a few dozen bytes read.
  kWideVarints,
  // Every fault, the first in byte order: for bytes that protobuf has refused.
  kEveryFault,
};

// std::nullopt when `size` bytes of `bytes` hold no fault of the kind `scan` looks for, as a
// message of `type`; else kInvalidArgument as above.
std::optional<Error> CheckWire(google::protobuf::io::ZeroCopyInputStream& bytes, std::size_t size,
                               const google::protobuf::Descriptor& type, WireScan scan);
std::optional<Error> CheckWire(std::string_view bytes, const google::protobuf::Descriptor& type,
                               WireScan scan);

}  // namespace radalign::api
