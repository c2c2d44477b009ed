#include "services/mcap/ros2_definitions.h"

#include <functional>
#include <set>

namespace behact::mcap {
namespace {

struct MsgDef {
  const char* name;               // "pkg/Type", as a dependency is named after "MSG: "
  const char* text;               // the .msg definition
  std::vector<const char*> uses;  // the types its fields use, in field order
};

// Definitions as ROS 2 ships them (comments shortened); complex fields name their package
// unless it is the type's own, as the ROS 2 .msg files do.
const std::vector<MsgDef>& Definitions() {
  static const std::vector<MsgDef> defs = {
      {"builtin_interfaces/Time",
       "# Time since the Unix epoch.\n"
       "int32 sec\n"
       "uint32 nanosec\n",
       {}},
      {"builtin_interfaces/Duration",
       "int32 sec\n"
       "uint32 nanosec\n",
       {}},
      {"std_msgs/Header",
       "# Standard metadata for higher-level stamped data types.\n"
       "builtin_interfaces/Time stamp\n"
       "string frame_id\n",
       {"builtin_interfaces/Time"}},
      {"std_msgs/String", "string data\n", {}},
      {"std_msgs/Bool", "bool data\n", {}},
      {"sensor_msgs/JointState",
       "std_msgs/Header header\n"
       "\n"
       "string[] name\n"
       "float64[] position\n"
       "float64[] velocity\n"
       "float64[] effort\n",
       {"std_msgs/Header"}},
      {"sensor_msgs/Image",
       "std_msgs/Header header\n"
       "\n"
       "uint32 height\n"
       "uint32 width\n"
       "string encoding\n"
       "uint8 is_bigendian\n"
       "uint32 step\n"
       "uint8[] data\n",
       {"std_msgs/Header"}},
      {"sensor_msgs/RegionOfInterest",
       "uint32 x_offset\n"
       "uint32 y_offset\n"
       "uint32 height\n"
       "uint32 width\n"
       "bool do_rectify\n",
       {}},
      {"sensor_msgs/CameraInfo",
       "std_msgs/Header header\n"
       "\n"
       "uint32 height\n"
       "uint32 width\n"
       "string distortion_model\n"
       "float64[] d\n"
       "float64[9]  k\n"
       "float64[9]  r\n"
       "float64[12] p\n"
       "uint32 binning_x\n"
       "uint32 binning_y\n"
       "RegionOfInterest roi\n",
       {"std_msgs/Header", "sensor_msgs/RegionOfInterest"}},
      {"trajectory_msgs/JointTrajectoryPoint",
       "float64[] positions\n"
       "float64[] velocities\n"
       "float64[] accelerations\n"
       "float64[] effort\n"
       "builtin_interfaces/Duration time_from_start\n",
       {"builtin_interfaces/Duration"}},
      {"trajectory_msgs/JointTrajectory",
       "std_msgs/Header header\n"
       "\n"
       "string[] joint_names\n"
       "JointTrajectoryPoint[] points\n",
       {"std_msgs/Header", "trajectory_msgs/JointTrajectoryPoint"}},
      {"geometry_msgs/Vector3",
       "float64 x\n"
       "float64 y\n"
       "float64 z\n",
       {}},
      {"geometry_msgs/Quaternion",
       "float64 x 0\n"
       "float64 y 0\n"
       "float64 z 0\n"
       "float64 w 1\n",
       {}},
      {"geometry_msgs/Transform",
       "Vector3 translation\n"
       "Quaternion rotation\n",
       {"geometry_msgs/Vector3", "geometry_msgs/Quaternion"}},
      {"geometry_msgs/TransformStamped",
       "std_msgs/Header header\n"
       "string child_frame_id\n"
       "Transform transform\n",
       {"std_msgs/Header", "geometry_msgs/Transform"}},
      {"tf2_msgs/TFMessage", "geometry_msgs/TransformStamped[] transforms\n", {"geometry_msgs/TransformStamped"}},
      {"behact_msgs/SuctionCommand",
       "# Switches the suction cup of the tool on or off.\n"
       "std_msgs/Header header\n"
       "bool on\n",
       {"std_msgs/Header"}},
      {"behact_msgs/SuctionState",
       "std_msgs/Header header\n"
       "bool on\n"
       "# True when the cup is sealed on an object (vacuum reached).\n"
       "bool holding\n"
       "string held_object\n",
       {"std_msgs/Header"}},
  };
  return defs;
}

const MsgDef* Find(const std::string& short_name) {
  for (const MsgDef& d : Definitions()) {
    if (short_name == d.name) return &d;
  }
  return nullptr;
}

// "pkg/msg/Type" -> "pkg/Type".
std::string ShortName(const std::string& name) {
  const size_t a = name.find('/');
  if (a == std::string::npos) return name;
  const size_t b = name.find('/', a + 1);
  if (b == std::string::npos) return name;
  if (name.compare(a + 1, b - a - 1, "msg") != 0) return name;
  return name.substr(0, a) + name.substr(b);
}

}  // namespace

std::vector<std::string> KnownRos2Types() {
  return {"sensor_msgs/msg/JointState",  "sensor_msgs/msg/Image",
          "sensor_msgs/msg/CameraInfo",  "trajectory_msgs/msg/JointTrajectory",
          "tf2_msgs/msg/TFMessage",      "std_msgs/msg/String",
          "std_msgs/msg/Bool",           "behact_msgs/msg/SuctionCommand",
          "behact_msgs/msg/SuctionState"};
}

std::string Ros2TypeName(const std::string& type_name) {
  const std::string s = ShortName(type_name);
  const size_t a = s.find('/');
  if (a == std::string::npos) return s;
  return s.substr(0, a) + "/msg" + s.substr(a);
}

StatusOr<std::string> Ros2MsgSchema(const std::string& type_name) {
  const MsgDef* root = Find(ShortName(type_name));
  if (!root) return NotFoundError("no ROS 2 message definition for '" + type_name + "'");
  std::string out = root->text;
  std::set<std::string> seen = {root->name};
  const std::function<void(const MsgDef&)> add_uses = [&](const MsgDef& d) {
    for (const char* use : d.uses) {
      if (!seen.insert(use).second) continue;
      const MsgDef* dep = Find(use);
      if (!dep) continue;  // every dependency above is defined; kept total for safety
      out += std::string(80, '=') + "\nMSG: " + dep->name + "\n" + dep->text;
      add_uses(*dep);
    }
  };
  add_uses(*root);
  return out;
}

}  // namespace behact::mcap
