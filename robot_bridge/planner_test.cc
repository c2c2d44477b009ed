// Collision checking, OMPL planning around the table and time parameterisation.
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include "robot_bridge/collision_checker.h"
#include "robot_bridge/motion_planner.h"
#include "robot_bridge/trajectory.h"
#include "services/common/cell_config.h"
#include "services/kinematics/ik_solver.h"

namespace behact::bridge {
namespace {

class PlannerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto cell = LoadCellConfig(DefaultCellConfigPath());
    ASSERT_TRUE(cell.ok()) << cell.status().ToString();
    cell_ = *cell;
    auto model = ArmModel::FromUrdfFile(cell_.urdf_path, cell_.base_link, cell_.tool_link);
    ASSERT_TRUE(model.ok()) << model.status().ToString();
    model_ = std::make_unique<ArmModel>(std::move(*model));
    CollisionOptions o;
    o.table_height_m = cell_.table_height_m;
    checker_ = std::make_unique<CollisionChecker>(model_.get(), o);
  }

  // A collision-free IK solution for a top-down tool pose (tool z pointing at the table)
  // at p, elbow up (seeds on the elbow-up branch).
  JointVector TopDown(const Eigen::Vector3d& p) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
    T.translation() = p;
    IkSolver ik(model_.get());
    for (double q2 : {-1.0, -1.5, -0.5, -2.0, -2.5}) {
      for (double q3 : {1.5, -1.5, 2.5, -2.5}) {
        JointVector seed;
        seed << -M_PI / 2, q2, q3, -M_PI / 2, -M_PI / 2, 0;
        auto r = ik.Solve(T, seed);
        if (r.ok() && checker_->IsValid(r->q)) return r->q;
      }
    }
    ADD_FAILURE() << "no collision-free IK solution for " << p.transpose();
    return JointVector::Zero();
  }

  CellConfig cell_;
  std::unique_ptr<ArmModel> model_;
  std::unique_ptr<CollisionChecker> checker_;
};

TEST_F(PlannerTest, TopDownPosesInTheWorkspaceAreFree) {
  EXPECT_TRUE(checker_->IsValid(TopDown({0.0, -0.5, 0.2})));
  // The lowest voxel layer: the cup touches down, the tool body stays above the table.
  EXPECT_TRUE(checker_->IsValid(TopDown({0.2, -0.6, 0.006})));
}

TEST_F(PlannerTest, LinksBelowTheTableAreInCollision) {
  // Tool pointing up at the bottom of the workspace puts the wrist under the table.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.0, -0.5, 0.01);
  IkSolver ik(model_.get());
  auto r = ik.Solve(T, JointVector::Zero());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  std::string reason;
  EXPECT_FALSE(checker_->IsValid(r->q, &reason));
  EXPECT_NE(reason.find("below the table"), std::string::npos) << reason;
}

TEST_F(PlannerTest, JointLimitsAndObstaclesAreChecked) {
  JointVector q = TopDown({0.0, -0.5, 0.2});
  JointVector bad = q;
  bad[2] = 3.5;  // the elbow is limited to +-pi
  std::string reason;
  EXPECT_FALSE(checker_->IsValid(bad, &reason));
  EXPECT_NE(reason.find("elbow_joint"), std::string::npos) << reason;

  CollisionOptions o;
  o.obstacles.push_back({"post", Eigen::Vector3d(0.0, -0.5, 0.15), Eigen::Vector3d(0.05, 0.05, 0.3)});
  CollisionChecker with_post(model_.get(), o);
  EXPECT_FALSE(with_post.IsValid(TopDown({0.0, -0.5, 0.25}), &reason));
  EXPECT_NE(reason.find("post"), std::string::npos) << reason;
  JointVector clear = TopDown({0.25, -0.5, 0.25});
  EXPECT_TRUE(with_post.IsValid(clear, &reason)) << reason;
}

TEST_F(PlannerTest, PlansAroundTheTableWhenTheStraightMotionCollides) {
  // Seeded search for two free states whose straight joint motion dips into the table.
  std::mt19937 rng(7);
  const JointVector lo = model_->lower_limits(), hi = model_->upper_limits();
  const auto sample = [&] {
    for (;;) {
      JointVector q;
      for (int j = 0; j < kArmDof; ++j) {
        const double l = std::max(lo[j], -M_PI), h = std::min(hi[j], M_PI);
        q[j] = std::uniform_real_distribution<double>(l, h)(rng);
      }
      if (checker_->IsValid(q)) return q;
    }
  };
  JointVector a, b;
  for (int tries = 0;; ++tries) {
    ASSERT_LT(tries, 10000);
    a = sample();
    b = sample();
    if (!checker_->IsSegmentValid(a, b, 0.01)) break;
  }
  MotionPlanner planner(checker_.get());
  auto plan = planner.Plan(a, b);
  ASSERT_TRUE(plan.ok()) << plan.status().ToString();
  EXPECT_FALSE(plan->direct);
  EXPECT_EQ(plan->planner, "RRTConnect");
  ASSERT_GE(plan->waypoints.size(), 3u);
  EXPECT_TRUE(plan->waypoints.front().isApprox(a));
  EXPECT_TRUE(plan->waypoints.back().isApprox(b));
  for (size_t i = 0; i + 1 < plan->waypoints.size(); ++i) {
    std::string reason;
    EXPECT_TRUE(checker_->IsSegmentValid(plan->waypoints[i], plan->waypoints[i + 1], 0.005, &reason)) << reason;
  }
}

