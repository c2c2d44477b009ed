#pragma once
/// Time parameterisation of a joint-space path under per-joint velocity and
/// acceleration limits. Each segment between waypoints gets a synchronised
/// rest-to-rest trapezoidal (or triangular) profile along the straight segment, so the
/// motion stays exactly on the collision-checked path, and every joint stays within
/// its limits; the result is sampled at a fixed period for a ros2_control-style
/// joint_trajectory_controller (positions, velocities, accelerations).

#include <vector>

#include "services/common/status.h"
#include "services/kinematics/arm_model.h"

namespace behact::bridge {

struct TrajectoryPoint {
  JointVector position = JointVector::Zero();      ///< rad
  JointVector velocity = JointVector::Zero();      ///< rad/s
  JointVector acceleration = JointVector::Zero();  ///< rad/s^2
  double time_from_start_s = 0.0;
};

struct JointTrajectory {
  std::vector<TrajectoryPoint> points;
  double duration_s() const { return points.empty() ? 0.0 : points.back().time_from_start_s; }
};

struct TimingLimits {
  JointVector max_velocity_rad_s = JointVector::Constant(1.0);
  JointVector max_acceleration_rad_s2 = JointVector::Constant(1.0);
};

/// Samples the time-optimal synchronised rest-to-rest motion through `waypoints` every
/// `sample_period_s`, plus each waypoint itself (so linear interpolation between points
/// never leaves the path). The first point is the first sample after t = 0; the last is
/// the final waypoint at rest. INVALID_ARGUMENT for fewer than one waypoint, non-finite
/// values or non-positive limits.
StatusOr<JointTrajectory> TimeParameterize(const std::vector<JointVector>& waypoints, const TimingLimits& limits,
                                           double sample_period_s = 0.02);

}  // namespace behact::bridge
