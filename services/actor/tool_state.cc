#include "services/actor/tool_state.h"

#include <cmath>
#include <string>

#include "services/common/config.h"
#include "services/kinematics/arm_model.h"

namespace behact::actor {

StatusOr<std::unique_ptr<ToolStateEncoder>> ToolStateEncoder::Create(const CellConfig& cell, bool tool_state) {
  std::unique_ptr<ArmModel> arm;
  if (tool_state) {
    BEHACT_ASSIGN_OR_RETURN(ArmModel model,
                            ArmModel::FromUrdfFile(ResolveProjectPath(cell.urdf_path), cell.base_link, cell.tool_link));
    arm = std::make_unique<ArmModel>(std::move(model));
  }
  return std::unique_ptr<ToolStateEncoder>(new ToolStateEncoder(cell.bounds, std::move(arm)));
}

ToolStateEncoder::ToolStateEncoder(const SceneBounds& bounds, std::unique_ptr<ArmModel> arm)
    : bounds_(bounds), arm_(std::move(arm)) {}

ToolStateEncoder::~ToolStateEncoder() = default;

StatusOr<Eigen::Isometry3d> ToolStateEncoder::ToolPose(const Observation& obs) const {
  if (!arm_) return Eigen::Isometry3d::Identity();
  if (obs.joint_positions_rad.size() != size_t(kArmDof)) {
    return InvalidArgumentError("observation has " + std::to_string(obs.joint_positions_rad.size()) +
                                " joint positions; this actor reads the tool pose from the arm's " +
                                std::to_string(kArmDof) + " joint positions");
  }
  JointVector q;
  for (int i = 0; i < kArmDof; ++i) {
    q[i] = obs.joint_positions_rad[size_t(i)];
    if (!std::isfinite(q[i]))
      return InvalidArgumentError("observation joint position " + std::to_string(i) + " is not finite");
  }
  return arm_->ForwardKinematics(q);
}

void ToolStateEncoder::Features(bool suction_on, const Eigen::Isometry3d& T_base_tool, float* out) const {
  out[0] = suction_on ? 1.f : 0.f;
  if (!arm_) return;
  const Eigen::Vector3d p = T_base_tool.translation();
  const Eigen::Vector3d lo = bounds_.min_m, ext = bounds_.extent_m();
  for (int a = 0; a < 3; ++a) out[1 + a] = float(2.0 * (p[a] - lo[a]) / ext[a] - 1.0);
  const Eigen::Matrix3d R = T_base_tool.linear();
  for (int c = 0; c < 2; ++c)
    for (int r = 0; r < 3; ++r) out[4 + 3 * c + r] = float(R(r, c));
}

}  // namespace behact::actor
