#pragma once
/// The scripted expert: for each behavior of the library, the keyframe (tool pose and
/// suction state) a careful demonstrator would choose in the current scene. The keyframe
/// is returned already discretised on the cell grid (voxel centre, rotation-bin centre),
/// and the expert picks the voxel so that its centre still does the job (e.g. the cup
/// within the attach window of the object's top), because the actor and the evaluation
/// execute the discrete action.
///
/// Conventions: the tool points down (tool z = -world z) with yaw psi about world z,
/// R = Rz(psi) Rx(pi); "left"/"right" are -x/+x (as seen in the front camera), "back" is +y.
/// Thread safety: Keyframe is const and keeps no state.

#include <string>

#include <Eigen/Geometry>

#include "services/common/cell_config.h"
#include "services/common/status.h"
#include "services/common/types.h"
#include "sim/tasks.h"
#include "sim/world.h"

namespace behact::sim {

struct ExpertKeyframe {
  /// The discretised target: the voxel centre and the bins' orientation.
  Eigen::Isometry3d T_world_tool = Eigen::Isometry3d::Identity();
  bool suction_on = false;
  Action action;
};

struct ExpertOptions {
  double safe_height_m = 0.25;    ///< tool tip height of "pull up"
  double move_distance_m = 0.15;  ///< "move left/right/back", "drop left/right"
};

class Expert {
 public:
  explicit Expert(const CellConfig& cell, ExpertOptions options = {});

  /// The keyframe for `behavior` with the tool at `T_world_tool`. INVALID_ARGUMENT for a
  /// behavior outside the library or naming an object not in the scene;
  /// FAILED_PRECONDITION when the behavior needs a held object and none is held.
  StatusOr<ExpertKeyframe> Keyframe(const TaskVariation& variation, const World& world,
                                    const Eigen::Isometry3d& T_world_tool, const std::string& behavior) const;

  /// The tool-down orientation with yaw `yaw_rad`.
  static Eigen::Matrix3d ToolDown(double yaw_rad);

 private:
  /// Discretises the target: yaw snapped to the rotation bins, the voxel chosen so that
  /// its centre's z lies in [z_lo, z_hi] when possible.
  StatusOr<ExpertKeyframe> Snap(const Eigen::Vector3d& p, double yaw_rad, double z_lo, double z_hi,
                                bool suction_on) const;

  VoxelGrid grid_;
  RotationBinner binner_;
  ExpertOptions options_;
};

}  // namespace behact::sim
