# The robot bridge: gRPC RobotBridge service driving an arm over Cyclone DDS, with OMPL
# motion planning. Meets the simulator only over DDS (never links sim code).
add_library(behact_bridge
  arm_executor.cc
  bridge.cc
  bridge_service.cc
  cell_obstacles.cc
  collision_checker.cc
  dds_arm_client.cc
  motion_planner.cc
  recorder.cc
  trajectory.cc
)
target_link_libraries(behact_bridge
  PUBLIC behact_common behact_kinematics behact_bridge_proto behact_dds_runtime gRPC::grpc++
  PRIVATE behact_wire behact_ompl behact_mcap behact_urdfdom nlohmann_json::nlohmann_json)

add_executable(behact-bridge main.cc)
target_link_libraries(behact-bridge PRIVATE behact_bridge behact_grpc_security)

# A fake arm on DDS for the tests and the benchmark (a mock of the part next to us).
add_library(behact_bridge_fake_arm testing/fake_arm.cc)
target_link_libraries(behact_bridge_fake_arm PUBLIC behact_bridge behact_dds_runtime)

behact_test(bridge_planner_test SOURCES planner_test.cc LIBS behact_bridge)
behact_test(bridge_test SOURCES bridge_test.cc LIBS behact_bridge behact_bridge_fake_arm behact_wire)
behact_test(bridge_recorder_test SOURCES recorder_test.cc LIBS behact_bridge)

behact_benchmark(bench_bridge SOURCES bench_bridge.cc LIBS behact_bridge behact_bridge_fake_arm)
behact_test(bridge_main_test SOURCES bridge_main_test.cc LIBS behact_common behact_bridge_proto gRPC::grpc++)
add_dependencies(bridge_main_test behact-bridge)
