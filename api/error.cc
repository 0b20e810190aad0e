#include "api/error.h"

#include <array>

namespace radalign::api {
namespace {

struct CodeNames {
  std::string_view name;   // canonical
  std::string_view label;  // Go's
};

// The one table of the canonical codes, indexed by number.
constexpr std::array<CodeNames, kCanonicalCodes> kCodeNames = {{
    {"OK", "OK"},
    {"CANCELLED", "Canceled"},
    {"UNKNOWN", "Unknown"},
    {"INVALID_ARGUMENT", "InvalidArgument"},
    {"DEADLINE_EXCEEDED", "DeadlineExceeded"},
    {"NOT_FOUND", "NotFound"},
    {"ALREADY_EXISTS", "AlreadyExists"},
    {"PERMISSION_DENIED", "PermissionDenied"},
    {"RESOURCE_EXHAUSTED", "ResourceExhausted"},
    {"FAILED_PRECONDITION", "FailedPrecondition"},
    {"ABORTED", "Aborted"},
    {"OUT_OF_RANGE", "OutOfRange"},
    {"UNIMPLEMENTED", "Unimplemented"},
    {"INTERNAL", "Internal"},
    {"UNAVAILABLE", "Unavailable"},
    {"DATA_LOSS", "DataLoss"},
    {"UNAUTHENTICATED", "Unauthenticated"},
}};

constexpr int kUnknown = 2;

const CodeNames& NamesOf(int code) {
  return kCodeNames[code >= 0 && code < kCanonicalCodes ? code : kUnknown];
}

}  // namespace

std::string_view CanonicalCodeName(int code) { return NamesOf(code).name; }
std::string_view CanonicalCodeLabel(int code) { return NamesOf(code).label; }

}  // namespace radalign::api
