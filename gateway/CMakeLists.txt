# The HTTP gateway: REST API, job orchestration, job store, metrics, web client, corrections.
add_library(behact_gateway
  camera_png.cc
  clients.cc
  command_request.cc
  http_api.cc
  job.cc
  job_run.cc
  job_store.cc
  metrics.cc
  orchestrator.cc
)
target_link_libraries(behact_gateway
  PUBLIC behact_common nlohmann_json::nlohmann_json
  PRIVATE behact_demos behact_wire behact_brain_proto behact_actor_proto behact_bridge_proto behact_sim_proto behact_health_proto
          behact_httplib gRPC::grpc++ SQLite::SQLite3 ${OpenCV_LIBS})

add_executable(behact-gateway gateway_main.cc)
target_link_libraries(behact-gateway PRIVATE behact_gateway behact_common)

# In-process fakes of the four services, for tests and the benchmark.
add_library(behact_gateway_fakes INTERFACE)
target_link_libraries(behact_gateway_fakes INTERFACE
  behact_brain_proto behact_actor_proto behact_bridge_proto behact_sim_proto gRPC::grpc++)

behact_test(gateway_test
  SOURCES gateway_test.cc job_store_test.cc
  LIBS behact_gateway behact_gateway_fakes behact_httplib)

behact_test(gateway_web_client_test
  SOURCES web_client_test.cc
  LIBS behact_gateway behact_gateway_fakes behact_common
  TIMEOUT 240)

behact_benchmark(bench_gateway
  SOURCES gateway_benchmark.cc
  LIBS behact_gateway behact_gateway_fakes behact_httplib)
