include(GoogleTest)

# The shared vectors live beside the checkout (../shared/vectors); CI lays them out the same way.
set(RADALIGN_VECTORS_DIR "${PROJECT_SOURCE_DIR}/../shared/vectors" CACHE PATH "Shared test vectors")

function(radalign_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE radalign::core protobuf::libprotobuf GTest::gtest_main
                                        radalign::warnings)
  target_compile_definitions(${name} PRIVATE RADALIGN_VECTORS_DIR="${RADALIGN_VECTORS_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

radalign_add_test(frames_test frames_test.cc)
radalign_add_test(scenario_test scenario_test.cc)
radalign_add_test(fit_test fit_test.cc)
radalign_add_test(crlb_test crlb_test.cc)
radalign_add_test(extended_fit_test extended_fit_test.cc)
radalign_add_test(tracker_test tracker_test.cc)
radalign_add_test(monte_carlo_test monte_carlo_test.cc)

# The API layer (server/api) and the `radalign` command line.
radalign_add_test(api_test api_test.cc)
target_link_libraries(api_test PRIVATE radalign::api)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME cli_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.py
                 $<TARGET_FILE:radalign> ${RADALIGN_VECTORS_DIR})
