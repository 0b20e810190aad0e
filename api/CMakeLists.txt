# The transport-neutral API layer: validate -> convert -> core -> convert, and the proto3 JSON codec.
# The gRPC and HTTP adapters (server/) and the CLI (client/) both sit on top of it. Headers are
# included as "api/...".

# The one protocol-neutral error type (api/error.h), which the codec and the API both return.
add_library(radalign_error error.cc)
add_library(radalign::error ALIAS radalign_error)
target_include_directories(radalign_error PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_features(radalign_error PUBLIC cxx_std_20)
target_link_libraries(radalign_error PRIVATE radalign::warnings)

add_subdirectory(json)

add_library(radalign_api alignment_api.cc convert.cc cost.cc validation.cc wire_check.cc)
add_library(radalign::api ALIAS radalign_api)
target_link_libraries(radalign_api
  PUBLIC radalign::error radalign::json radalign::proto
  PRIVATE radalign::core radalign::warnings)
