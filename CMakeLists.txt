cmake_minimum_required(VERSION 3.25)
project(radalign VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(RADALIGN_BUILD_TESTS "Build the GoogleTest suites" ON)
option(RADALIGN_BUILD_BENCH "Build the Google Benchmark programs" ON)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(NLopt REQUIRED)
find_package(Protobuf REQUIRED)
find_package(Threads REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
# Exactly Debian 12's simdjson: the JSON number reader (api/json/number_reader.h) rounds with
# simdjson's internal compute_float_64 and its power table bounds, so that a column read straight
# from the text gives the values simdjson's own parser gives; internals may change in any release.
find_package(simdjson 3.0.1 EXACT CONFIG REQUIRED)

option(RADALIGN_WERROR "Treat the project's warnings as errors (on in CI)" OFF)
set(RADALIGN_SANITIZE "" CACHE STRING
    "Sanitizers for every target: address,undefined or thread (empty: none)")
set_property(CACHE RADALIGN_SANITIZE PROPERTY STRINGS "" "address,undefined" "thread")

# Warnings are set per target through this interface library.
add_library(radalign_warnings INTERFACE)
target_compile_options(radalign_warnings INTERFACE -Wall -Wextra -Wpedantic
                                                   $<$<BOOL:${RADALIGN_WERROR}>:-Werror>)
add_library(radalign::warnings ALIAS radalign_warnings)

option(RADALIGN_FUZZ "Build the libFuzzer harnesses of tests/fuzz (clang; bench/fuzz.sh)" OFF)
if(RADALIGN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "RADALIGN_FUZZ needs clang: CXX=clang++-14 (Debian clang-14, libfuzzer-14-dev)")
  endif()
  set(RADALIGN_SANITIZE "address,undefined")
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# A sanitizer applies to every object, generated code included, so that TSan sees every access.
if(RADALIGN_SANITIZE)
  if(NOT RADALIGN_SANITIZE MATCHES "^(address,undefined|undefined,address|address|undefined|thread)$")
    message(FATAL_ERROR "RADALIGN_SANITIZE=${RADALIGN_SANITIZE}: use address,undefined or thread")
  endif()
  add_compile_options(-fsanitize=${RADALIGN_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${RADALIGN_SANITIZE})
  if(RADALIGN_SANITIZE STREQUAL "thread")
    # gcc 12 warns that TSan does not model atomic_thread_fence, which Boost.Asio's headers use: a
    # remark on the tool, not on our code, that RADALIGN_WERROR must not make an error.
    # Debian's libprotobuf, libgrpc and libabsl are built without TSan, and their headers change
    # layouts under __SANITIZE_THREAD__ (protobuf's MapFieldBase gains two counters, so every map,
    # google.protobuf.Struct's too, crashed): our objects must see the headers as those libraries
    # did. libstdc++ is header code instrumented with ours, so it keeps its TSan mode.
    add_compile_options(-Wno-tsan -U__SANITIZE_THREAD__ -D_GLIBCXX_TSAN=1)
  endif()

endif()

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(api)
add_subdirectory(server)
add_subdirectory(client)

if(RADALIGN_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
  # The programs whose tests .ci/sanitize runs under a sanitizer, as one target so that make builds
  # them side by side (`cmake --build --target a b c` builds one after the other), gathered as
  # tests/ adds them (radalign_add_test, the fuzz replays). ASan + UBSan: every test program but the
  # Monte Carlo acceptance runs, and the server and CLI for the end-to-end tests; TSan: the
  # service's tests and the HTTP harness's replay.
  if(RADALIGN_SANITIZE)
    add_custom_target(sanitizer_tests)
    if(RADALIGN_SANITIZE STREQUAL "thread")
      get_property(programs GLOBAL PROPERTY RADALIGN_SERVICE_TEST_PROGRAMS)
      list(REMOVE_ITEM programs server_test)  # not run under TSan (.ci/sanitize says why)
      # The server's own HTTP session, its io thread and the worker pool, on the kept inputs.
      list(APPEND programs fuzz_replay_http_request)
    else()
      get_property(programs GLOBAL PROPERTY RADALIGN_TEST_PROGRAMS)
      list(REMOVE_ITEM programs efficiency_test)
      list(APPEND programs radalign-server radalign)
    endif()
    add_dependencies(sanitizer_tests ${programs})
  endif()
endif()
if(RADALIGN_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
