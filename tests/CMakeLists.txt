# Cross-process tests: the whole stack through `behact up`. They skip until every
# service binary is built.
behact_test(stack_e2e_test
  SOURCES stack_e2e_test.cc
  LIBS behact_common behact_httplib nlohmann_json::nlohmann_json
  LABELS e2e
  TIMEOUT 900)

# The fleet: PostgreSQL, one brain, two actor replicas, two simulated cells and two gateways; a
# gateway and an actor replica killed mid-run.
behact_test(fleet_test
  SOURCES fleet_test.cc
  LIBS behact_common behact_httplib nlohmann_json::nlohmann_json
  LABELS e2e
  TIMEOUT 300)

# One episode of every seen variation with the shipped model: the Table I subset that guards the seen bar.
add_test(NAME table1_seen_subset COMMAND bash ${CMAKE_SOURCE_DIR}/tests/table1_subset.sh)
set_tests_properties(table1_seen_subset PROPERTIES
  LABELS "e2e;table1" TIMEOUT 600 SKIP_RETURN_CODE 77
  ENVIRONMENT "BEHACT_ROOT=${CMAKE_SOURCE_DIR};BEHACT_BIN=${CMAKE_BINARY_DIR}/bin")

# The simulator's DDS driver and the bridge's DDS client on a configured ROS 2 interface.
behact_test(sim_bridge_dds_test SOURCES sim_bridge_dds_test.cc LIBS behact_sim behact_bridge)

# ROS 2 interoperability checked by Foxglove's libraries in Node (tests/node, installed by
# scripts/test with `npm ci`); both skip when node or those packages are missing.
# A payload of every ROS 2 type as Cyclone puts it on the wire, decoded by @foxglove/rosmsg2-serialization.
behact_test(ros2_payload_decode_test
  SOURCES ros2_payload_decode_test.cc
  LIBS behact_bridge behact_mcap behact_dds_runtime nlohmann_json::nlohmann_json
  TIMEOUT 120)
# A recording of one job through behact-sim and behact-bridge, read by @mcap/core.
behact_test(mcap_recording_test
  SOURCES mcap_recording_test.cc
  LIBS behact_common behact_bridge_proto gRPC::grpc++ nlohmann_json::nlohmann_json
  TIMEOUT 120)
add_dependencies(mcap_recording_test behact-sim behact-bridge)
