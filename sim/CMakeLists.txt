# The simulated cell: Simbody arm, rigid-object layer, ray-cast RGB-D camera, task scenes,
# success checks and scripted expert; the DDS arm driver and the SimControl service. It meets
# the bridge only over DDS and links nothing of the bridge's.
add_library(behact_sim
  world.cc tasks.cc scene.cc success.cc expert.cc renderer.cc arm_dynamics.cc sim_core.cc
  dds_driver.cc sim_service.cc)
target_link_libraries(behact_sim
  PUBLIC behact_common behact_kinematics behact_dds_runtime behact_sim_proto gRPC::grpc++ Eigen3::Eigen
  PRIVATE behact_simbody behact_wire nlohmann_json::nlohmann_json ${OpenCV_LIBS})

# Simbody 3.7's headers predate C++20's rewritten comparisons (ambiguous operator==).
set_source_files_properties(arm_dynamics.cc PROPERTIES COMPILE_OPTIONS "-std=c++17")

add_executable(behact-sim main.cc)
target_link_libraries(behact-sim PRIVATE behact_sim behact_grpc_security)

behact_test(sim_test
  SOURCES sim_test.cc sim_service_test.cc
  LIBS behact_sim)

behact_test(sim_dds_test
  SOURCES dds_driver_test.cc
  LIBS behact_sim)

add_executable(bench_sim bench_sim.cc)
target_link_libraries(bench_sim PRIVATE behact_sim)
