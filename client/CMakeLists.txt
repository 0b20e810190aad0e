# The `radalign` command line: request files in, responses out, over a pluggable transport.

# grpc.health.v1 stubs for `radalign health`, from Debian's grpc-proto (the standard definitions).
find_path(RADALIGN_GRPC_PROTO_DIR grpc/health/v1/health.proto
          PATHS /usr/share/grpc-proto REQUIRED
          DOC "Directory holding grpc/health/v1/health.proto (Debian package grpc-proto)")
# protobuf_generate places outputs relative to the source directory, so protoc is run directly.
set(RADALIGN_HEALTH_OUT ${CMAKE_CURRENT_BINARY_DIR}/health)
set(RADALIGN_HEALTH_SRCS
  ${RADALIGN_HEALTH_OUT}/grpc/health/v1/health.pb.cc
  ${RADALIGN_HEALTH_OUT}/grpc/health/v1/health.pb.h
  ${RADALIGN_HEALTH_OUT}/grpc/health/v1/health.grpc.pb.cc
  ${RADALIGN_HEALTH_OUT}/grpc/health/v1/health.grpc.pb.h)
add_custom_command(
  OUTPUT ${RADALIGN_HEALTH_SRCS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${RADALIGN_HEALTH_OUT}
  COMMAND protobuf::protoc -I ${RADALIGN_GRPC_PROTO_DIR}
          --cpp_out=${RADALIGN_HEALTH_OUT} --grpc_out=${RADALIGN_HEALTH_OUT}
          --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
          grpc/health/v1/health.proto
  DEPENDS ${RADALIGN_GRPC_PROTO_DIR}/grpc/health/v1/health.proto
  COMMENT "Generating grpc.health.v1 stubs"
  VERBATIM)
add_library(radalign_health_grpc STATIC ${RADALIGN_HEALTH_SRCS})
add_library(radalign::health_grpc ALIAS radalign_health_grpc)
target_link_libraries(radalign_health_grpc PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(radalign_health_grpc PUBLIC ${RADALIGN_HEALTH_OUT})
target_compile_features(radalign_health_grpc PUBLIC cxx_std_20)

add_executable(radalign
  main.cc
  report.cc
  transport.cc
  grpc_transport.cc
  http_transport.cc
  security.cc)
# TLS for --http https:// (Boost.Asio SSL); Debian's libssl-dev.
find_package(OpenSSL REQUIRED)
target_link_libraries(radalign PRIVATE radalign::api radalign::grpc radalign::health_grpc
                                       Boost::headers Threads::Threads OpenSSL::SSL
                                       radalign::warnings)
target_compile_definitions(radalign PRIVATE RADALIGN_VERSION="${PROJECT_VERSION}")
