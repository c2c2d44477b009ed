#pragma once
/// The simulator on the wire: an arm driver over Cyclone DDS with ROS 2-compatible topics.
/// Subscribes rt/joint_trajectory_controller/joint_trajectory (reliable; a new trajectory
/// pre-empts, empty points = stop and hold) and rt/suction/command (reliable). Publishes
/// rt/joint_states (best-effort keep-last 5, every 10 ms of sim time and at least every 10 ms
/// of wall time), rt/suction/state (on change and every 20 ms), per camera
/// rt/camera/<name>/{color,depth}/image_raw and color/camera_info (every 100 ms of wall time,
/// right after the arm comes to rest, and after a reset or a suction change), and
/// rt/tf_static (base_link -> <name>_optical_frame; reliable, transient-local, every 1 s).
///
/// The physics thread runs free (faster than real time) while the arm moves and at wall-clock
/// pace when it rests; with `realtime` it is always paced. Thread safety: Start/Stop from one
/// thread; the driver owns its physics thread.

#include <atomic>
#include <cstdint>
#include <memory>
#include <thread>

#include "services/common/status.h"
#include "sim/sim_core.h"

namespace behact::sim {

struct DdsDriverOptions {
  uint32_t domain_id = 0;
  bool realtime = false;
  double image_period_s = 0.1;  ///< wall-clock period of camera frames
  uint64_t noise_seed = 1;
};

class DdsArmDriver {
 public:
  /// Creates the participant, readers and writers. UNAVAILABLE when Cyclone refuses.
  static StatusOr<std::unique_ptr<DdsArmDriver>> Create(SimCore* core, DdsDriverOptions options);
  ~DdsArmDriver();

  /// Starts the physics and publishing thread.
  void Start();
  /// Stops the thread (idempotent).
  void Stop();
  /// Simulated time reached by the physics thread, seconds.
  double sim_seconds() const { return sim_seconds_.load(); }

 private:
  struct Impl;
  explicit DdsArmDriver(std::unique_ptr<Impl> impl);
  void Run();

  std::unique_ptr<Impl> impl_;
  std::atomic<bool> running_{false};
  std::atomic<double> sim_seconds_{0.0};
  std::thread thread_;
};

}  // namespace behact::sim
