add_library(behact_kinematics arm_model.cc ik_solver.cc)
target_link_libraries(behact_kinematics
  PUBLIC behact_common Eigen3::Eigen
  PRIVATE behact_urdfdom)

behact_test(kinematics_test
  SOURCES arm_model_test.cc ik_solver_test.cc
  LIBS behact_kinematics)

behact_benchmark(bench_kinematics SOURCES kinematics_benchmark.cc LIBS behact_kinematics)
