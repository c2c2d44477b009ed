#pragma once
/// What the actor knows of the robot itself (proprioception), as network inputs.
///
/// Every preset sees the suction state. Presets with `tool_state` also see the tool's pose, from
/// the observation's joint positions through the forward kinematics of the cell's URDF: its
/// position normalised over the cell bounds and the first two columns of its rotation matrix
/// (a continuous rotation code). Behaviors such as "pull up", "move left", "drop down" or "rotate"
/// are relative to where the tool is; without its pose the network has to find the tool in the
/// voxel grid. Torch-free; used by training (with the augmentation applied to the pose) and by
/// inference.

#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "services/actor/actor_config.h"
#include "services/common/cell_config.h"
#include "services/common/status.h"
#include "services/common/types.h"

namespace behact {
class ArmModel;
}

namespace behact::actor {

class ToolStateEncoder {
 public:
  /// `tool_state` false: suction only (no URDF is read). True: loads the cell's URDF chain;
  /// its load error is returned as is.
  static StatusOr<std::unique_ptr<ToolStateEncoder>> Create(const CellConfig& cell, bool tool_state);
  ~ToolStateEncoder();

  int inputs() const { return arm_ ? kToolStateInputs : kSuctionOnlyInputs; }
  bool tool_state() const { return arm_ != nullptr; }

  /// T_base_tool at the observation's joint positions. INVALID_ARGUMENT when the observation does
  /// not carry one finite position per arm joint.
  StatusOr<Eigen::Isometry3d> ToolPose(const Observation& obs) const;

  /// Writes inputs() floats: the suction state and, with tool_state, `T_base_tool` (already
  /// moved by any augmentation) coded as above.
  void Features(bool suction_on, const Eigen::Isometry3d& T_base_tool, float* out) const;

 private:
  ToolStateEncoder(const SceneBounds& bounds, std::unique_ptr<ArmModel> arm);
  SceneBounds bounds_;
  std::unique_ptr<ArmModel> arm_;
};

}  // namespace behact::actor
