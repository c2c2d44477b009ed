#pragma once
/// The arm's ROS 2 interface as a cell file names it: a namespace, each topic, the trajectory
/// controller, the suction interface and the camera topics. Both ends of the arm's DDS link (the
/// bridge, and the simulator standing in for a driver) read it from the same `"ros"` section, so a
/// real driver's names (the UR driver's `scaled_joint_trajectory_controller/joint_trajectory`, a
/// namespaced robot, a RealSense camera) need no code change. Absent keys keep the defaults below.
///
/// Names follow ROS 2: a relative name is resolved under `namespace`, a name starting with '/' is
/// absolute; the DDS topic of the ROS name `/ns/name` is `rt/ns/name` (rmw_cyclonedds and
/// rmw_fastrtps agree).

#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::dds {

/// How suction is commanded and read back.
enum class SuctionInterface {
  /// behact_msgs/SuctionCommand on `suction_command`, behact_msgs/SuctionState on `suction_state`.
  kBehactMsgs,
  /// std_msgs/Bool on `suction_command` (true = on); std_msgs/Bool on `suction_state` (true = the cup
  /// holds an object); the held object's name is not known.
  kStdBool,
};

/// One camera's topics, as ROS names (resolved like every other name).
struct CameraTopics {
  std::string camera;  ///< the cell file's camera name
  std::string color;   ///< sensor_msgs/Image: rgb8, bgr8, rgba8, bgra8 or mono8
  std::string depth;   ///< sensor_msgs/Image: 16UC1 (millimetres) or 32FC1 (metres)
  std::string camera_info;
};

struct RosInterface {
  /// "" (the root) or an absolute namespace such as "/cell1".
  std::string ns;
  std::string joint_states = "joint_states";
  std::string joint_trajectory = "joint_trajectory_controller/joint_trajectory";
  SuctionInterface suction = SuctionInterface::kBehactMsgs;
  std::string suction_command = "suction/command";
  std::string suction_state = "suction/state";
  std::string tf_static = "tf_static";
  /// One entry per camera of the cell file, in its order. Default for camera <name>:
  /// camera/<name>/color/image_raw, camera/<name>/depth/image_raw, camera/<name>/color/camera_info.
  std::vector<CameraTopics> cameras;

  /// The DDS topic of a ROS name: "rt" + the fully qualified name ("joint_states" under "/cell1"
  /// -> "rt/cell1/joint_states"; "/tf_static" -> "rt/tf_static").
  std::string DdsTopic(const std::string& ros_name) const;
  /// The topics of camera `name`; null when the cell file has no such camera.
  const CameraTopics* Camera(const std::string& name) const;
};

/// The defaults for cameras named `camera_names` (what a cell file without a "ros" section gets).
RosInterface DefaultRosInterface(const std::vector<std::string>& camera_names);

/// Reads the `"ros"` section of the cell file at `cell_path` (all keys optional):
///   "ros": { "namespace": "/cell1", "joint_states": "...", "joint_trajectory": "...",
///            "suction": { "interface": "behact_msgs" | "std_msgs/Bool", "command": "...", "state": "..." },
///            "tf_static": "...",
///            "cameras": { "<name>": { "color": "...", "depth": "...", "camera_info": "..." } } }
/// Errors name the file and the key: an invalid ROS name, an unknown suction interface, topics for a
/// camera the cell file does not have, or two roles resolving to the same topic.
StatusOr<RosInterface> LoadRosInterface(const std::string& cell_path);

/// True when `name` is a valid ROS 2 topic name (relative or absolute; letters, digits, '_' and
/// '/' separators; no empty, leading-digit or trailing-slash tokens).
bool IsValidRosName(const std::string& name);

}  // namespace behact::dds