TEST_F(PlannerTest, DirectMotionIsUsedWhenFree) {
  MotionPlanner planner(checker_.get());
  auto plan = planner.Plan(TopDown({0.0, -0.5, 0.2}), TopDown({0.0, -0.5, 0.05}));
  ASSERT_TRUE(plan.ok()) << plan.status().ToString();
  EXPECT_TRUE(plan->direct);
  EXPECT_EQ(plan->waypoints.size(), 2u);
  // Other planners by name, forced through OMPL.
  for (const char* name : {"RRTConnect", "PRM", "KPIECE1"}) {
    auto p = planner.PlanWithOmpl(TopDown({-0.2, -0.4, 0.2}), TopDown({0.2, -0.6, 0.1}), name);
    ASSERT_TRUE(p.ok()) << name << ": " << p.status().ToString();
    EXPECT_EQ(p->planner, name);
  }
  EXPECT_EQ(planner.Plan(TopDown({0.0, -0.5, 0.2}), TopDown({0.1, -0.5, 0.2}), "NoSuchPlanner").status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(PlannerTest, AStartInsideTheMarginMayLeaveStraightAway) {
  // The cup 6 mm into the table: the tool body is inside the 5 mm margin.
  const JointVector low = TopDown({0.1, -0.5, 0.02});
  Eigen::Isometry3d T = model_->ForwardKinematics(low);
  T.translation().z() = -0.006;
  auto sunk = IkSolver(model_.get()).Solve(T, low);
  ASSERT_TRUE(sunk.ok()) << sunk.status().ToString();
  ASSERT_FALSE(checker_->IsValid(sunk->q));
  MotionPlanner planner(checker_.get());
  auto up = planner.Plan(sunk->q, TopDown({0.1, -0.5, 0.15}));
  ASSERT_TRUE(up.ok()) << up.status().ToString();
  EXPECT_TRUE(up->direct);
}

TEST_F(PlannerTest, CollidingGoalIsRefused) {
  Eigen::Isometry3d up = Eigen::Isometry3d::Identity();  // cup up at the bottom: wrist under the table
  up.translation() = Eigen::Vector3d(0.0, -0.5, 0.01);
  auto ik = IkSolver(model_.get()).Solve(up, JointVector::Zero());
  ASSERT_TRUE(ik.ok()) << ik.status().ToString();
  const JointVector goal = ik->q;
  ASSERT_FALSE(checker_->IsValid(goal));
  MotionPlanner planner(checker_.get());
  auto plan = planner.Plan(TopDown({0.0, -0.5, 0.2}), goal);
  EXPECT_EQ(plan.status().code(), StatusCode::kFailedPrecondition) << plan.status().ToString();
}

TEST(TrajectoryTest, RespectsLimitsAndPassesThroughWaypoints) {
  std::vector<JointVector> w(3);
  w[0] << 0, 0, 0, 0, 0, 0;
  w[1] << 1.0, -0.5, 0.2, 0, 0, 0.1;
  w[2] << 1.2, 0.5, 0.2, -2.0, 0, 0.1;
  TimingLimits limits;
  limits.max_velocity_rad_s = JointVector::Constant(1.5);
  limits.max_acceleration_rad_s2 = JointVector::Constant(3.0);
  limits.max_velocity_rad_s[3] = 0.8;
  auto traj = TimeParameterize(w, limits, 0.01);
  ASSERT_TRUE(traj.ok()) << traj.status().ToString();
  const auto& pts = traj->points;
  ASSERT_GT(pts.size(), 10u);
  EXPECT_TRUE(pts.back().position.isApprox(w[2]));
  EXPECT_TRUE(pts.back().velocity.isZero());
  int through = 0;
  JointVector prev_q = w[0];
  double prev_t = 0.0;
  for (const TrajectoryPoint& p : pts) {
    ASSERT_GT(p.time_from_start_s, prev_t);
    for (int j = 0; j < kArmDof; ++j) {
      EXPECT_LE(std::abs(p.velocity[j]), limits.max_velocity_rad_s[j] + 1e-9);
      EXPECT_LE(std::abs(p.acceleration[j]), limits.max_acceleration_rad_s2[j] + 1e-9);
      // The mean speed between samples respects the limit as well.
      EXPECT_LE(std::abs(p.position[j] - prev_q[j]) / (p.time_from_start_s - prev_t),
                limits.max_velocity_rad_s[j] + 1e-6);
    }
    if (p.position.isApprox(w[1], 1e-12) && p.velocity.isZero()) ++through;
    prev_q = p.position;
    prev_t = p.time_from_start_s;
  }
  EXPECT_EQ(through, 1);
  // Joint 3 moves 2 rad at <= 0.8 rad/s: the last segment takes at least 2.5 s.
  EXPECT_GT(traj->duration_s(), 2.5);
}

TEST(TrajectoryTest, RejectsBadInput) {
  TimingLimits limits;
  EXPECT_EQ(TimeParameterize({}, limits).status().code(), StatusCode::kInvalidArgument);
  limits.max_velocity_rad_s[0] = 0.0;
  EXPECT_EQ(TimeParameterize({JointVector::Zero(), JointVector::Ones()}, limits).status().code(),
            StatusCode::kInvalidArgument);
  // Already at the goal: one point at rest.
  auto t = TimeParameterize({JointVector::Ones(), JointVector::Ones()}, TimingLimits{});
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->points.size(), 1u);
}

}  // namespace
}  // namespace behact::bridge
