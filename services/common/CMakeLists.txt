add_library(behact_common
  child_process.cc
  cli.cc
  config.cc
  log.cc
  process.cc
  prometheus.cc
  cell_config.cc
  rotation.cc
  secrets.cc
  status.cc
  voxel_grid.cc
)
target_include_directories(behact_common PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(behact_common PRIVATE BEHACT_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(behact_common
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json CLI11::CLI11
  PRIVATE spdlog::spdlog)

behact_test(common_test
  SOURCES status_test.cc voxel_grid_test.cc rotation_test.cc config_test.cc log_test.cc process_test.cc prometheus_test.cc child_process_test.cc
  LIBS behact_common nlohmann_json::nlohmann_json)

# gRPC credentials (TLS, mutual TLS, the shared bearer token) for every service and client.
add_library(behact_grpc_security grpc_security.cc)
target_link_libraries(behact_grpc_security PUBLIC behact_common PRIVATE gRPC::grpc++ CLI11::CLI11)

behact_test(grpc_security_test
  SOURCES grpc_security_test.cc
  LIBS behact_grpc_security behact_health_proto gRPC::grpc++)

# The PostgreSQL client (libpq connections, error mapping, versioned migrations) of every store
# that keeps its state in PostgreSQL.
add_library(behact_postgres postgres.cc)
target_link_libraries(behact_postgres PUBLIC behact_common PRIVATE PostgreSQL::PostgreSQL)
