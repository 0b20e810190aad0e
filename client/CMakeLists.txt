# The `radalign` command line: request files in, responses out, over a pluggable transport.
add_executable(radalign
  main.cc
  report.cc
  transport.cc)
target_link_libraries(radalign PRIVATE radalign::api radalign::warnings)
target_compile_definitions(radalign PRIVATE RADALIGN_VERSION="${PROJECT_VERSION}")
