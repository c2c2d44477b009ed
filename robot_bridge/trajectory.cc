#include "robot_bridge/trajectory.h"

#include <algorithm>
#include <cmath>

namespace behact::bridge {
namespace {

// Rest-to-rest profile of a path parameter s from 0 to 1 with |s'| <= v, |s''| <= a.
struct Profile {
  double v = 0, a = 0, t_acc = 0, t_total = 0;

  Profile(double v_max, double a_max) : a(a_max) {
    if (v_max * v_max / a_max >= 1.0) {  // never reaches v_max: triangular
      t_acc = std::sqrt(1.0 / a_max);
      v = a_max * t_acc;
      t_total = 2.0 * t_acc;
    } else {
      v = v_max;
      t_acc = v_max / a_max;
      t_total = 1.0 / v_max + t_acc;
    }
  }

  void Eval(double t, double* s, double* sd, double* sdd) const {
    t = std::clamp(t, 0.0, t_total);
    if (t < t_acc) {
      *s = 0.5 * a * t * t;
      *sd = a * t;
      *sdd = a;
    } else if (t <= t_total - t_acc) {
      *s = 0.5 * a * t_acc * t_acc + v * (t - t_acc);
      *sd = v;
      *sdd = 0.0;
    } else {
      const double r = t_total - t;
      *s = 1.0 - 0.5 * a * r * r;
      *sd = a * r;
      *sdd = -a;
    }
  }
};

}  // namespace

StatusOr<JointTrajectory> TimeParameterize(const std::vector<JointVector>& waypoints, const TimingLimits& limits,
                                           double sample_period_s) {
  if (waypoints.empty()) return InvalidArgumentError("a trajectory needs at least one waypoint");
  if (!(sample_period_s > 0.0)) return InvalidArgumentError("sample period must be positive");
  if (!(limits.max_velocity_rad_s.minCoeff() > 0.0) || !(limits.max_acceleration_rad_s2.minCoeff() > 0.0) ||
      !limits.max_velocity_rad_s.allFinite() || !limits.max_acceleration_rad_s2.allFinite()) {
    return InvalidArgumentError("velocity and acceleration limits must be positive and finite");
  }
  for (const JointVector& w : waypoints) {
    if (!w.allFinite()) return InvalidArgumentError("waypoint is not finite");
  }
  JointTrajectory traj;
  double t_offset = 0.0;
  double next_sample = sample_period_s;
  for (size_t i = 0; i + 1 < waypoints.size(); ++i) {
    const JointVector delta = waypoints[i + 1] - waypoints[i];
    const JointVector d = delta.cwiseAbs();
    if (d.maxCoeff() < 1e-12) continue;
    double v_s = 1e300, a_s = 1e300;
    for (int j = 0; j < kArmDof; ++j) {
      if (d[j] < 1e-12) continue;
      v_s = std::min(v_s, limits.max_velocity_rad_s[j] / d[j]);
      a_s = std::min(a_s, limits.max_acceleration_rad_s2[j] / d[j]);
    }
    const Profile p(v_s, a_s);
    const auto emit = [&](double t_local) {
      double s, sd, sdd;
      p.Eval(t_local, &s, &sd, &sdd);
      TrajectoryPoint pt;
      pt.position = waypoints[i] + s * delta;
      pt.velocity = sd * delta;
      pt.acceleration = sdd * delta;
      pt.time_from_start_s = t_offset + t_local;
      traj.points.push_back(pt);
    };
    const double t_end = t_offset + p.t_total;
    for (; next_sample < t_end - 1e-9; next_sample += sample_period_s) emit(next_sample - t_offset);
    emit(p.t_total);
    // Zero the end state exactly: the waypoint at rest.
    traj.points.back().position = waypoints[i + 1];
    traj.points.back().velocity.setZero();
    traj.points.back().acceleration.setZero();
    t_offset = t_end;
    if (std::abs(next_sample - t_end) < 1e-9) next_sample += sample_period_s;
  }
  if (traj.points.empty()) {
    TrajectoryPoint pt;  // already there: one point at rest, reached at once
    pt.position = waypoints.back();
    pt.time_from_start_s = sample_period_s;
    traj.points.push_back(pt);
  }
  return traj;
}

}  // namespace behact::bridge
