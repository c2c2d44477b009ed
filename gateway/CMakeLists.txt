# The HTTP gateway: REST API, job orchestration, persistence, web client and `behact up`.
add_library(behact_gateway
  camera_png.cc
  corrections.cc
  eval_report.cc
  http_api.cc
  job.cc
  job_store.cc
  metrics.cc
  orchestrator.cc
)
target_link_libraries(behact_gateway
  PUBLIC behact_common nlohmann_json::nlohmann_json
  PRIVATE behact_wire behact_brain_proto behact_actor_proto behact_bridge_proto behact_sim_proto behact_health_proto
          behact_httplib gRPC::grpc++ SQLite::SQLite3 ${OpenCV_LIBS})

add_executable(behact-gateway gateway_main.cc)
target_link_libraries(behact-gateway PRIVATE behact_gateway behact_common)

# In-process fakes of the four services, for tests and the benchmark.
add_library(behact_gateway_fakes INTERFACE)
target_link_libraries(behact_gateway_fakes INTERFACE
  behact_brain_proto behact_actor_proto behact_bridge_proto behact_sim_proto gRPC::grpc++)

behact_test(gateway_test
  SOURCES gateway_test.cc job_store_test.cc eval_report_test.cc
  LIBS behact_gateway behact_gateway_fakes behact_httplib)

# `behact up` (linked into the `behact` tool by services/cli).
add_library(behact_gateway_cli up_cli.cc)
target_link_libraries(behact_gateway_cli
  PUBLIC behact_common
  PRIVATE behact_health_proto behact_httplib gRPC::grpc++)

# `behact eval` (linked into the `behact` tool by services/cli): Table I through the whole stack.
add_library(behact_eval_cli eval_cli.cc)
target_link_libraries(behact_eval_cli
  PUBLIC behact_common
  PRIVATE behact_gateway behact_gateway_cli behact_sim_proto behact_bridge_proto behact_httplib gRPC::grpc++)

# `behact eval` as a process over the real stack (the expert acting); skips until the services are built.
behact_test(gateway_eval_cli_test
  SOURCES eval_cli_test.cc
  LIBS nlohmann_json::nlohmann_json
  LABELS e2e
  TIMEOUT 300)

behact_test(gateway_web_client_test
  SOURCES web_client_test.cc
  LIBS behact_gateway behact_gateway_fakes behact_common
  TIMEOUT 240)

behact_benchmark(bench_gateway
  SOURCES gateway_benchmark.cc
  LIBS behact_gateway behact_gateway_fakes behact_httplib)

# `behact report` (Table I and Fig. 3 from `behact eval` CSVs; linked into the `behact` tool).
add_library(behact_report_cli report_cli.cc)
target_link_libraries(behact_report_cli PUBLIC behact_common PRIVATE ${OpenCV_LIBS})
behact_test(gateway_report_cli_test
  SOURCES report_cli_test.cc
  LIBS behact_report_cli ${OpenCV_LIBS})
