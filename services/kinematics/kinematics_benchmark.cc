// Forward and inverse kinematics of the shipped arm. IK targets come from random joint
// vectors within the limits; each solve starts from another random vector.
#include <random>

#include <benchmark/benchmark.h>

#include "services/common/config.h"
#include "services/kinematics/ik_solver.h"

namespace behact {
namespace {

const ArmModel& Model() {
  static const ArmModel* model = [] {
    auto m = ArmModel::FromUrdfFile(ResolveProjectPath("models/ur5e_suction.urdf"), "base_link", "tool_tip");
    if (!m.ok()) {
      std::fprintf(stderr, "%s\n", m.status().ToString().c_str());
      std::exit(1);
    }
    return new ArmModel(std::move(m).value());
  }();
  return *model;
}

std::vector<JointVector> RandomJoints(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<JointVector> out(n);
  for (auto& q : out) {
    for (int i = 0; i < kArmDof; ++i) {
      std::uniform_real_distribution<double> u(Model().joints()[i].lower_rad, Model().joints()[i].upper_rad);
      q[i] = u(rng);
    }
  }
  return out;
}

void BM_ForwardKinematics(benchmark::State& state) {
  const auto qs = RandomJoints(1024, 1);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(Model().ForwardKinematics(qs[i++ & 1023]));
  }
}
BENCHMARK(BM_ForwardKinematics);

void BM_InverseKinematicsRandomSeed(benchmark::State& state) {
  const auto targets = RandomJoints(1024, 2);
  const auto seeds = RandomJoints(1024, 3);
  IkSolver solver(&Model());
  size_t i = 0, failures = 0;
  for (auto _ : state) {
    const size_t k = i++ & 1023;
    auto r = solver.Solve(Model().ForwardKinematics(targets[k]), seeds[k]);
    if (!r.ok()) ++failures;
    benchmark::DoNotOptimize(r);
  }
  state.counters["failures"] = static_cast<double>(failures);
}
BENCHMARK(BM_InverseKinematicsRandomSeed)->Unit(benchmark::kMicrosecond);

// The bridge's common case: the seed is the arm's current configuration, near the answer.
void BM_InverseKinematicsNearSeed(benchmark::State& state) {
  const auto targets = RandomJoints(1024, 4);
  IkSolver solver(&Model());
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0.0, 0.1);
  std::vector<JointVector> seeds(1024);
  for (size_t k = 0; k < seeds.size(); ++k) {
    for (int j = 0; j < kArmDof; ++j) seeds[k][j] = targets[k][j] + n(rng);
  }
  size_t i = 0;
  for (auto _ : state) {
    const size_t k = i++ & 1023;
    benchmark::DoNotOptimize(solver.Solve(Model().ForwardKinematics(targets[k]), seeds[k]));
  }
}
BENCHMARK(BM_InverseKinematicsNearSeed)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace behact

BENCHMARK_MAIN();
