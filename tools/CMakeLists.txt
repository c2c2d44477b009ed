# The `behact` command-line tool: subcommands that compose the services (plan, train, up, eval,
# report, record-demos, expert-eval, probe, reload-actor). tools/ may depend on any library of the project;
# nothing depends on tools/.
add_library(behact_tools
  episodes.cc
  eval_cli.cc
  eval_report.cc
  plan_cli.cc
  probe.cc
  reload_cli.cc
  report_cli.cc
  soak_cli.cc
  train_cli.cc
  up_cli.cc
)
target_link_libraries(behact_tools
  PUBLIC behact_common nlohmann_json::nlohmann_json
  PRIVATE behact_grpc_security behact_brain behact_actor_training behact_sim behact_demos behact_charts behact_wire behact_dds_runtime
          behact_sim_proto behact_bridge_proto behact_health_proto behact_actor_proto
          behact_httplib SQLite::SQLite3 gRPC::grpc++ ${OpenCV_LIBS})

add_executable(behact main.cc)
target_link_libraries(behact PRIVATE behact_tools)

behact_test(tools_test
  SOURCES eval_report_test.cc report_cli_test.cc plan_cli_test.cc
  LIBS behact_tools ${OpenCV_LIBS})

# `behact eval` as a process over the real stack (the expert acting); skips until the services are built.
behact_test(tools_eval_test
  SOURCES eval_cli_test.cc
  LIBS nlohmann_json::nlohmann_json
  LABELS e2e
  TIMEOUT 300)
# Its supervised and teaching cases run as an entry of their own, so that each entry stays short.
set(behact_eval_loop_cases "EvalCli.SupervisedByTheExpert*:EvalCli.TeachingABehavior*")
add_test(NAME tools_eval_training_loop_test COMMAND tools_eval_test --gtest_filter=${behact_eval_loop_cases}
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set(behact_eval_env "BEHACT_ROOT=${CMAKE_SOURCE_DIR};BEHACT_BIN=${CMAKE_BINARY_DIR}/bin;OPENBLAS_NUM_THREADS=1")
set_tests_properties(tools_eval_training_loop_test PROPERTIES TIMEOUT 300 LABELS e2e ENVIRONMENT "${behact_eval_env}")
set_tests_properties(tools_eval_test PROPERTIES
  ENVIRONMENT "${behact_eval_env};GTEST_FILTER=-${behact_eval_loop_cases}")
