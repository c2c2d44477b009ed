#pragma once
/// The simulator on the wire: an arm driver over Cyclone DDS with ROS 2's names and types, on
/// the topics of a RosInterface (the cell file's "ros" section; defaults in brackets).
/// Subscribes joint_trajectory [rt/joint_trajectory_controller/joint_trajectory] (reliable; a new
/// trajectory pre-empts, empty points = stop and hold; one naming other joints, or with points of
/// the wrong size, is refused: logged, counted in SampleDrops(), nothing moves) and
/// suction_command [rt/suction/command] (reliable; behact_msgs/SuctionCommand or std_msgs/Bool).
/// Publishes joint_states [rt/joint_states] (best-effort keep-last 5, every 10 ms of sim time
/// and at least every 10 ms of wall time), suction_state [rt/suction/state] (on change and every
/// 20 ms; behact_msgs/SuctionState, or std_msgs/Bool = holding), per camera colour, depth and
/// camera_info [rt/camera/<name>/{color,depth}/image_raw, .../color/camera_info] (every 100 ms
/// of wall time, right after the arm comes to rest, and after a reset or a suction change; in
/// the configured encodings), and tf_static [rt/tf_static] (base_link -> <name>_optical_frame;
/// reliable, transient-local, every 1 s).
///
/// The physics thread runs free (faster than real time) while the arm moves and at wall-clock
/// pace when it rests; with `realtime` it is always paced. Thread safety: Start/Stop from one
/// thread; the driver owns its physics thread.

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "services/common/status.h"
#include "services/dds/ros_interface.h"
#include "services/dds/sample_drops.h"
#include "sim/sim_core.h"

namespace behact::sim {

struct DdsDriverOptions {
  uint32_t domain_id = 0;
  bool realtime = false;
  double image_period_s = 0.1;  ///< wall-clock period of camera frames
  uint64_t noise_seed = 1;
  /// Topic names and the suction interface; cameras it does not list get the default topics.
  dds::RosInterface ros;
  /// Image encodings published (services/dds/image_encoding.h): rgb8, bgr8, rgba8, bgra8 or
  /// mono8; 16UC1 (millimetres) or 32FC1 (metres).
  std::string color_encoding = "rgb8";
  std::string depth_encoding = "32FC1";
};

class DdsArmDriver {
 public:
  /// Creates the participant, readers and writers. INVALID_ARGUMENT for an unknown image
  /// encoding; UNAVAILABLE when Cyclone refuses.
  static StatusOr<std::unique_ptr<DdsArmDriver>> Create(SimCore* core, DdsDriverOptions options);
  ~DdsArmDriver();

  /// Starts the physics and publishing thread.
  void Start();
  /// Stops the thread (idempotent).
  void Stop();
  /// Simulated time reached by the physics thread, seconds.
  double sim_seconds() const { return sim_seconds_.load(); }
  /// Commands refused so far, per topic and reason (joint_names_mismatch, size_mismatch,
  /// non_finite, rejected).
  std::vector<dds::SampleDropCount> SampleDrops() const;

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
