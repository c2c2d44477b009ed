# The HTTP gateway: REST API, job orchestration, job store, metrics, web client, corrections.
# The event-driven HTTP/1.1 server under the REST API (Boost.Beast on Asio, OpenSSL for HTTPS).
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL 3 REQUIRED)
add_library(behact_http_server http_server.cc)
target_link_libraries(behact_http_server
  PUBLIC behact_common
  PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto nlohmann_json::nlohmann_json Threads::Threads)

behact_test(http_server_test
  SOURCES http_server_test.cc
  LIBS behact_http_server behact_httplib OpenSSL::SSL OpenSSL::Crypto)

add_library(behact_gateway
  camera_png.cc
  clients.cc
  command_request.cc
  http_api.cc
  job.cc
  job_run.cc
  job_store.cc
  job_store_pg.cc
  knowledge_request.cc
  metrics.cc
  orchestrator.cc
  request_policy.cc
)
target_link_libraries(behact_gateway
  PUBLIC behact_common behact_grpc_security behact_http_server nlohmann_json::nlohmann_json
  PRIVATE behact_demos behact_postgres behact_wire behact_brain_proto behact_actor_proto behact_bridge_proto
          behact_sim_proto behact_health_proto gRPC::grpc++ SQLite::SQLite3 ${OpenCV_LIBS})

add_executable(behact-gateway gateway_main.cc)
target_link_libraries(behact-gateway PRIVATE behact_gateway behact_common)

# In-process fakes of the four services, for tests and the benchmark.
add_library(behact_gateway_fakes INTERFACE)
target_link_libraries(behact_gateway_fakes INTERFACE
  behact_brain_proto behact_actor_proto behact_bridge_proto behact_sim_proto gRPC::grpc++)

behact_test(gateway_test
  SOURCES gateway_test.cc job_store_test.cc
  LIBS behact_gateway behact_gateway_fakes behact_httplib)

# The job store's contract over SQLite and a private PostgreSQL server, and PostgreSQL's own cases.
behact_test(job_store_pg_test
  SOURCES job_store_pg_test.cc
  LIBS behact_gateway behact_postgres
  TIMEOUT 120)

behact_test(gateway_request_policy_test
  SOURCES request_policy_test.cc
  LIBS behact_gateway)

behact_test(gateway_main_test
  SOURCES gateway_main_test.cc
  LIBS behact_common behact_httplib)
add_dependencies(gateway_main_test behact-gateway)

behact_test(gateway_web_client_test
  SOURCES web_client_test.cc
  LIBS behact_gateway behact_gateway_fakes behact_common
  TIMEOUT 240)

behact_benchmark(bench_gateway
  SOURCES gateway_benchmark.cc
  LIBS behact_gateway behact_gateway_fakes behact_httplib)

behact_benchmark(bench_http_starvation
  SOURCES bench_http_starvation.cc
  LIBS behact_gateway behact_gateway_fakes)

# Two actor replicas behind the gateway's actor channel: each one's share of 16 callers' requests.
behact_benchmark(bench_fleet
  SOURCES bench_fleet.cc
  LIBS behact_gateway behact_actor_training behact_wire behact_httplib)
add_dependencies(bench_fleet behact-actor)

# The knowledge-base routes against the real brain (a child process on a SQLite file).
behact_test(gateway_knowledge_test
  SOURCES knowledge_test.cc
  LIBS behact_gateway behact_gateway_fakes behact_common behact_httplib
  TIMEOUT 60)
add_dependencies(gateway_knowledge_test behact-brain)
