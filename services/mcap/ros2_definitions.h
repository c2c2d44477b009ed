#pragma once
/// The ROS 2 message definitions (.msg text, as in ROS 2's common_interfaces; field order as in
/// proto/dds/*.idl) of every type BehAct publishes, consumes or records, and their `ros2msg`
/// schema text as rosbag2 writes it into MCAP files: the type's own definition, then for each
/// type it uses (depth first, each once) a line of 80 '=', a line "MSG: pkg/Type" and that
/// type's definition. Readers (Foxglove, @foxglove/rosmsg with {ros2: true}) decode CDR
/// payloads with nothing else.

#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::mcap {

/// The types known here, ROS 2 names ("sensor_msgs/msg/JointState"): sensor_msgs JointState,
/// Image, CameraInfo; trajectory_msgs JointTrajectory; tf2_msgs TFMessage; std_msgs String and
/// Bool; behact_msgs SuctionCommand and SuctionState (with the types they use).
std::vector<std::string> KnownRos2Types();

/// The ros2msg schema text of `type_name` ("sensor_msgs/msg/Image" or "sensor_msgs/Image").
/// NOT_FOUND naming the type when it is not known.
StatusOr<std::string> Ros2MsgSchema(const std::string& type_name);

/// "pkg/msg/Type" for "pkg/Type" or "pkg/msg/Type" (the schema name in MCAP files).
std::string Ros2TypeName(const std::string& type_name);

}  // namespace behact::mcap
