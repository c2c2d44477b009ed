#pragma once
/// A fake arm for the bridge's tests and benchmark: a DDS participant that behaves like
/// an arm driver on the wire, on the topics of a RosInterface (the suction as behact_msgs or
/// std_msgs/Bool). It follows received trajectories exactly (linear interpolation between
/// points in time; an empty trajectory holds the current position), publishes joint states,
/// suction state and small synthetic camera frames (Picture(), in any encoding of
/// services/dds/image_encoding.h, or mislabelled or truncated to exercise refusals), and can
/// be told to go silent to exercise the watchdog. Not a simulator: no dynamics.
///
/// Thread safety: all methods may be called from any thread.

#include <memory>
#include <string>
#include <vector>

#include "robot_bridge/trajectory.h"
#include "services/common/status.h"
#include "services/common/types.h"
#include "services/dds/ros_interface.h"

namespace behact::bridge::testing {

struct FakeArmCamera {
  std::string name = "front";
  int width = 16, height = 12;
  double fx = 20, fy = 20, cx = 8, cy = 6;
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  /// Encodings of the published images. A colour name that is not a colour encoding (or a
  /// depth name that is not a depth one) publishes the rgb8 (32FC1) bytes labelled with it.
  std::string color_encoding = "rgb8";
  std::string depth_encoding = "32FC1";
  bool depth_big_endian = false;
  /// Padding bytes at the end of every row (step = width * bytes per pixel + row_padding).
  int row_padding = 0;
  /// Bytes cut from the end of the colour data (its size then disagrees with step * height).
  int color_truncate_bytes = 0;
  /// Whether the colour picture changes with every frame (Picture's `tick`) or stays Picture(0).
  bool animate = true;
};

struct FakeArmOptions {
  uint32_t domain_id = 0;
  /// Topic names and the suction interface; cameras it does not list get the default topics.
  dds::RosInterface ros;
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
  /// Replaces camera `index`'s image options (encodings, padding, truncation); the name and
  /// size stay.
  void SetCameraImages(size_t index, const FakeArmCamera& images);
  /// The synthetic frame of `camera` at frame `tick`: rgb8 bytes (width * height * 3) and
  /// depth in metres (0.75 m at pixel 0, varying in whole millimetres, 0 = no return at pixel 1).
  static void Picture(const FakeArmCamera& camera, int tick, std::vector<uint8_t>* rgb, std::vector<float>* depth_m);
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
