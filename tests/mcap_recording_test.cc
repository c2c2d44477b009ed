// A recording of one job opens the way Foxglove opens it: behact-sim and behact-bridge (with
// --record-dir) run as child processes; StartRecording, two Execute calls, StopRecording with the
// job's JSON as an annotation; then `node tests/node/mcap_check.mjs` reads the file with
// @mcap/core's indexed and stream readers and decodes every message of every channel with
// @foxglove/rosmsg2-serialization. The joint states, /tf, the camera, the trajectories and the
// annotation must have messages, and the checker's counts must equal the bridge's. The RPCs'
// refusals (a path outside the folder, a second start, a stop without a recording, a bad
// annotation) are checked on the way. Skips when a binary, node or the npm packages of tests/node
// are missing (scripts/test installs them).
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <regex>
#include <string>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "services/common/child_process.h"
#include "tests/node_checks.h"

namespace behact {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string BinDir() {
  const char* b = std::getenv("BEHACT_BIN");
  return b ? b : "build/bin";
}

// Domains 200..229, apart from the ranges the other tests pick; the payload test uses the same
// range in-process only.
std::string TestDomain() { return std::to_string(200 + (getpid() + 7) % 30); }

std::unique_ptr<process::ChildProcess> Spawn(const std::string& binary, const std::vector<std::string>& args) {
  auto c = std::make_unique<process::ChildProcess>();
  std::vector<std::string> argv = {BinDir() + "/" + binary};
  argv.insert(argv.end(), args.begin(), args.end());
  process::ChildOptions o;
  o.name = binary;
  o.forward_output = false;
  o.keep_output = true;
  o.merge_stderr = true;
  EXPECT_TRUE(c->Start(argv, o).ok()) << binary;
  return c;
}

v1::ExecuteRequest PoseRequest(double x, double y, double z, bool suction) {
  v1::ExecuteRequest req;
  v1::Pose* p = req.mutable_tool_pose();
  p->mutable_position_m()->set_x(x);
  p->mutable_position_m()->set_y(y);
  p->mutable_position_m()->set_z(z);
  // Tool pointing down: a half turn about x.
  p->mutable_orientation()->set_x(1.0);
  p->mutable_orientation()->set_w(0.0);
  req.set_suction_on(suction);
  return req;
}

template <typename Fn>
grpc::Status Call(Fn fn, int deadline_ms = 5000) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(deadline_ms));
  return fn(&ctx);
}

// A cell's ROS interface as the recording must show it: the topics (ROS names) and the encodings.
struct Cell {
  std::vector<std::string> sim_args, bridge_args;  // --cell and the sim's image encodings
  std::string joint_states, trajectory, suction_command, suction_type, color, depth, color_encoding;
  int color_bytes_per_pixel;
  std::string depth_encoding;
  int depth_bytes_per_pixel;
};

