# The API layer (api/): validation, proto <-> core conversion, orchestration.
radalign_add_test(api_test api_test.cc)
target_link_libraries(api_test PRIVATE radalign::api)

# The JSON codec (api/json/).
add_subdirectory(json)
