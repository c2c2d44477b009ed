#pragma once
/// A fake arm for the bridge's tests and benchmark: a DDS participant that behaves like
/// an arm driver on the wire. It follows received trajectories exactly (linear
/// interpolation between points in time; an empty trajectory holds the current
/// position), publishes joint states, suction state and small synthetic camera frames,
/// and can be told to go silent to exercise the watchdog. Not a simulator: no dynamics.
///
/// Thread safety: all methods may be called from any thread.

#include <memory>
#include <string>
#include <vector>

#include "robot_bridge/trajectory.h"
#include "services/common/status.h"
#include "services/common/types.h"

namespace behact::bridge::testing {

struct FakeArmCamera {
  std::string name = "front";
  int width = 16, height = 12;
  double fx = 20, fy = 20, cx = 8, cy = 6;
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
};

struct FakeArmOptions {
  uint32_t domain_id = 0;
  std::vector<std::string> joint_names;
  JointVector initial_position_rad = JointVector::Zero();
  /// Joint and suction state rate; 0 publishes only in reply to commands (echo mode).
  double state_rate_hz = 250.0;
  /// Camera frames every this many state ticks.
  int frame_every_ticks = 10;
  std::vector<FakeArmCamera> cameras;
  /// Whether the cup reports holding when suction is on.
  bool grips = true;
  /// Echo mode: answer every suction command with a suction state and every trajectory
  /// with a joint state at its first point, straight from the listener.
  bool echo = false;
};

class FakeArm {
 public:
  static StatusOr<std::unique_ptr<FakeArm>> Create(const FakeArmOptions& options);
  ~FakeArm();

  /// Stops (false) or resumes (true) publishing joint states, suction state and frames.
  void SetPublishing(bool on);
  JointVector position() const;
  int trajectories_received() const;
  int stops_received() const;
  int suction_commands_received() const;
  /// The newest non-empty trajectory received.
  JointTrajectory last_trajectory() const;

  struct Impl;

 private:
  explicit FakeArm(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace behact::bridge::testing
