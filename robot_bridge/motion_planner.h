#pragma once
/// Collision-free joint-space motion planning with OMPL: a straight joint interpolation
/// when it is collision-free, otherwise a sampling-based plan (RRTConnect by default)
/// checked by the CollisionChecker, then shortcut simplification.
///
/// OMPL's headers stay in motion_planner.cc. Thread safety: Plan is const and builds its
/// OMPL problem per call, so one planner may serve several threads. OMPL exceptions are
/// caught and returned as INTERNAL.

#include <functional>
#include <string>
#include <vector>

#include "robot_bridge/collision_checker.h"
#include "services/common/status.h"

namespace behact::bridge {

struct PlannerOptions {
  /// OMPL geometric planner name; see MotionPlanner::KnownPlanners().
  std::string planner = "RRTConnect";
  /// Time allowed for finding a path (optimising planners use all of it), seconds.
  double planning_time_s = 1.0;
  /// Time allowed for path simplification, seconds.
  double simplify_time_s = 0.05;
  /// Collision checks along motions at most this far apart on any joint, radians.
  double check_resolution_rad = 0.01;
  /// The sampled region: joint limits intersected with [min(start, goal) - window,
  /// max(start, goal) + window] per joint, so plans stay local (most of the joint space
  /// puts the arm under the table). When no path is found in half the time, the rest
  /// is spent on a window three times as wide. Radians.
  double window_rad = 1.0;
  /// Try the straight joint interpolation first (no sampling when it is collision-free).
  bool direct_first = true;
  /// Seeds OMPL's global random generator once per process (0: OMPL's own seeding).
  uint64_t seed = 42;
};

struct PlanResult {
  /// Joint-space waypoints, start first and goal last; every segment is collision-free.
  std::vector<JointVector> waypoints;
  /// True when the straight interpolation was used and no sampling ran.
  bool direct = false;
  std::string planner;
  double planning_ms = 0.0;
};

class MotionPlanner {
 public:
  /// `checker` must outlive the planner.
  MotionPlanner(const CollisionChecker* checker, PlannerOptions options = {});

  static const std::vector<std::string>& KnownPlanners();
  static bool IsKnownPlanner(const std::string& name);

  /// Plans from `start` to `goal`. `planner` overrides the default ("" keeps it);
  /// `time_limit_s` > 0 caps the planning time; `cancelled` (optional) is polled by the
  /// planner to stop early. FAILED_PRECONDITION when start or goal collide or no path is
  /// found in time; INVALID_ARGUMENT for an unknown planner; CANCELLED when cancelled.
  StatusOr<PlanResult> Plan(const JointVector& start, const JointVector& goal, const std::string& planner = "",
                            double time_limit_s = 0.0, std::function<bool()> cancelled = nullptr) const;
  /// As Plan, but always samples with OMPL (no straight-line shortcut); used by the benchmark.
  StatusOr<PlanResult> PlanWithOmpl(const JointVector& start, const JointVector& goal, const std::string& planner = "",
                                    double time_limit_s = 0.0, std::function<bool()> cancelled = nullptr) const;

  const PlannerOptions& options() const { return options_; }
  const CollisionChecker& checker() const { return *checker_; }

 private:
  StatusOr<PlanResult> SolveInWindow(const JointVector& start, const JointVector& goal, const std::string& name,
                                     double window_rad, double time_s, const std::function<bool()>& cancelled) const;

  const CollisionChecker* checker_;
  PlannerOptions options_;
};

}  // namespace behact::bridge
