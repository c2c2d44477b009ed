#include "services/kinematics/ik_solver.h"

#include <random>

#include <gtest/gtest.h>

#include "services/common/config.h"

namespace behact {
namespace {

class IkSolverTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto m = ArmModel::FromUrdfFile(ResolveProjectPath("models/ur5e_suction.urdf"), "base_link", "tool_tip");
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    model_ = std::make_unique<ArmModel>(std::move(m).value());
  }

  JointVector RandomWithinLimits(std::mt19937_64& rng) const {
    JointVector q;
    for (int i = 0; i < kArmDof; ++i) {
      std::uniform_real_distribution<double> u(model_->joints()[i].lower_rad, model_->joints()[i].upper_rad);
      q[i] = u(rng);
    }
    return q;
  }

  std::unique_ptr<ArmModel> model_;
};

// The foundation's quality bar: 10,000 random reachable tool poses, IK from a different
// random seed, >= 99.9% success, < 0.1 mm and < 0.05 degrees.
TEST_F(IkSolverTest, RoundTripOnTenThousandRandomPoses) {
  IkSolver solver(model_.get());
  std::mt19937_64 rng(2024);
  constexpr int kTrials = 10000;
  int successes = 0;
  double worst_pos = 0, worst_rot = 0;
  for (int t = 0; t < kTrials; ++t) {
    const JointVector q_true = RandomWithinLimits(rng);
    const JointVector seed = RandomWithinLimits(rng);
    const Eigen::Isometry3d target = model_->ForwardKinematics(q_true);
    auto r = solver.Solve(target, seed);
    if (!r.ok()) continue;
    ASSERT_TRUE(model_->WithinLimits(r->q));
    double pos, rot;
    PoseError(target, model_->ForwardKinematics(r->q), &pos, &rot);
    worst_pos = std::max(worst_pos, pos);
    worst_rot = std::max(worst_rot, rot);
    if (pos < 1e-4 && rot < 0.05 * M_PI / 180.0) ++successes;
  }
  const double rate = static_cast<double>(successes) / kTrials;
  std::printf("ik_round_trip success=%.4f worst_position_mm=%.6f worst_orientation_deg=%.6f\n", rate, worst_pos * 1e3,
              worst_rot * 180.0 / M_PI);
  EXPECT_GE(rate, 0.999);
  EXPECT_LT(worst_pos, 1e-4);
  EXPECT_LT(worst_rot, 0.05 * M_PI / 180.0);
}

TEST_F(IkSolverTest, UnreachablePoseIsNotFoundWithTheClosestError) {
  IkSolver solver(model_.get(), IkOptions{.max_attempts = 5});
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(2.0, 0, 0.2);
  auto r = solver.Solve(far, JointVector::Zero());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_NE(r.status().message().find("closest"), std::string::npos);
}

TEST_F(IkSolverTest, NonFiniteTargetIsInvalid) {
  IkSolver solver(model_.get());
  Eigen::Isometry3d bad = Eigen::Isometry3d::Identity();
  bad.translation().x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(solver.Solve(bad, JointVector::Zero()).status().code(), StatusCode::kInvalidArgument);
}

TEST_F(IkSolverTest, NearestOfSeveralSolutionsStaysCloseToTheSeed) {
  JointVector home;
  home << 0.0, -1.4, 1.6, -1.77, -1.57, 0.0;
  const Eigen::Isometry3d target = model_->ForwardKinematics(home);
  JointVector near = home;
  near[0] += 0.05;
  IkSolver solver(model_.get(), IkOptions{.solutions_to_compare = 8});
  auto r = solver.Solve(target, near);
  ASSERT_TRUE(r.ok());
  EXPECT_LT((r->q - home).norm(), 1e-3);
}

TEST_F(IkSolverTest, DeterministicForAFixedSeed) {
  IkSolver solver(model_.get());
  std::mt19937_64 rng(5);
  const Eigen::Isometry3d target = model_->ForwardKinematics(RandomWithinLimits(rng));
  const JointVector seed = RandomWithinLimits(rng);
  auto a = solver.Solve(target, seed);
  auto b = solver.Solve(target, seed);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->q, b->q);
}

}  // namespace
}  // namespace behact
