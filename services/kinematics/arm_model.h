#pragma once
/// A serial arm read from a URDF (via urdfdom): the revolute chain from a base link to
/// a tool link, with link inertias and collision shapes, and its forward kinematics.
///
/// Frames: everything is expressed in the base link's frame. Poses are T_base_<frame>.
/// Thread safety: an ArmModel is immutable after loading; all methods are const and
/// may be called from any number of threads.

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "services/common/status.h"

namespace behact {

inline constexpr int kArmDof = 6;
using JointVector = Eigen::Matrix<double, kArmDof, 1>;
using Jacobian = Eigen::Matrix<double, 6, kArmDof>;

struct CollisionShape {
  enum class Type { kCylinder, kBox, kSphere };
  Type type = Type::kSphere;
  /// Shape frame in its link's frame; a cylinder's axis is the shape frame's z axis.
  Eigen::Isometry3d T_link_shape = Eigen::Isometry3d::Identity();
  /// Cylinder: (radius, length, 0); box: full sizes (x, y, z); sphere: (radius, 0, 0). Metres.
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();
};

/// A rigid body of the chain, with fixed child links (e.g. the tool) merged in.
struct LinkInfo {
  std::string name;
  double mass_kg = 0.0;
  /// Centre of mass in the link frame, metres.
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();
  /// Inertia about the centre of mass, in the link frame's axes, kg m^2.
  Eigen::Matrix3d inertia_kgm2 = Eigen::Matrix3d::Zero();
  std::vector<CollisionShape> collision;
};

struct JointInfo {
  std::string name;
  /// Joint frame in the parent link frame at q = 0.
  Eigen::Isometry3d T_parent_joint = Eigen::Isometry3d::Identity();
  /// Unit rotation axis in the joint frame.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double lower_rad = -M_PI;
  double upper_rad = M_PI;
  double velocity_limit_rad_s = M_PI;
  double effort_limit_nm = 100.0;
  double damping_nms = 0.0;
};

class ArmModel {
 public:
  /// Loads the chain base_link -> tool_link. NOT_FOUND for a missing file,
  /// INVALID_ARGUMENT for malformed XML, missing links, or a chain that is not
  /// exactly 6 revolute joints; the message starts with the file name.
  static StatusOr<ArmModel> FromUrdfFile(const std::string& path, const std::string& base_link,
                                         const std::string& tool_link);
  static StatusOr<ArmModel> FromUrdfString(const std::string& xml, const std::string& source,
                                           const std::string& base_link, const std::string& tool_link);

  const std::string& name() const { return name_; }
  const std::vector<JointInfo>& joints() const { return joints_; }
  /// links()[0] is the base; links()[i + 1] is moved by joints()[i].
  const std::vector<LinkInfo>& links() const { return links_; }
  std::vector<std::string> joint_names() const;
  /// Fixed transform from the last moving link to the tool frame.
  const Eigen::Isometry3d& T_flange_tool() const { return T_flange_tool_; }

  JointVector lower_limits() const;
  JointVector upper_limits() const;
  bool WithinLimits(const JointVector& q, double tolerance_rad = 1e-9) const;

  /// Tool pose T_base_tool at joint positions q (radians).
  Eigen::Isometry3d ForwardKinematics(const JointVector& q) const;
  /// Pose of every link frame (links().size() entries, base first) and the tool.
  void LinkPoses(const JointVector& q, std::vector<Eigen::Isometry3d>* link_poses,
                 Eigen::Isometry3d* T_base_tool = nullptr) const;
  /// Geometric Jacobian of the tool frame in the base frame: rows (v; w).
  Jacobian ToolJacobian(const JointVector& q, Eigen::Isometry3d* T_base_tool = nullptr) const;

 private:
  std::string name_;
  std::vector<JointInfo> joints_;
  std::vector<LinkInfo> links_;
  Eigen::Isometry3d T_flange_tool_ = Eigen::Isometry3d::Identity();
};

}  // namespace behact
