#pragma once
/// The simulated cell: the Simbody arm tracking joint trajectories, the rigid-object layer
/// driven by the tool pose, the cameras, the task variations with their scenes, success
/// checks and scripted expert. Transport-free: the DDS driver, the SimControl service and
/// the in-process executor all drive a SimCore.
///
/// Thread safety: every public method locks the core's mutex, so the physics thread, DDS
/// callbacks and gRPC handlers may call concurrently.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "services/common/cell_config.h"
#include "services/common/types.h"
#include "services/kinematics/arm_model.h"
#include "services/kinematics/ik_solver.h"
#include "sim/arm_dynamics.h"
#include "sim/expert.h"
#include "sim/renderer.h"
#include "sim/success.h"
#include "sim/tasks.h"
#include "sim/world.h"

namespace behact::sim {

/// A joint trajectory as received: waypoint positions and their time from start, seconds.
/// Optional velocities (same size as positions, or empty).
struct JointTrajectory {
  std::vector<JointVector> positions;
  std::vector<JointVector> velocities;
  std::vector<double> time_from_start_s;
};

/// What the arm driver publishes, copied under the lock.
struct ArmSnapshot {
  double sim_time_s = 0;
  JointVector q = JointVector::Zero();
  JointVector qd = JointVector::Zero();
  JointVector effort = JointVector::Zero();
  Eigen::Isometry3d T_world_tool = Eigen::Isometry3d::Identity();
  bool suction_on = false;
  bool holding = false;
  std::string held_object;
  bool moving = false;
  uint64_t scene_version = 0;  ///< bumps on reset, suction change and object settling
};

struct SimCoreOptions {
  ArmDynamicsOptions dynamics;
  ExpertOptions expert;
  /// Home tool pose: tool pointing down above the workspace.
  Eigen::Vector3d home_tool_position_m = Eigen::Vector3d(0.0, -0.32, 0.42);
};

class SimCore {
 public:
  /// Loads the arm from cell.urdf_path. Errors from the URDF or Simbody.
  static StatusOr<std::unique_ptr<SimCore>> Create(const CellConfig& cell, std::vector<TaskVariation> variations,
                                                   SimCoreOptions options = {});

  const CellConfig& cell() const { return cell_; }
  const ArmModel& model() const { return model_; }
  const std::vector<TaskVariation>& variations() const { return variations_; }
  std::vector<std::string> joint_names() const { return model_.joint_names(); }
  const JointVector& home_q() const { return home_q_; }

  /// Lays out the variation from the seed and homes the arm (suction off).
  /// NOT_FOUND for an unknown variation id.
  StatusOr<TaskVariation> ResetScene(const std::string& variation_id, uint64_t seed, int distractors);
  /// The current variation (empty id before the first reset).
  TaskVariation current_variation() const;
  uint64_t seed() const;

  /// Starts a trajectory from the current setpoint; it pre-empts the active one. An empty
  /// trajectory stops and holds the current position. INVALID_ARGUMENT for non-finite
  /// values or times that do not increase.
  Status SetTrajectory(const JointTrajectory& trajectory);
  void SetSuction(bool on);

  /// One control tick (1 ms by default): trajectory setpoint, dynamics, object rules.
  Status Step();
  /// Runs until the trajectory is done and the arm is at rest (or `max_s` sim seconds pass).
  Status RunUntilSettled(double max_s);

  ArmSnapshot Snapshot() const;
  World world() const;
  /// Renders camera `index` of the cell (all frames stamped with `stamp_ns`).
  StatusOr<RgbdFrame> Render(int index, int64_t stamp_ns, uint64_t noise_seed) const;

  SuccessResult CheckSuccess() const;
  StatusOr<ExpertKeyframe> ExpertAction(const std::string& behavior) const;

  /// In-process executor (tests, benchmark): IK to `target` nearest the current joints, a
  /// joint-space cubic trajectory, run to rest, then the suction state. Stands in for the
  /// bridge; the real path is bridge -> DDS -> driver.
  Status ExecuteInProcess(const Eigen::Isometry3d& target, bool suction_on);

 private:
  SimCore(CellConfig cell, ArmModel model, std::vector<TaskVariation> variations, SimCoreOptions options);
  Status StepLocked();
  void SetpointAt(double t, JointSetpoint* sp) const;
  bool MovingLocked() const;

  const CellConfig cell_;
  const ArmModel model_;
  const std::vector<TaskVariation> variations_;
  const SimCoreOptions options_;
  Expert expert_;
  std::vector<Renderer> renderers_;
  JointVector home_q_ = JointVector::Zero();

  mutable std::mutex mu_;
  std::unique_ptr<ArmDynamics> arm_;  // guarded by mu_
  World world_;                       // guarded by mu_
  TaskVariation variation_;           // guarded by mu_
  uint64_t seed_ = 0;                 // guarded by mu_
  // Active trajectory in absolute sim time (the first point is where the arm was told to start).
  std::vector<double> traj_t_;                // guarded by mu_
  std::vector<JointVector> traj_q_, traj_v_;  // guarded by mu_
  uint64_t scene_version_ = 0;                // guarded by mu_
};

}  // namespace behact::sim
