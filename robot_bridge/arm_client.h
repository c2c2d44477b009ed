#pragma once
/// The arm as the bridge sees it: latest states and frames in, trajectories and
/// suction commands out. DdsArmClient implements it over Cyclone DDS with ROS 2's topic
/// names (a real cell's driver or the simulator behind the same topics).
///
/// Thread safety: every method may be called from any thread. Implementations keep the
/// latest values under one mutex and never block callers on network I/O.

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "robot_bridge/trajectory.h"
#include "services/common/status.h"
#include "services/common/types.h"
#include "services/dds/sample_drops.h"

namespace behact::bridge {

/// The latest arm state. `*_received` are steady-clock arrival times (for staleness);
/// `*_count` count messages received so far.
struct ArmSnapshot {
  bool has_joint_state = false;
  JointVector position_rad = JointVector::Zero();
  JointVector velocity_rad_s = JointVector::Zero();
  int64_t joint_stamp_ns = 0;
  std::chrono::steady_clock::time_point joint_received;
  uint64_t joint_count = 0;

  bool has_suction_state = false;
  bool suction_on = false;
  bool holding = false;
  std::string held_object;
  std::chrono::steady_clock::time_point suction_received;
  uint64_t suction_count = 0;

  /// Increases with every state message received (and every WakeWaiters call).
  uint64_t version = 0;
};

class ArmClient {
 public:
  virtual ~ArmClient() = default;

  /// Publishes a trajectory (pre-empting the active one). UNAVAILABLE when no controller
  /// is subscribed or the write fails.
  virtual Status SendTrajectory(const JointTrajectory& trajectory) = 0;
  /// Publishes an empty trajectory: the controller stops and holds its position.
  virtual Status SendStop() = 0;
  virtual Status SendSuction(bool on) = 0;

  virtual ArmSnapshot Snapshot() const = 0;
  /// Blocks until the snapshot version exceeds `seen_version` or `until` passes; returns
  /// the current version.
  virtual uint64_t WaitForUpdate(uint64_t seen_version, std::chrono::steady_clock::time_point until) = 0;
  /// Wakes every WaitForUpdate caller (bumps the version).
  virtual void WakeWaiters() = 0;

  /// The newest colour + depth pair of every camera with a stamp above `min_stamp_ns`,
  /// in configuration order; cameras without such a pair are left out.
  virtual std::vector<RgbdFrame> LatestFrames(int64_t min_stamp_ns) const = 0;
  virtual std::vector<std::string> camera_names() const = 0;

  /// OK, or why the newest colour or depth image of `camera` was refused when that image is
  /// stamped after `newer_than_ns` (FAILED_PRECONDITION naming the camera, the topic and the
  /// encoding or sizes); cleared by the next usable image.
  virtual Status CameraFault(const std::string& camera, int64_t newer_than_ns) const {
    (void)camera;
    (void)newer_than_ns;
    return Status::Ok();
  }
  /// Samples refused so far, per topic and reason.
  virtual std::vector<dds::SampleDropCount> SampleDrops() const { return {}; }
};

}  // namespace behact::bridge
