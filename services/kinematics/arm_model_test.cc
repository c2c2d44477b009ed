#include "services/kinematics/arm_model.h"

#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "services/common/config.h"

namespace behact {
namespace {

std::string UrdfPath() { return ResolveProjectPath("models/ur5e_suction.urdf"); }

// The published UR5e DH table, as an independent check of the URDF and of the FK.
Eigen::Isometry3d DhForwardKinematics(const JointVector& q) {
  const double a[6] = {0, -0.425, -0.3922, 0, 0, 0};
  const double d[6] = {0.1625, 0, 0, 0.1333, 0.0997, 0.0996};
  const double alpha[6] = {M_PI / 2, 0, 0, M_PI / 2, -M_PI / 2, 0};
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 6; ++i) {
    T = T * Eigen::AngleAxisd(q[i], Eigen::Vector3d::UnitZ()) * Eigen::Translation3d(0, 0, d[i]) *
        Eigen::Translation3d(a[i], 0, 0) * Eigen::AngleAxisd(alpha[i], Eigen::Vector3d::UnitX());
  }
  return T * Eigen::Translation3d(0, 0, 0.12);
}

TEST(ArmModelTest, LoadsTheShippedArm) {
  auto model = ArmModel::FromUrdfFile(UrdfPath(), "base_link", "tool_tip");
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  EXPECT_EQ(model->joints().size(), 6u);
  EXPECT_EQ(model->links().size(), 7u);
  EXPECT_EQ(model->joint_names().front(), "shoulder_pan_joint");
  EXPECT_NEAR(model->joints()[2].upper_rad, M_PI, 1e-9);
  // The suction tool's mass is merged into the last body.
  EXPECT_NEAR(model->links().back().mass_kg, 0.365 + 0.25, 1e-9);
  EXPECT_FALSE(model->links().back().collision.empty());
}

TEST(ArmModelTest, ForwardKinematicsMatchesThePublishedDhTable) {
  auto model = ArmModel::FromUrdfFile(UrdfPath(), "base_link", "tool_tip");
  ASSERT_TRUE(model.ok());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  for (int i = 0; i < 200; ++i) {
    JointVector q;
    for (int j = 0; j < 6; ++j) q[j] = u(rng);
    const Eigen::Isometry3d fk = model->ForwardKinematics(q);
    const Eigen::Isometry3d dh = DhForwardKinematics(q);
    EXPECT_LT((fk.translation() - dh.translation()).norm(), 1e-9);
    EXPECT_TRUE(fk.linear().isApprox(dh.linear(), 1e-9));
  }
  // At zero the UR arm is stretched out along -x: reach 0.425 + 0.3922.
  const Eigen::Isometry3d zero = model->ForwardKinematics(JointVector::Zero());
  EXPECT_NEAR(zero.translation().x(), -0.8172, 1e-9);
}

TEST(ArmModelTest, JacobianMatchesFiniteDifferences) {
  auto model = ArmModel::FromUrdfFile(UrdfPath(), "base_link", "tool_tip");
  ASSERT_TRUE(model.ok());
  JointVector q;
  q << 0.3, -1.2, 1.5, -1.9, -1.57, 0.4;
  const Jacobian J = model->ToolJacobian(q);
  const double h = 1e-7;
  for (int i = 0; i < 6; ++i) {
    JointVector qp = q;
    qp[i] += h;
    const Eigen::Vector3d dp =
        (model->ForwardKinematics(qp).translation() - model->ForwardKinematics(q).translation()) / h;
    EXPECT_LT((dp - J.block<3, 1>(0, i)).norm(), 1e-5);
  }
}

TEST(ArmModelTest, MissingFileIsNotFoundAndNamesTheFile) {
  auto model = ArmModel::FromUrdfFile("/nonexistent/arm.urdf", "base_link", "tool_tip");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), StatusCode::kNotFound);
  EXPECT_NE(model.status().message().find("/nonexistent/arm.urdf"), std::string::npos);
}

TEST(ArmModelTest, MalformedUrdfIsOneClearError) {
  auto model = ArmModel::FromUrdfString("<robot name='x'><link name='a'></robot>", "bad.urdf", "a", "b");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(model.status().message().rfind("bad.urdf: malformed URDF", 0), 0u) << model.status().message();
}

TEST(ArmModelTest, WrongLinksAreRejected) {
  auto model = ArmModel::FromUrdfFile(UrdfPath(), "base_link", "no_such_link");
  ASSERT_FALSE(model.ok());
  EXPECT_NE(model.status().message().find("no_such_link"), std::string::npos);
  // A chain that is too short.
  auto short_chain = ArmModel::FromUrdfFile(UrdfPath(), "base_link", "forearm_link");
  ASSERT_FALSE(short_chain.ok());
  EXPECT_NE(short_chain.status().message().find("expected 6 revolute joints"), std::string::npos);
}

}  // namespace
}  // namespace behact
