# The service (server/service): adapters, router, error mapping, settings and metrics without a
# socket, and one in-process server on free ports.
radalign_add_test(service_test service_test.cc)
target_link_libraries(service_test PRIVATE radalign::service)
radalign_add_test(server_test server_test.cc)
target_link_libraries(server_test PRIVATE radalign::service)
radalign_add_test(security_test security_test.cc)
target_link_libraries(security_test PRIVATE radalign::service)
