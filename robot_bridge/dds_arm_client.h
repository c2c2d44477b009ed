#pragma once
/// ArmClient over Cyclone DDS with ROS 2's names and types, the topics from the cell file's
/// "ros" section (services/dds/ros_interface.h; defaults in brackets):
///   subscribes joint_states [rt/joint_states] (sensor_msgs/JointState, mapped by joint name),
///   suction_state [rt/suction/state] (behact_msgs/SuctionState, or std_msgs/Bool = holding),
///   tf_static [rt/tf_static], and per camera colour [rt/camera/<name>/color/image_raw],
///   depth [.../depth/image_raw] and camera_info [.../color/camera_info];
///   publishes joint_trajectory [rt/joint_trajectory_controller/joint_trajectory] and
///   suction_command [rt/suction/command] (behact_msgs/SuctionCommand, or std_msgs/Bool = on).
/// Images are decoded by services/dds/image_encoding.h (colour rgb8, bgr8, rgba8, bgra8, mono8;
/// depth 16UC1 mm or 32FC1 m). A sample that cannot be used (an unsupported encoding, sizes that
/// disagree, joint states without this arm's joints) is dropped, logged (rate-limited) and
/// counted per topic and reason (SampleDrops()); an image refusal also stays the camera's
/// CameraFault() until a good image replaces it, so Observe fails with the reason at once.
/// State readers are best-effort keep-last 5, so they match reliable and best-effort
/// writers alike; command writers are reliable keep-last 10; tf_static is read both
/// reliable/transient-local (ROS 2's latched habit) and best-effort/volatile.
///
/// Samples are taken in Cyclone listener callbacks (its receive threads): each copies the
/// sample under the client's one mutex and notifies waiters; no gRPC thread ever waits
/// on DDS. Camera intrinsics and poses come from camera_info and tf_static
/// (child frame "<name>_optical_frame") when they arrive, else from the cell file.

#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "robot_bridge/arm_client.h"
#include "services/common/cell_config.h"
#include "services/dds/ros_interface.h"

namespace behact::bridge {

struct DdsArmClientOptions {
  uint32_t domain_id = 0;
  /// Topic names and the suction interface. A camera of `cameras` that `ros` does not list
  /// gets the default topics (DefaultRosInterface).
  dds::RosInterface ros;
  /// Joint order of the model; incoming joint states are mapped by name.
  std::vector<std::string> joint_names;
  /// Cameras to subscribe to, with fallback intrinsics and poses.
  std::vector<CameraConfig> cameras;
  /// Colour and depth images are paired when their stamps differ by at most this, ns.
  int64_t pairing_tolerance_ns = 20'000'000;
  /// WaitForUpdate first polls for up to this long before sleeping on the condition
  /// variable, microseconds (0: always sleeps). Polling saves the listener -> waiter
  /// wake-up (a futex wake and a context switch per state) on the command -> state path
  /// (bench_bridge on the shared 2-core VM: 38-52 us instead of 53-88 us); it costs at
  /// most this much CPU per wait (at 100 Hz joint states and 200 us, about 2% of a core
  /// while a motion is awaited).
  int wait_spin_us = 200;
  /// While polling, yield the CPU between polls (sched_yield). Measured worse than a plain
  /// busy poll on the loaded 2-core VM (a yield can hand the core to a build for a whole
  /// time slice: p99 1.5-2.7 ms), so off by default.
  bool wait_spin_yields = false;
};

class DdsArmClient final : public ArmClient {
 public:
  /// Creates the participant, topics, readers and writers. UNAVAILABLE when DDS refuses.
  static StatusOr<std::unique_ptr<DdsArmClient>> Create(const DdsArmClientOptions& options);
  ~DdsArmClient() override;

  Status SendTrajectory(const JointTrajectory& trajectory) override;
  Status SendStop() override;
  Status SendSuction(bool on) override;
  ArmSnapshot Snapshot() const override;
  uint64_t WaitForUpdate(uint64_t seen_version, std::chrono::steady_clock::time_point until) override;
  void WakeWaiters() override;
  std::vector<RgbdFrame> LatestFrames(int64_t min_stamp_ns) const override;
  std::vector<std::string> camera_names() const override;
  Status CameraFault(const std::string& camera, int64_t newer_than_ns) const override;
  std::vector<dds::SampleDropCount> SampleDrops() const override;

  /// The topics and suction interface in use.
  const dds::RosInterface& ros() const;

  /// Changes DdsArmClientOptions::wait_spin_us and wait_spin_yields (thread-safe).
  void set_wait_spin_us(int us, bool yields = false);

  /// Waits (bounded) until the command writers have matched a subscriber; false on timeout.
  bool WaitForCommandSubscribers(std::chrono::milliseconds timeout) const;

  struct Impl;

 private:
  explicit DdsArmClient(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace behact::bridge
