#pragma once
/// A stand-in for a real ROS 2 arm driver (ros2_control's joint_trajectory_controller with a
/// joint_state_broadcaster, plus a vacuum tool), written on eProsima Fast DDS with the
/// fastddsgen types of interop/idl: the other side of behact-bridge, as a lab's UR5e driver
/// would be. It publishes sensor_msgs/JointState on rt/joint_states (best effort, keep-last 5)
/// at `state_rate_hz` and behact_msgs/SuctionState on rt/suction/state (on every command and
/// with every joint state); it subscribes to trajectory_msgs/JointTrajectory on
/// rt/joint_trajectory_controller/joint_trajectory and behact_msgs/SuctionCommand on
/// rt/suction/command (reliable, keep-last 10).
///
/// Following: a received trajectory starts when it arrives (from the joints at that moment)
/// and is interpolated linearly in time between its points by time_from_start (velocities
/// too); the last point is held. An empty trajectory stops and holds the current position.
/// A trajectory whose joint_names are not exactly this arm's joints (in any order), or whose
/// points have another number of positions, is refused with a log line and counted.
///
/// Thread safety: every method may be called from any thread; the driver owns its publishing
/// thread, and Fast DDS calls its listeners on its receive threads.

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "behact_msgs/msg/SuctionCommand.h"
#include "services/common/status.h"
#include "trajectory_msgs/msg/JointTrajectory.h"

namespace behact::interop {

struct FastDdsDriverOptions {
  uint32_t domain_id = 0;
  std::vector<std::string> joint_names;
  std::vector<double> initial_position_rad;  ///< one per joint; empty: zeros
  /// Joint (and suction) state rate. Every suction command is also answered at once, from the
  /// listener, with a suction state; 0 publishes only those answers (for round-trip benchmarks).
  double state_rate_hz = 100.0;
  std::string joint_states_topic = "rt/joint_states";
  std::string trajectory_topic = "rt/joint_trajectory_controller/joint_trajectory";
  std::string suction_command_topic = "rt/suction/command";
  std::string suction_state_topic = "rt/suction/state";
};

class FastDdsDriver {
 public:
  /// Joins the domain and starts publishing. INVALID_ARGUMENT for no joints or a wrong number
  /// of initial positions; UNAVAILABLE when Fast DDS refuses.
  static StatusOr<std::unique_ptr<FastDdsDriver>> Create(const FastDdsDriverOptions& options);
  ~FastDdsDriver();

  /// Stops (false) or resumes (true) publishing joint and suction states; the arm keeps
  /// following its trajectory meanwhile.
  void SetPublishing(bool on);

  /// The joints now (the driver's order), rad.
  std::vector<double> position() const;
  /// Every non-empty trajectory received, oldest first, exactly as decoded.
  std::vector<trajectory_msgs::msg::JointTrajectory> trajectories() const;
  /// Empty trajectories (stops) received.
  int stops_received() const;
  /// Trajectories refused (wrong joint names or point sizes).
  int trajectories_refused() const;
  /// Every suction command received, oldest first.
  std::vector<behact_msgs::msg::SuctionCommand> suction_commands() const;
  /// The positions and stamp (ns) of the newest joint state published.
  std::vector<double> last_published_position() const;
  int64_t last_published_stamp_ns() const;

  /// Waits until at least `n` trajectories, stops or suction commands have arrived; false
  /// after `timeout`.
  bool WaitForTrajectories(size_t n, std::chrono::milliseconds timeout) const;
  bool WaitForStops(int n, std::chrono::milliseconds timeout) const;
  bool WaitForSuctionCommands(size_t n, std::chrono::milliseconds timeout) const;
  bool WaitForRefused(int n, std::chrono::milliseconds timeout) const;
  /// Waits until the followed trajectory has reached its last point; false after `timeout`.
  bool WaitForIdle(std::chrono::milliseconds timeout) const;
  /// Waits until the command readers have matched at least one writer each.
  bool WaitForCommandWriters(std::chrono::milliseconds timeout) const;
  /// Waits until the joint state writer has matched at least one reader.
  bool WaitForStateReaders(std::chrono::milliseconds timeout) const;
  /// Joint states published so far, and a wait until there are at least `n`.
  uint64_t states_published() const;
  bool WaitForStatesPublished(uint64_t n, std::chrono::milliseconds timeout) const;

  struct Impl;

 private:
  explicit FastDdsDriver(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace behact::interop
