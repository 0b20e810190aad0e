# The transport-neutral API layer: validate -> convert -> core -> convert. The gRPC and HTTP adapters
# (next issue) and the CLI's --local transport sit on top of it.
add_library(radalign_api
  api/alignment_api.cc
  api/error.cc
  api/json.cc
  api/json_print.cc)
add_library(radalign::api ALIAS radalign_api)
# Headers are included as "api/...".
target_include_directories(radalign_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(radalign_api PUBLIC cxx_std_20)
target_link_libraries(radalign_api
  PUBLIC radalign::proto
  PRIVATE radalign::core simdjson::simdjson radalign::warnings)
