#pragma once
/// The bridge's core, free of gRPC: validates a keyframe, solves IK near the current
/// joints, plans a collision-free joint-space motion, time-parameterises it, sends it to
/// the arm, waits for arrival, sets the suction and reports the outcome. A watchdog
/// aborts a motion (and commands a stop) when joint states stop arriving.
///
/// Concurrency: one Execute at a time per arm; a second concurrent Execute is refused
/// with ABORTED ("another Execute is in progress"), it is not queued. Stop and Observe may
/// be called at any time from any thread. Execute blocks its caller for the motion's
/// duration (it is meant for a gRPC handler thread).

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "robot_bridge/arm_client.h"
#include "robot_bridge/collision_checker.h"
#include "robot_bridge/motion_planner.h"
#include "robot_bridge/trajectory.h"
#include "services/common/cell_config.h"
#include "services/kinematics/ik_solver.h"

namespace behact::bridge {

struct ExecutorOptions {
  PlannerOptions planner;
  /// Fraction of the URDF joint velocity limits used at speed_scale 1.
  double velocity_fraction = 1.0;
  /// Joint acceleration limit at speed_scale 1 (the URDF has none), rad/s^2.
  double max_acceleration_rad_s2 = 4.0;
  double sample_period_s = 0.02;
  /// The watchdog fires when the newest joint state is older than this, seconds.
  double joint_state_timeout_s = 0.2;
  /// Arrival: every joint within this of the goal, rad ...
  double goal_tolerance_rad = 0.005;
  /// ... and every joint slower than this, rad/s.
  double settle_velocity_rad_s = 0.05;
  /// Time allowed after the trajectory's end for arriving within tolerance, seconds.
  double settle_timeout_s = 2.0;
  /// Time allowed for the suction state to confirm a command, seconds.
  double suction_timeout_s = 1.0;
  /// After suction on, time allowed for the cup to report holding, seconds.
  double hold_wait_s = 0.3;
  /// IK solutions compared to pick the one nearest the current joints.
  int ik_solutions = 4;
  /// Observe waits at most this long for fresh frames when the call has no deadline, seconds.
  double observe_timeout_s = 2.0;
};

/// What to do: a discrete action or a metric pose, then the suction state.
struct ExecuteCommand {
  std::optional<Action> action;
  std::optional<Eigen::Isometry3d> tool_pose;  ///< T_base_tool, used when `action` is empty
  bool suction_on = false;
  /// Scales the velocity and acceleration limits, (0, 1]; 0 means 1.
  double speed_scale = 0.0;
  /// OMPL planner; "" for the default.
  std::string planner;
};

struct ExecuteOutcome {
  Eigen::Isometry3d target_pose = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d reached_pose = Eigen::Isometry3d::Identity();
  double position_error_m = 0.0;
  double orientation_error_rad = 0.0;
  bool suction_on = false;
  bool holding = false;
  double ik_ms = 0.0, planning_ms = 0.0, motion_ms = 0.0, total_ms = 0.0;
  /// Joint-space waypoints of the executed path, start and goal included.
  int waypoints = 0;
  /// "direct" when the straight joint interpolation was used, else the OMPL planner.
  std::string planner;
  double duration_s = 0.0;
};

/// The caller's deadline and cancellation (a gRPC context, or nothing).
struct CallControl {
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  std::function<bool()> cancelled;
};

struct ObserveResult {
  Observation observation;
  Eigen::Isometry3d tool_pose = Eigen::Isometry3d::Identity();
};

class ArmExecutor {
 public:
  /// `model` and `arm` must outlive the executor. Starts the watchdog thread.
  ArmExecutor(const CellConfig& cell, const ArmModel* model, CollisionOptions collision, ArmClient* arm,
              ExecutorOptions options);
  ~ArmExecutor();
  ArmExecutor(const ArmExecutor&) = delete;
  ArmExecutor& operator=(const ArmExecutor&) = delete;

  /// INVALID_ARGUMENT: malformed command (NaN, voxel outside the grid, rotation bins out of
  /// range, speed_scale outside [0, 1], unknown planner). FAILED_PRECONDITION: outside
  /// the workspace, unreachable, colliding or no path (nothing moved). UNAVAILABLE: no
  /// or stale joint states (before or during the motion), no controller, or the suction
  /// not confirming. ABORTED: a Stop, a concurrent Execute, or the goal tolerance missed.
  /// DEADLINE_EXCEEDED / CANCELLED: the call's deadline or cancellation (the arm is stopped).
  StatusOr<ExecuteOutcome> Execute(const ExecuteCommand& command, const CallControl& call = {});

  /// Halts the arm at once (empty trajectory) and makes the Execute in progress return
  /// ABORTED. Returns whether an Execute was in progress.
  bool Stop();

  /// Frames from every configured camera newer than `min_stamp_ns`, the joint and suction
  /// state and the tool pose. UNAVAILABLE when states or frames do not arrive in time;
  /// FAILED_PRECONDITION at once when a camera's newest image was refused (ArmClient::CameraFault).
  StatusOr<ObserveResult> Observe(int64_t min_stamp_ns, const CallControl& call = {});

  /// Checks a command without touching the arm (INVALID_ARGUMENT or FAILED_PRECONDITION)
  /// and returns the tool target it means.
  StatusOr<Eigen::Isometry3d> ResolveTarget(const ExecuteCommand& command) const;

  const CellConfig& cell() const { return cell_; }
  const ArmModel& model() const { return *model_; }
  const ArmClient& arm() const { return *arm_; }
  const MotionPlanner& planner() const { return planner_; }
  const CollisionChecker& checker() const { return checker_; }
  TimingLimits Limits(double speed_scale) const;

 private:
  StatusOr<JointVector> SolveGoal(const Eigen::Isometry3d& target, const JointVector& seed) const;
  Status WaitForArrival(const JointVector& goal, double duration_s, uint64_t generation, const CallControl& call);
  Status WaitForSuction(bool on, uint64_t generation, const CallControl& call, bool* holding);
  void WatchdogLoop();
  Status StoppedOrCancelled(uint64_t generation, const CallControl& call);

  CellConfig cell_;
  VoxelGrid grid_;
  RotationBinner binner_;
  const ArmModel* model_;
  ArmClient* arm_;
  ExecutorOptions options_;
  CollisionChecker checker_;
  MotionPlanner planner_;
  IkSolver ik_;

  std::mutex mu_;  // guards the fields below
  std::condition_variable watchdog_cv_;
  bool busy_ = false;           // an Execute holds the arm
  bool motion_active_ = false;  // a trajectory is being followed
  uint64_t stop_generation_ = 0;
  Status motion_fault_;  // set by the watchdog
  bool shutting_down_ = false;
  std::thread watchdog_;
};

}  // namespace behact::bridge
