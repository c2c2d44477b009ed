#include "services/dds/ros_interface.h"

#include <cctype>
#include <map>

#include <nlohmann/json.hpp>

#include "services/common/cell_config.h"
#include "services/common/config.h"

namespace behact::dds {

bool IsValidRosName(const std::string& name) {
  if (name.empty() || name == "/") return false;
  size_t i = name[0] == '/' ? 1 : 0;
  if (name.back() == '/') return false;
  bool token_start = true;
  for (; i < name.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(name[i]);
    if (c == '/') {
      if (token_start) return false;  // empty token ("a//b")
      token_start = true;
      continue;
    }
    if (!(std::isalnum(c) || c == '_')) return false;
    if (token_start && std::isdigit(c)) return false;
    token_start = false;
  }
  return true;
}

std::string RosInterface::DdsTopic(const std::string& ros_name) const {
  if (!ros_name.empty() && ros_name[0] == '/') return "rt" + ros_name;
  return "rt" + ns + "/" + ros_name;
}

const CameraTopics* RosInterface::Camera(const std::string& name) const {
  for (const CameraTopics& c : cameras) {
    if (c.camera == name) return &c;
  }
  return nullptr;
}

RosInterface DefaultRosInterface(const std::vector<std::string>& camera_names) {
  RosInterface ros;
  for (const std::string& name : camera_names) {
    const std::string base = "camera/" + name;
    ros.cameras.push_back({name, base + "/color/image_raw", base + "/depth/image_raw", base + "/color/camera_info"});
  }
  return ros;
}

namespace {

Status ReadName(const ConfigReader& r, const std::string& key, std::string* out) {
  Status error;
  *out = r.GetStringOr(key, *out, &error);
  BEHACT_RETURN_IF_ERROR(error);
  if (!IsValidRosName(*out)) {
    return r.Error(key, "'" + *out + "' is not a ROS 2 topic name (letters, digits, '_', '/' separators)");
  }
  return Status::Ok();
}

}  // namespace

StatusOr<RosInterface> LoadRosInterface(const std::string& cell_path) {
  BEHACT_ASSIGN_OR_RETURN(CellConfig cell, LoadCellConfig(cell_path));
  std::vector<std::string> camera_names;
  for (const CameraConfig& c : cell.cameras) camera_names.push_back(c.name);
  RosInterface ros = DefaultRosInterface(camera_names);

  BEHACT_ASSIGN_OR_RETURN(nlohmann::json doc, LoadJsonFile(cell_path));
  const ConfigReader root(doc, cell_path);
  if (!root.Has("ros")) return ros;
  BEHACT_ASSIGN_OR_RETURN(ConfigReader r, root.Child("ros"));

  Status error;
  ros.ns = r.GetStringOr("namespace", "", &error);
  BEHACT_RETURN_IF_ERROR(error);
  if (!ros.ns.empty() && (ros.ns[0] != '/' || !IsValidRosName(ros.ns))) {
    return r.Error("namespace", "'" + ros.ns + "' is not an absolute ROS 2 namespace such as /cell1");
  }
  BEHACT_RETURN_IF_ERROR(ReadName(r, "joint_states", &ros.joint_states));
  BEHACT_RETURN_IF_ERROR(ReadName(r, "joint_trajectory", &ros.joint_trajectory));
  BEHACT_RETURN_IF_ERROR(ReadName(r, "tf_static", &ros.tf_static));
  if (r.Has("suction")) {
    const std::string kind = r.GetStringOr("suction.interface", "behact_msgs", &error);
    BEHACT_RETURN_IF_ERROR(error);
    if (kind == "behact_msgs") {
      ros.suction = SuctionInterface::kBehactMsgs;
    } else if (kind == "std_msgs/Bool") {
      ros.suction = SuctionInterface::kStdBool;
    } else {
      return r.Error("suction.interface", "'" + kind + "' is not one of behact_msgs, std_msgs/Bool");
    }
    BEHACT_RETURN_IF_ERROR(ReadName(r, "suction.command", &ros.suction_command));
    BEHACT_RETURN_IF_ERROR(ReadName(r, "suction.state", &ros.suction_state));
  }
  if (const nlohmann::json* cams = r.Find("cameras")) {
    if (!cams->is_object()) return r.Error("cameras", "expected an object keyed by camera name");
    for (auto it = cams->begin(); it != cams->end(); ++it) {
      CameraTopics* topics = nullptr;
      for (CameraTopics& c : ros.cameras) {
        if (c.camera == it.key()) topics = &c;
      }
      const std::string key = "cameras." + it.key();
      if (!topics) return r.Error(key, "the cell file has no camera named '" + it.key() + "'");
      BEHACT_RETURN_IF_ERROR(ReadName(r, key + ".color", &topics->color));
      BEHACT_RETURN_IF_ERROR(ReadName(r, key + ".depth", &topics->depth));
      BEHACT_RETURN_IF_ERROR(ReadName(r, key + ".camera_info", &topics->camera_info));
    }
  }

  // Two roles on one DDS topic would mix types or directions: refuse it by name.
  std::map<std::string, std::string> used;
  const auto claim = [&](const std::string& role, const std::string& name) -> Status {
    const std::string topic = ros.DdsTopic(name);
    auto [it, inserted] = used.emplace(topic, role);
    if (!inserted) return r.Error(role, "resolves to " + topic + ", already used by '" + it->second + "'");
    return Status::Ok();
  };
  BEHACT_RETURN_IF_ERROR(claim("joint_states", ros.joint_states));
  BEHACT_RETURN_IF_ERROR(claim("joint_trajectory", ros.joint_trajectory));
  BEHACT_RETURN_IF_ERROR(claim("suction.command", ros.suction_command));
  BEHACT_RETURN_IF_ERROR(claim("suction.state", ros.suction_state));
  BEHACT_RETURN_IF_ERROR(claim("tf_static", ros.tf_static));
  for (const CameraTopics& c : ros.cameras) {
    BEHACT_RETURN_IF_ERROR(claim("cameras." + c.camera + ".color", c.color));
    BEHACT_RETURN_IF_ERROR(claim("cameras." + c.camera + ".depth", c.depth));
    BEHACT_RETURN_IF_ERROR(claim("cameras." + c.camera + ".camera_info", c.camera_info));
  }
  return ros;
}

}  // namespace behact::dds
