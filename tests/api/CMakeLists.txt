# Every test here carries the label api (ctest -L api; .ci/sanitize selects by it).
set_property(DIRECTORY PROPERTY LABELS api)
# The API layer (api/): validation, proto <-> core conversion, orchestration.
radalign_add_test(api_test api_test.cc)
target_link_libraries(api_test PRIVATE radalign::api)

# The JSON codec (api/json/).
add_subdirectory(json)

# api::EstimateCost and the request-level cost caps (api/cost.h).
radalign_add_test(cost_test cost_test.cc)
target_link_libraries(cost_test PRIVATE radalign::api)

# api::CheckWire (api/wire_check.h) against protobuf's parser, on alignment.proto and the JSON
# tests' schema of every field type.
radalign_add_test(wire_check_test wire_check_test.cc)
target_link_libraries(wire_check_test PRIVATE radalign::api radalign::json_test_types)
