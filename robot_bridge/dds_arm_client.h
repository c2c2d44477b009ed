#pragma once
/// ArmClient over Cyclone DDS, ROS 2-compatible (see proto/dds/topics.h):
///   subscribes rt/joint_states, rt/suction/state, rt/tf_static and per camera
///   rt/camera/<name>/{color/image_raw (rgb8), depth/image_raw (32FC1, metres), color/camera_info};
///   publishes rt/joint_trajectory_controller/joint_trajectory and rt/suction/command (reliable).
/// State readers are best-effort keep-last 5, so they match reliable and best-effort
/// writers alike; tf_static is read both reliable/transient-local (ROS 2's latched
/// habit) and best-effort/volatile.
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

namespace behact::bridge {

struct DdsArmClientOptions {
  uint32_t domain_id = 0;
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