void RecordOneJob(const Cell& cell) {
  for (const char* b : {"behact-sim", "behact-bridge"}) {
    if (access((BinDir() + "/" + b).c_str(), X_OK) != 0) GTEST_SKIP() << BinDir() << "/" << b << " is not built";
  }
  const std::string skip = testing_node::NodeSkipReason();
  if (!skip.empty()) GTEST_SKIP() << skip;

  const std::string dir = ::testing::TempDir() + "/mcap_recording_" + std::to_string(getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string domain = TestDomain();
  std::vector<std::string> sim_args = {"--listen", "127.0.0.1:0", "--dds-domain", domain, "--log-level", "warn"};
  sim_args.insert(sim_args.end(), cell.sim_args.begin(), cell.sim_args.end());
  auto sim = Spawn("behact-sim", sim_args);
  ASSERT_TRUE(sim->WaitForListening(std::chrono::seconds(30)).ok()) << sim->Output();
  std::vector<std::string> bridge_args = {"--listen",     "127.0.0.1:0", "--dds-domain", domain,
                                          "--record-dir", dir,           "--log-level",  "warn"};
  bridge_args.insert(bridge_args.end(), cell.bridge_args.begin(), cell.bridge_args.end());
  auto bridge = Spawn("behact-bridge", bridge_args);
  auto addr = bridge->WaitForListening(std::chrono::seconds(30));
  ASSERT_TRUE(addr.ok()) << addr.status().ToString() << bridge->Output();
  auto stub = v1::RobotBridge::NewStub(grpc::CreateChannel(*addr, grpc::InsecureChannelCredentials()));

  // The arm's states reach the bridge.
  const auto until = Clock::now() + std::chrono::seconds(15);
  grpc::Status observed;
  do {
    v1::ObserveResponse obs;
    observed = Call([&](grpc::ClientContext* c) { return stub->Observe(c, v1::ObserveRequest(), &obs); }, 1000);
    if (!observed.ok()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  } while (!observed.ok() && Clock::now() < until);
  ASSERT_TRUE(observed.ok()) << observed.error_message() << sim->Output() << bridge->Output();

  v1::StopRecordingResponse stopped;
  const auto stop = [&](const v1::StopRecordingRequest& req) {
    stopped.Clear();
    return Call([&](grpc::ClientContext* c) { return stub->StopRecording(c, req, &stopped); });
  };
  EXPECT_EQ(stop(v1::StopRecordingRequest()).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  v1::StartRecordingResponse started;
  const auto start = [&](const std::string& path) {
    v1::StartRecordingRequest req;
    req.set_path(path);
    return Call([&](grpc::ClientContext* c) { return stub->StartRecording(c, req, &started); });
  };
  EXPECT_EQ(start("../escape.mcap").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(start("/tmp/elsewhere.mcap").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(start("job.txt").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  const grpc::Status s = start("job-1.mcap");
  ASSERT_TRUE(s.ok()) << s.error_message();
  const std::string path = started.path();
  EXPECT_EQ(fs::path(path), fs::absolute(dir) / "job-1.mcap");
  EXPECT_EQ(start("job-2.mcap").error_code(), grpc::StatusCode::FAILED_PRECONDITION);

  // One job: two motions, the second switching suction on.
  nlohmann::json steps = nlohmann::json::array();
  v1::Pose reached;  // the tool pose after the last motion
  for (const auto& [req, name] : {std::pair{PoseRequest(0.0, -0.5, 0.25, false), "above"},
                                  std::pair{PoseRequest(0.1, -0.45, 0.2, true), "down"}}) {
    v1::ExecuteResponse resp;
    const grpc::Status e = Call([&](grpc::ClientContext* c) { return stub->Execute(c, req, &resp); }, 30000);
    ASSERT_TRUE(e.ok()) << name << ": " << e.error_message() << bridge->Output();
    steps.push_back({{"behavior", name}, {"position_error_m", resp.position_error_m()}});
    reached = resp.reached_pose();
  }
  const nlohmann::json job = {{"id", "job-1"}, {"text", "two motions"}, {"steps", steps}};

  v1::StopRecordingRequest bad;
  bad.add_annotations()->set_json("{not json");
  EXPECT_EQ(stop(bad).error_code(), grpc::StatusCode::INVALID_ARGUMENT);  // and the recording goes on
  v1::StopRecordingRequest req;
  v1::RecordingAnnotation* a = req.add_annotations();
  a->set_topic("/behact/job");
  a->set_json(job.dump());
  const grpc::Status st = stop(req);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(stopped.path(), path);
  EXPECT_EQ(stopped.bytes(), fs::file_size(path));
  std::map<std::string, uint64_t> counts;
  std::map<std::string, std::string> types;
  for (const v1::RecordedChannel& c : stopped.channels()) {
    counts[c.topic()] = c.messages();
    types[c.topic()] = c.type();
  }
  EXPECT_GT(counts[cell.joint_states], 10u);
  EXPECT_EQ(counts["/tf"], counts[cell.joint_states]);  // one /tf per joint state of the arm
  EXPECT_GE(counts[cell.trajectory], 2u);
  EXPECT_GE(counts[cell.suction_command], 1u);
  EXPECT_EQ(types[cell.suction_command], cell.suction_type);
  EXPECT_GT(counts[cell.color], 0u);
  EXPECT_GT(counts[cell.depth], 0u);
  EXPECT_EQ(counts["/robot_description"], 1u);
  EXPECT_EQ(counts["/behact/job"], 1u);

  std::string out;
  const int code = testing_node::RunNodeCheck("mcap_check.mjs",
                                              {path,
                                               "--require",
                                               cell.joint_states,
                                               "--require",
                                               "/tf",
                                               "--require",
                                               "/tf_static",
                                               "--require",
                                               cell.color,
                                               "--require",
                                               cell.depth,
                                               "--require",
                                               cell.trajectory,
                                               "--require",
                                               "/robot_description",
                                               "--require",
                                               "/behact/job",
                                               "--tf",
                                               "base_link",
                                               "tool_tip"},
                                              &out);
  std::printf("%s", out.c_str());
  ASSERT_EQ(code, 0) << out;
  // The checker's per-channel counts (Foxglove's reader) equal the bridge's.
  const std::regex line(R"(channel (\S+) (\S+) (\d+))");
  int channels = 0;
  for (auto it = std::sregex_iterator(out.begin(), out.end(), line); it != std::sregex_iterator(); ++it, ++channels) {
    EXPECT_EQ(std::stoull((*it)[3]), counts[(*it)[1]]) << (*it)[1];
  }
  EXPECT_EQ(channels, stopped.channels_size());
  // The first frames decode as the cell's 128x128 camera in the encodings the sim was told to use.
  const auto image_line = [](const std::string& topic, const std::string& encoding, int bpp) {
    return "first_image " + topic + " 128x128 " + encoding + " step=" + std::to_string(128 * bpp) +
           " data=" + std::to_string(128 * 128 * bpp) + " frame=front_optical_frame";
  };
  EXPECT_NE(out.find(image_line(cell.color, cell.color_encoding, cell.color_bytes_per_pixel)), std::string::npos)
      << out;
  EXPECT_NE(out.find(image_line(cell.depth, cell.depth_encoding, cell.depth_bytes_per_pixel)), std::string::npos)
      << out;
  // The recorded transforms (/tf from the joint states, the URDF's fixed joints on /tf_static) put
  // the tool where the bridge says the last motion left it: the arm Foxglove draws is the real one.
  std::smatch tf;
  const std::regex tf_line(R"(tf base_link tool_tip (\S+) (\S+) (\S+) (\S+) (\S+) (\S+) (\S+))");
  ASSERT_TRUE(std::regex_search(out, tf, tf_line)) << out;
  const double p[3] = {std::stod(tf[1]), std::stod(tf[2]), std::stod(tf[3])};
  EXPECT_NEAR(p[0], reached.position_m().x(), 1e-3);
  EXPECT_NEAR(p[1], reached.position_m().y(), 1e-3);
  EXPECT_NEAR(p[2], reached.position_m().z(), 1e-3);
  const auto& o = reached.orientation();
  const double dot =
      std::stod(tf[4]) * o.x() + std::stod(tf[5]) * o.y() + std::stod(tf[6]) * o.z() + std::stod(tf[7]) * o.w();
  EXPECT_GT(std::abs(dot), 0.9999) << tf[0];
  // The annotation decodes to the job's JSON.
  EXPECT_NE(out.find("annotation /behact/job " + job.dump()), std::string::npos) << out;

  bridge->Stop(std::chrono::seconds(5));
  sim->Stop(std::chrono::seconds(5));
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

TEST(McapRecordingTest, RecordedJobPassesFoxglovesReaderAndDecoder) {
  RecordOneJob({{},
                {},
                "/joint_states",
                "/joint_trajectory_controller/joint_trajectory",
                "/suction/command",
                "behact_msgs/msg/SuctionCommand",
                "/camera/front/color/image_raw",
                "/camera/front/depth/image_raw",
                "rgb8",
                3,
                "32FC1",
                4});
}

// The UR driver's and RealSense wrapper's names from the cell file's "ros" section, suction as
// std_msgs/Bool, bgr8 colour and 16UC1 depth: the recording carries what is on the wire.
TEST(McapRecordingTest, RecordsTheTopicsAndEncodingsTheCellFileNames) {
  const std::string cell = testing_node::ProjectRoot() + "/configs/cell_ur5e_ros2.json";
  RecordOneJob({{"--cell", cell, "--color-encoding", "bgr8", "--depth-encoding", "16UC1"},
                {"--cell", cell},
                "/joint_states",
                "/scaled_joint_trajectory_controller/joint_trajectory",
                "/suction_gripper/command",
                "std_msgs/msg/Bool",
                "/camera/camera/color/image_raw",
                "/camera/camera/aligned_depth_to_color/image_raw",
                "bgr8",
                3,
                "16UC1",
                2});
}

}  // namespace
}  // namespace behact
