// One payload of every ROS 2 type BehAct publishes, consumes or records, captured as Cyclone DDS
// puts it on the wire (a writer's sample taken by a reader with dds_takecdr), is decoded by
// @foxglove/rosmsg2-serialization in Node (tests/node/ros2_payloads_check.mjs) and compared field
// by field with the values written; every field holds a non-default value. The recorder's own
// serialisation (SerializeCdr) must give the same bytes. Skips when node or the npm packages of
// tests/node are missing (scripts/test installs them).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "behact_msgs.h"
#include "robot_bridge/recorder.h"
#include "sensor_msgs.h"
#include "services/dds/participant.h"
#include "services/mcap/ros2_definitions.h"
#include "std_msgs.h"
#include "tests/node_checks.h"
#include "tf2_msgs.h"
#include "trajectory_msgs.h"

namespace behact {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

// Domains 200..229: apart from the ranges the other tests pick.
uint32_t TestDomain() { return 200 + static_cast<uint32_t>(getpid() % 30); }

const builtin_interfaces_msg_dds__Time_ kStamp = {1700000123, 456789012};

json HeaderJson(const char* frame) {
  return {{"stamp", {{"sec", kStamp.sec}, {"nanosec", kStamp.nanosec}}}, {"frame_id", frame}};
}
std_msgs_msg_dds__Header_ Header(const char* frame) { return {kStamp, const_cast<char*>(frame)}; }

dds_sequence_double Doubles(std::vector<double>& v) {
  return {static_cast<uint32_t>(v.size()), static_cast<uint32_t>(v.size()), v.data(), false};
}

struct Case {
  std::string name;  // file stem
  std::string type;  // ROS 2 type
  const dds_topic_descriptor_t* desc;
  const void* sample;
  json expected;
};

class Capture {
 public:
  explicit Capture(dds_entity_t participant) : pp_(participant) {}

