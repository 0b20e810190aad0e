include(GoogleTest)

# The shared vectors live beside the checkout (../shared/vectors); CI lays them out the same way.
set(RADALIGN_VECTORS_DIR "${PROJECT_SOURCE_DIR}/../shared/vectors" CACHE PATH "Shared test vectors")
find_package(Python3 REQUIRED COMPONENTS Interpreter)

# radalign_add_test(name [LABEL label] sources...): a label marks long suites (ctest -LE label).
# Test helpers are included as "common/...".
function(radalign_add_test name)
  cmake_parse_arguments(ARG "" "LABEL" "" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE radalign::core protobuf::libprotobuf GTest::gtest_main
                                        radalign::warnings)
  target_compile_definitions(${name} PRIVATE RADALIGN_VECTORS_DIR="${RADALIGN_VECTORS_DIR}")
  # For the target sanitizer_tests (CMakeLists.txt).
  set_property(GLOBAL APPEND PROPERTY RADALIGN_TEST_PROGRAMS ${name})
  if(CMAKE_CURRENT_SOURCE_DIR MATCHES "/tests/service$")
    set_property(GLOBAL APPEND PROPERTY RADALIGN_SERVICE_TEST_PROGRAMS ${name})
  endif()
  if(ARG_LABEL)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${ARG_LABEL})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

# The tree mirrors the code: core/, api/, service/ (server/), e2e/ (started processes); fuzz/ holds
# the fuzz harnesses and replays their corpus.
add_subdirectory(core)
add_subdirectory(api)
add_subdirectory(service)
add_subdirectory(e2e)
add_subdirectory(fuzz)
