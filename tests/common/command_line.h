// The server's command line parsed with a given environment instead of the process's, for the
// settings tests.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "service/options.h"

namespace radalign::testing {

inline api::Result<service::ParsedCommandLine> Parse(std::vector<std::string> args,
                                                     std::map<std::string, std::string> env = {}) {
  return service::ParseCommandLine(args,
                                   [&env](const std::string& name) -> std::optional<std::string> {
                                     const auto it = env.find(name);
                                     if (it == env.end()) return std::nullopt;
                                     return it->second;
                                   });
}

}  // namespace radalign::testing
