# google.rpc.Status and BadRequest, for the structured error details of both transports, and
# google.rpc.Code, which the tests hold the code names to. Debian ships the .proto files in
# golang-github-gogo-googleapis-dev.
find_path(RADALIGN_GOOGLEAPIS_DIR google/rpc/error_details.proto
          PATHS /usr/share/gocode/src/github.com/gogo/googleapis
          DOC "Directory holding google/rpc/*.proto (golang-github-gogo-googleapis-dev)"
          REQUIRED)
# protobuf_generate would place the outputs relative to this directory, so call protoc directly.
set(_rpc_out ${CMAKE_CURRENT_BINARY_DIR}/googleapis)
set(_rpc_sources)
foreach(_name status error_details code)
  list(APPEND _rpc_sources ${_rpc_out}/google/rpc/${_name}.pb.cc ${_rpc_out}/google/rpc/${_name}.pb.h)
endforeach()
add_custom_command(
  OUTPUT ${_rpc_sources}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_rpc_out}
  COMMAND protobuf::protoc --cpp_out=${_rpc_out} -I${RADALIGN_GOOGLEAPIS_DIR}
          -I${Protobuf_INCLUDE_DIRS} google/rpc/status.proto google/rpc/error_details.proto
          google/rpc/code.proto
  DEPENDS ${RADALIGN_GOOGLEAPIS_DIR}/google/rpc/status.proto
          ${RADALIGN_GOOGLEAPIS_DIR}/google/rpc/error_details.proto
          ${RADALIGN_GOOGLEAPIS_DIR}/google/rpc/code.proto protobuf::protoc
  COMMENT "protoc: google/rpc/status.proto, error_details.proto, code.proto"
  VERBATIM)
add_library(radalign_rpc_status STATIC ${_rpc_sources})
add_library(radalign::rpc_status ALIAS radalign_rpc_status)
target_link_libraries(radalign_rpc_status PUBLIC protobuf::libprotobuf)
target_include_directories(radalign_rpc_status PUBLIC ${_rpc_out})

# The service: the gRPC and HTTP adapters over the API layer, the worker pool, metrics and the
# server's settings. A library, so that the tests link the adapters without a process.
# TLS for the HTTP listener (Boost.Asio SSL) and the bearer tokens' digests; Debian's libssl-dev.
find_package(OpenSSL REQUIRED)

add_library(radalign_service
  service/auth.cc
  service/admission.cc
  service/call.cc
  service/error_mapping.cc
  service/grpc_service.cc
  service/grpc_timeout.cc
  service/handlers.cc
  service/http_acceptor.cc
  service/http_router.cc
  service/http_server.cc
  service/metrics.cc
  service/routes.cc
  service/options.cc
  service/request_log.cc
  service/server.cc
  service/tls.cc
  service/worker_pool.cc)
add_library(radalign::service ALIAS radalign_service)
target_include_directories(radalign_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(radalign_service PUBLIC cxx_std_20)
target_link_libraries(radalign_service
  PUBLIC radalign::api radalign::grpc radalign::rpc_status gRPC::grpc++ gRPC::grpc++_reflection
         prometheus-cpp::core Boost::headers Threads::Threads OpenSSL::SSL OpenSSL::Crypto
  PRIVATE radalign::warnings)

add_executable(radalign-server main.cc)
target_link_libraries(radalign-server PRIVATE radalign::service radalign::warnings)
target_compile_definitions(radalign-server PRIVATE RADALIGN_VERSION="${PROJECT_VERSION}")