  // Writes `sample` on its own topic and returns the bytes a reader takes.
  std::vector<uint8_t> RoundTrip(const Case& c) {
    const std::string name = "rt/behact_payload_test_" + std::to_string(getpid()) + "/" + c.name;
    dds::Entity topic(dds_create_topic(pp_, c.desc, name.c_str(), nullptr, nullptr));
    EXPECT_TRUE(topic) << name;
    dds_qos_t* qos = dds::CreateCommandQos(10);
    dds::Entity reader(dds_create_reader(pp_, topic.get(), qos, nullptr));
    dds::Entity writer(dds_create_writer(pp_, topic.get(), qos, nullptr));
    dds_delete_qos(qos);
    EXPECT_TRUE(reader && writer);
    EXPECT_EQ(dds_write(writer.get(), c.sample), DDS_RETCODE_OK);
    std::vector<uint8_t> bytes;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (bytes.empty() && std::chrono::steady_clock::now() < until) {
      ddsi_serdata* sd[1] = {nullptr};
      dds_sample_info_t info;
      if (dds_takecdr(reader.get(), sd, 1, &info, 0) == 1) {
        if (info.valid_data) {
          bytes.resize(ddsi_serdata_size(sd[0]));
          ddsi_serdata_to_ser(sd[0], 0, bytes.size(), bytes.data());
        }
        ddsi_serdata_unref(sd[0]);
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
    }
    return bytes;
  }

 private:
  dds_entity_t pp_;
};

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f << bytes;
}

TEST(Ros2PayloadDecodeTest, FoxgloveDecodesEveryTypeFieldByField) {
  const std::string skip = testing_node::NodeSkipReason();
  if (!skip.empty()) GTEST_SKIP() << skip;

  char j1[] = "shoulder_pan_joint", j2[] = "shoulder_lift_joint", j3[] = "elbow_joint", j4[] = "wrist_1_joint",
       j5[] = "wrist_2_joint", j6[] = "wrist_3_joint";
  std::vector<char*> joint_ptrs = {j1, j2, j3, j4, j5, j6};
  const json joint_names = {j1, j2, j3, j4, j5, j6};
  const dds_sequence_string names = {6, 6, joint_ptrs.data(), false};

  std::vector<double> pos = {0.125, -1.5, 2.25, -0.75, 1.0625, -3.0}, vel = {0.5, -0.25, 0.0625, 1.5, -2.0, 0.03125},
                      eff = {10.5, -20.25, 5.0, 1.75, -0.5, 0.015625};
  sensor_msgs_msg_dds__JointState_ joint_state{Header("base_link"), names, Doubles(pos), Doubles(vel), Doubles(eff)};

  std::vector<uint8_t> pixels(18);
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<uint8_t>(i * 13 + 1);
  char rgb8[] = "rgb8";
  sensor_msgs_msg_dds__Image_ image{
      Header("front_optical_frame"),
      2,
      3,
      rgb8,
      1,
      9,
      {static_cast<uint32_t>(pixels.size()), static_cast<uint32_t>(pixels.size()), pixels.data(), false}};

  std::vector<double> d = {-0.25, 0.125, 0.001, -0.002, 0.0625};
  char plumb_bob[] = "plumb_bob";
  sensor_msgs_msg_dds__CameraInfo_ info{};
  info.header = Header("front_optical_frame");
  info.height = 480;
  info.width = 640;
  info.distortion_model = plumb_bob;
  info.d = Doubles(d);
  json k = json::array(), r = json::array(), p = json::array();
  for (int i = 0; i < 9; ++i) {
    info.k[i] = 100.5 + i;
    info.r[i] = i % 4 == 0 ? 1.0 : 0.25 * i;
    k.push_back(info.k[i]);
    r.push_back(info.r[i]);
  }
  for (int i = 0; i < 12; ++i) {
    info.p[i] = -50.25 + 3 * i;
    p.push_back(info.p[i]);
  }
  info.binning_x = 2;
  info.binning_y = 3;
  info.roi = {4, 5, 6, 7, true};

  std::vector<double> p0[4] = {{0.1, 0.2, 0.3, 0.4, 0.5, 0.6},
                               {1.1, 1.2, 1.3, 1.4, 1.5, 1.6},
                               {-0.1, -0.2, -0.3, -0.4, -0.5, -0.6},
                               {7.5, 8.5, 9.5, 10.5, 11.5, 12.5}};
  std::vector<double> p1[4] = {{2.1, 2.2, 2.3, 2.4, 2.5, 2.6},
                               {0.01, 0.02, 0.03, 0.04, 0.05, 0.06},
                               {3.5, -3.5, 3.25, -3.25, 3.125, -3.125},
                               {0.75, 0.5, 0.25, -0.25, -0.5, -0.75}};
  std::vector<trajectory_msgs_msg_dds__JointTrajectoryPoint_> points = {
      {Doubles(p0[0]), Doubles(p0[1]), Doubles(p0[2]), Doubles(p0[3]), {0, 250000000}},
      {Doubles(p1[0]), Doubles(p1[1]), Doubles(p1[2]), Doubles(p1[3]), {1, 500000001}}};
  trajectory_msgs_msg_dds__JointTrajectory_ trajectory{
      Header("base_link"),
      names,
      {static_cast<uint32_t>(points.size()), static_cast<uint32_t>(points.size()), points.data(), false}};
  json points_json = json::array();
  for (const auto* pt : {&p0, &p1}) {
    const bool first = pt == &p0;
    points_json.push_back({{"positions", (*pt)[0]},
                           {"velocities", (*pt)[1]},
                           {"accelerations", (*pt)[2]},
                           {"effort", (*pt)[3]},
                           {"time_from_start", {{"sec", first ? 0 : 1}, {"nanosec", first ? 250000000 : 500000001}}}});
  }

  char base[] = "base_link", shoulder[] = "shoulder_link", tool[] = "tool_tip", wrist[] = "wrist_3_link";
  std::vector<geometry_msgs_msg_dds__TransformStamped_> transforms = {
      {{kStamp, base}, shoulder, {{0.01, -0.02, 0.163}, {0.0, 0.0, 0.38268343236508978, 0.92387953251128674}}},
      {{kStamp, wrist}, tool, {{-0.5, 0.25, 0.12}, {0.5, -0.5, 0.5, 0.5}}}};
  tf2_msgs_msg_dds__TFMessage_ tf{
      {static_cast<uint32_t>(transforms.size()), static_cast<uint32_t>(transforms.size()), transforms.data(), false}};
  json transforms_json = json::array();
  for (const auto& t : transforms) {
    transforms_json.push_back(
        {{"header", {{"stamp", {{"sec", kStamp.sec}, {"nanosec", kStamp.nanosec}}}, {"frame_id", t.header.frame_id}}},
         {"child_frame_id", t.child_frame_id},
         {"transform",
          {{"translation",
            {{"x", t.transform.translation.x}, {"y", t.transform.translation.y}, {"z", t.transform.translation.z}}},
           {"rotation",
            {{"x", t.transform.rotation.x},
             {"y", t.transform.rotation.y},
             {"z", t.transform.rotation.z},
             {"w", t.transform.rotation.w}}}}}});
  }

  char text[] = "{\"job\": \"j-1\", \"note\": \"caf\xc3\xa9 \xe2\x9c\x93\"}";
  std_msgs_msg_dds__String_ str{text};
  std_msgs_msg_dds__Bool_ boolean{true};
  behact_msgs_msg_dds__SuctionCommand_ suction_command{Header("tool_tip"), true};
  char poker[] = "poker";
  behact_msgs_msg_dds__SuctionState_ suction_state{Header("tool_tip"), true, true, poker};

  const std::vector<Case> cases = {
      {"joint_state",
       "sensor_msgs/msg/JointState",
       &sensor_msgs_msg_dds__JointState__desc,
       &joint_state,
       {{"header", HeaderJson("base_link")},
        {"name", joint_names},
        {"position", pos},
        {"velocity", vel},
        {"effort", eff}}},
      {"image",
       "sensor_msgs/msg/Image",
       &sensor_msgs_msg_dds__Image__desc,
       &image,
       {{"header", HeaderJson("front_optical_frame")},
        {"height", 2},
        {"width", 3},
        {"encoding", "rgb8"},
        {"is_bigendian", 1},
        {"step", 9},
        {"data", pixels}}},
      {"camera_info",
       "sensor_msgs/msg/CameraInfo",
       &sensor_msgs_msg_dds__CameraInfo__desc,
       &info,
       {{"header", HeaderJson("front_optical_frame")},
        {"height", 480},
        {"width", 640},
        {"distortion_model", "plumb_bob"},
        {"d", d},
        {"k", k},
        {"r", r},
        {"p", p},
        {"binning_x", 2},
        {"binning_y", 3},
        {"roi", {{"x_offset", 4}, {"y_offset", 5}, {"height", 6}, {"width", 7}, {"do_rectify", true}}}}},
      {"joint_trajectory",
       "trajectory_msgs/msg/JointTrajectory",
       &trajectory_msgs_msg_dds__JointTrajectory__desc,
       &trajectory,
       {{"header", HeaderJson("base_link")}, {"joint_names", joint_names}, {"points", points_json}}},
      {"tf", "tf2_msgs/msg/TFMessage", &tf2_msgs_msg_dds__TFMessage__desc, &tf, {{"transforms", transforms_json}}},
      {"string", "std_msgs/msg/String", &std_msgs_msg_dds__String__desc, &str, {{"data", text}}},
      {"bool", "std_msgs/msg/Bool", &std_msgs_msg_dds__Bool__desc, &boolean, {{"data", true}}},
      {"suction_command",
       "behact_msgs/msg/SuctionCommand",
       &behact_msgs_msg_dds__SuctionCommand__desc,
       &suction_command,
       {{"header", HeaderJson("tool_tip")}, {"on", true}}},
      {"suction_state",
       "behact_msgs/msg/SuctionState",
       &behact_msgs_msg_dds__SuctionState__desc,
       &suction_state,
       {{"header", HeaderJson("tool_tip")}, {"on", true}, {"holding", true}, {"held_object", "poker"}}},
  };
  // Every type the recorder writes has a case.
  for (const std::string& type : mcap::KnownRos2Types()) {
    EXPECT_TRUE(std::any_of(cases.begin(), cases.end(), [&](const Case& c) { return c.type == type; })) << type;
  }

  const std::string dir = ::testing::TempDir() + "/ros2_payloads_" + std::to_string(getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto pp = dds::CreateParticipant(TestDomain());
  ASSERT_TRUE(pp.ok()) << pp.status().ToString();
  Capture capture(pp->get());
  for (const Case& c : cases) {
    const std::vector<uint8_t> wire = capture.RoundTrip(c);
    ASSERT_GE(wire.size(), 4u) << c.type << ": nothing taken";
    EXPECT_EQ(wire[0], 0x00) << c.type;
    EXPECT_EQ(wire[1], 0x01) << c.type << ": not little-endian plain CDR";
    // The recorder's serialisation of a sample is the wire's (up to the final alignment padding).
    const std::vector<uint8_t> ours = bridge::SerializeCdr(c.desc, c.sample);
    ASSERT_LE(ours.size(), wire.size()) << c.type;
    EXPECT_LT(wire.size() - ours.size(), 4u) << c.type;
    EXPECT_TRUE(std::equal(ours.begin() + 4, ours.end(), wire.begin() + 4)) << c.type;
    auto schema = mcap::Ros2MsgSchema(c.type);
    ASSERT_TRUE(schema.ok()) << c.type;
    WriteFile(dir + "/" + c.name + ".cdr", std::string(wire.begin(), wire.end()));
    WriteFile(dir + "/" + c.name + ".msg", *schema);
    WriteFile(
        dir + "/" + c.name + ".json",
        json{{"type", c.type}, {"payload", c.name + ".cdr"}, {"schema", c.name + ".msg"}, {"expected", c.expected}}
            .dump(2));
  }
  std::string out;
  const int code = testing_node::RunNodeCheck("ros2_payloads_check.mjs", {dir}, &out);
  EXPECT_EQ(code, 0) << out;
  std::printf("%s", out.c_str());
  for (const Case& c : cases) EXPECT_NE(out.find("ok " + c.type + " "), std::string::npos) << c.type << "\n" << out;
  // The standard types were also decoded with the ROS 2 Humble definitions of rosmsg-msgs-common.
  for (const char* type : {"sensor_msgs/msg/JointState", "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo",
                           "trajectory_msgs/msg/JointTrajectory", "tf2_msgs/msg/TFMessage"}) {
    const size_t at = out.find(std::string("ok ") + type + " ");
    ASSERT_NE(at, std::string::npos) << type;
    EXPECT_NE(out.substr(at, out.find('\n', at) - at).find("ros2humble"), std::string::npos) << type;
  }
  if (code == 0 && !HasFailure()) fs::remove_all(dir);
}

}  // namespace
}  // namespace behact
