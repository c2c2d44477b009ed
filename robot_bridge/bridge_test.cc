// The bridge end to end in one process: gRPC client -> RobotBridge -> DDS -> fake arm.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <future>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "robot_bridge/bridge.h"
#include "robot_bridge/testing/fake_arm.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "services/dds/participant.h"
#include "services/kinematics/ik_solver.h"
#include "services/wire/wire.h"

namespace behact::bridge {
namespace {

using Clock = std::chrono::steady_clock;

// A DDS domain of this test process's own.
uint32_t TestDomain() { return 150 + static_cast<uint32_t>(getpid() % 80); }

Eigen::Isometry3d TopDownPose(const Eigen::Vector3d& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.translation() = p;
  return T;
}

class BridgeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    (void)log::Init("bridge_test", "warn");
    BridgeOptions options;
    options.dds_domain = TestDomain();
    auto bridge = Bridge::Create(options);
    ASSERT_TRUE(bridge.ok()) << bridge.status().ToString();
    bridge_ = bridge->release();

    IkSolver ik(&bridge_->model());
    JointVector seed;
    seed << -M_PI / 2, -M_PI / 2, M_PI / 2, -M_PI / 2, -M_PI / 2, 0;
    JointVector home = seed;
    bool found = false;
    for (double q2 : {-1.0, -1.5, -0.5, -2.0, -2.5}) {
      for (double q3 : {1.5, -1.5, 2.5, -2.5}) {
        if (found) break;
        seed << -M_PI / 2, q2, q3, -M_PI / 2, -M_PI / 2, 0;
        auto r = ik.Solve(TopDownPose({0.0, -0.5, 0.2}), seed);
        if (r.ok() && bridge_->executor().checker().IsValid(r->q)) {
          home = r->q;
          found = true;
        }
      }
    }
    ASSERT_TRUE(found) << "no collision-free home pose";

    testing::FakeArmOptions arm;
    arm.domain_id = TestDomain();
    arm.joint_names = bridge_->model().joint_names();
    arm.initial_position_rad = home;
    testing::FakeArmCamera cam;
    cam.T_base_camera.translation() = Eigen::Vector3d(0.1, -1.2, 0.6);
    arm.cameras.push_back(cam);
    auto fake = testing::FakeArm::Create(arm);
    ASSERT_TRUE(fake.ok()) << fake.status().ToString();
    fake_ = fake->release();

    auto server = StartBridgeServer(&bridge_->service(), "127.0.0.1:0", &port_);
    ASSERT_TRUE(server.ok()) << server.status().ToString();
    server_ = server->release();

    // Bounded wait for discovery both ways.
    const auto until = Clock::now() + std::chrono::seconds(10);
    while (!bridge_->arm().Snapshot().has_joint_state && Clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ASSERT_TRUE(bridge_->arm().Snapshot().has_joint_state);
    ASSERT_TRUE(bridge_->arm().WaitForCommandSubscribers(std::chrono::seconds(10)));
  }

  static void TearDownTestSuite() {
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    delete server_;
    delete fake_;
    delete bridge_;
  }

  void SetUp() override {
    stub_ = v1::RobotBridge::NewStub(
        grpc::CreateChannel("127.0.0.1:" + std::to_string(port_), grpc::InsecureChannelCredentials()));
    WaitForStates();
  }

  static void WaitForStates() {
    const auto until = Clock::now() + std::chrono::seconds(10);
    while (Clock::now() < until) {
      if (Clock::now() - bridge_->arm().Snapshot().joint_received < std::chrono::milliseconds(50)) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }

  grpc::Status Execute(const v1::ExecuteRequest& req, v1::ExecuteResponse* resp, double deadline_s = 30.0) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::milliseconds(static_cast<int64_t>(deadline_s * 1000)));
    return stub_->Execute(&ctx, req, resp);
  }

  static v1::ExecuteRequest PoseRequest(const Eigen::Isometry3d& T, bool suction, double speed = 1.0) {
    v1::ExecuteRequest req;
    *req.mutable_tool_pose() = wire::ToProto(T);
    req.set_suction_on(suction);
    req.set_speed_scale(speed);
    return req;
  }

  // Starts a slow Execute on another thread and waits until the arm got its trajectory.
  std::future<grpc::Status> StartSlowMotion(const Eigen::Vector3d& to) {
    const int before = fake_->trajectories_received();
    auto f = std::async(std::launch::async, [this, to] {
      v1::ExecuteResponse resp;
      return Execute(PoseRequest(TopDownPose(to), false, 0.05), &resp);
    });
    const auto until = Clock::now() + std::chrono::seconds(10);
    while (fake_->trajectories_received() == before && Clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    EXPECT_GT(fake_->trajectories_received(), before);
    return f;
  }

  static Bridge* bridge_;
  static testing::FakeArm* fake_;
  static grpc::Server* server_;
  static int port_;
  std::unique_ptr<v1::RobotBridge::Stub> stub_;
};

Bridge* BridgeTest::bridge_ = nullptr;
testing::FakeArm* BridgeTest::fake_ = nullptr;
grpc::Server* BridgeTest::server_ = nullptr;
int BridgeTest::port_ = 0;

TEST_F(BridgeTest, GetCellInfoDescribesTheGridArmAndCameras) {
  grpc::ClientContext ctx;
  v1::CellInfo info;
  ASSERT_TRUE(stub_->GetCellInfo(&ctx, v1::GetCellInfoRequest(), &info).ok());
  EXPECT_EQ(info.grid().dims().x(), 100);
  EXPECT_DOUBLE_EQ(info.grid().rotation_resolution_deg(), 5.0);
  ASSERT_EQ(info.joint_names_size(), 6);
  EXPECT_EQ(info.joint_names(0), "shoulder_pan_joint");
  ASSERT_EQ(info.camera_names_size(), 1);
  EXPECT_EQ(info.camera_names(0), "front");
}

TEST_F(BridgeTest, ObserveReturnsFramesWithCalibrationFromTheWire) {
  v1::ObserveResponse resp;
  // camera_info and tf_static arrive beside the first images; poll (bounded) until both did.
  for (int i = 0; i < 100; ++i) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ObserveRequest req;
    req.set_min_stamp_ns(resp.observation().stamp_ns());
    ASSERT_TRUE(stub_->Observe(&ctx, req, &resp).ok());
    ASSERT_EQ(resp.observation().frames_size(), 1);
    const auto& f = resp.observation().frames(0);
    if (f.intrinsics().fx() == 20.0 && std::abs(f.base_from_camera().position_m().y() + 1.2) < 1e-9) break;
  }
  const auto& f = resp.observation().frames(0);
  EXPECT_EQ(f.camera_name(), "front");
  EXPECT_EQ(f.intrinsics().width(), 16u);
  EXPECT_EQ(f.intrinsics().height(), 12u);
  EXPECT_DOUBLE_EQ(f.intrinsics().fx(), 20.0);
  EXPECT_EQ(f.rgb().size(), 16u * 12u * 3u);
  EXPECT_EQ(f.depth_m().size(), 16u * 12u * 4u);
  EXPECT_NEAR(f.base_from_camera().position_m().y(), -1.2, 1e-9);
  float d;
  std::memcpy(&d, f.depth_m().data(), 4);
  EXPECT_FLOAT_EQ(d, 0.75f);
  EXPECT_EQ(resp.observation().joint_positions_rad_size(), 6);
  EXPECT_GT(resp.observation().stamp_ns(), 0);
}

TEST_F(BridgeTest, MalformedActionsAreInvalidArgumentAndNothingMoves) {
  const int trajectories = fake_->trajectories_received();
  const int suction = fake_->suction_commands_received();
  v1::ExecuteResponse resp;

  v1::ExecuteRequest nan_pose = PoseRequest(TopDownPose({0.0, -0.5, 0.1}), false);
  nan_pose.mutable_tool_pose()->mutable_position_m()->set_x(std::nan(""));
  EXPECT_EQ(Execute(nan_pose, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  const auto action = [](int x, int y, int z, int roll, int pitch, int yaw) {
    v1::ExecuteRequest req;
    auto* a = req.mutable_action();
    a->mutable_voxel()->set_x(x);
    a->mutable_voxel()->set_y(y);
    a->mutable_voxel()->set_z(z);
    a->mutable_rotation()->set_roll(roll);
    a->mutable_rotation()->set_pitch(pitch);
    a->mutable_rotation()->set_yaw(yaw);
    return req;
  };
  grpc::Status s = Execute(action(100, 50, 50, 0, 36, 36), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("outside the 100x100x100 grid"), std::string::npos) << s.error_message();
  EXPECT_EQ(Execute(action(50, -1, 50, 0, 36, 36), &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  s = Execute(action(50, 50, 50, 72, 36, 36), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("rotation bins"), std::string::npos) << s.error_message();
  EXPECT_EQ(Execute(action(50, 50, 50, 0, -1, 36), &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  v1::ExecuteRequest fast = action(50, 50, 50, 0, 36, 36);
  fast.set_speed_scale(1.5);
  EXPECT_EQ(Execute(fast, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::ExecuteRequest planner = action(50, 50, 50, 0, 36, 36);
  planner.set_planner("NoSuchPlanner");
  EXPECT_EQ(Execute(planner, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(Execute(v1::ExecuteRequest(), &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  EXPECT_EQ(fake_->trajectories_received(), trajectories);
  EXPECT_EQ(fake_->suction_commands_received(), suction);
}

TEST_F(BridgeTest, OutOfWorkspaceAndCollidingTargetsAreRefusedBeforeMoving) {
  const int trajectories = fake_->trajectories_received();
  v1::ExecuteResponse resp;
  grpc::Status s = Execute(PoseRequest(TopDownPose({1.0, -0.5, 0.1}), false), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(s.error_message().find("outside the workspace"), std::string::npos) << s.error_message();

  // The cup pointing up at the bottom of the workspace: the wrist would be under the table.
  Eigen::Isometry3d up = Eigen::Isometry3d::Identity();
  up.translation() = Eigen::Vector3d(0.0, -0.5, 0.01);
  s = Execute(PoseRequest(up, false), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_TRUE(s.error_message().find("colliding") != std::string::npos ||
              s.error_message().find("unreachable") != std::string::npos)
      << s.error_message();
  EXPECT_EQ(fake_->trajectories_received(), trajectories);
}

TEST_F(BridgeTest, ExecuteActionReachesTheVoxelAndGrips) {
  const CellConfig& cell = bridge_->cell();
  auto voxel = cell.grid().PointToIndex({0.1, -0.45, 0.1});
  ASSERT_TRUE(voxel.ok());
  auto bins = cell.rotation_binner().QuaternionToBins(Eigen::Quaterniond(TopDownPose({0, 0, 0}).linear()));
  ASSERT_TRUE(bins.ok());
  Action a;
  a.voxel = *voxel;
  a.rotation_bins = *bins;
  a.suction_on = true;
  v1::ExecuteRequest req;
  *req.mutable_action() = wire::ToProto(a);
  v1::ExecuteResponse resp;
  grpc::Status s = Execute(req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const Eigen::Vector3d center = *cell.grid().IndexToCenter(*voxel);
  EXPECT_NEAR(resp.target_pose().position_m().x(), center.x(), 1e-9);
  EXPECT_LT(resp.position_error_m(), 1e-3);
  EXPECT_LT(resp.orientation_error_rad(), 1e-2);
  EXPECT_TRUE(resp.suction_on());
  EXPECT_TRUE(resp.holding());
  EXPECT_GE(resp.waypoints(), 2);
  EXPECT_GT(resp.timings().motion_ms(), 0.0);
  EXPECT_GE(resp.timings().total_ms(), resp.timings().motion_ms());

  // Suction off at another pose, at half speed: the published trajectory honours the limits.
  resp.Clear();
  s = Execute(PoseRequest(TopDownPose({-0.1, -0.6, 0.15}), false, 0.5), &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_FALSE(resp.holding());
  const JointTrajectory t = fake_->last_trajectory();
  ASSERT_FALSE(t.points.empty());
  const TimingLimits limits = bridge_->executor().Limits(0.5);
  for (const TrajectoryPoint& p : t.points) {
    for (int j = 0; j < kArmDof; ++j) {
      EXPECT_LE(std::abs(p.velocity[j]), limits.max_velocity_rad_s[j] + 1e-6);
      EXPECT_LE(std::abs(p.acceleration[j]), limits.max_acceleration_rad_s2[j] + 1e-6);
    }
  }
}

TEST_F(BridgeTest, StopHaltsTheArmAndAbortsTheExecute) {
  const int stops = fake_->stops_received();
  auto motion = StartSlowMotion({0.3, -0.3, 0.25});
  grpc::ClientContext ctx;
  v1::StopResponse stop;
  ASSERT_TRUE(stub_->Stop(&ctx, v1::StopRequest(), &stop).ok());
  EXPECT_TRUE(stop.was_moving());
  const grpc::Status s = motion.get();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ABORTED) << s.error_message();
  EXPECT_GT(fake_->stops_received(), stops);
  // The arm holds where it was stopped, short of the goal.
  const Eigen::Vector3d tool = bridge_->model().ForwardKinematics(fake_->position()).translation();
  EXPECT_GT((tool - Eigen::Vector3d(0.3, -0.3, 0.25)).norm(), 0.05);
}

TEST_F(BridgeTest, ASecondConcurrentExecuteIsAborted) {
  auto motion = StartSlowMotion({-0.3, -0.3, 0.25});
  v1::ExecuteResponse resp;
  const grpc::Status second = Execute(PoseRequest(TopDownPose({0.0, -0.5, 0.2}), false), &resp);
  EXPECT_EQ(second.error_code(), grpc::StatusCode::ABORTED);
  EXPECT_NE(second.error_message().find("another Execute"), std::string::npos) << second.error_message();
  grpc::ClientContext ctx;
  v1::StopResponse stop;
  ASSERT_TRUE(stub_->Stop(&ctx, v1::StopRequest(), &stop).ok());
  EXPECT_EQ(motion.get().error_code(), grpc::StatusCode::ABORTED);
}

TEST_F(BridgeTest, DeadlineShorterThanTheMotionIsRefusedBeforeMoving) {
  const int trajectories = fake_->trajectories_received();
  v1::ExecuteResponse resp;
  const grpc::Status s = Execute(PoseRequest(TopDownPose({0.3, -0.7, 0.2}), false, 0.05), &resp, 0.5);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  EXPECT_EQ(fake_->trajectories_received(), trajectories);
}

TEST_F(BridgeTest, WatchdogAbortsWhenJointStatesStopAndTheBridgeRecovers) {
  const int stops = fake_->stops_received();
  auto motion = StartSlowMotion({0.25, -0.65, 0.1});
  const auto silent_since = Clock::now();
  fake_->SetPublishing(false);
  const grpc::Status s = motion.get();
  const double took_ms = std::chrono::duration<double, std::milli>(Clock::now() - silent_since).count();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE) << s.error_message();
  EXPECT_NE(s.error_message().find("arm stopped publishing joint states"), std::string::npos) << s.error_message();
  EXPECT_GT(fake_->stops_received(), stops);
  RecordProperty("watchdog_ms", std::to_string(took_ms));
  std::printf("watchdog: UNAVAILABLE %.1f ms after the arm went silent\n", took_ms);

  // While silent, Execute and Observe say UNAVAILABLE; once states are back, both work.
  v1::ExecuteResponse resp;
  EXPECT_EQ(Execute(PoseRequest(TopDownPose({0.0, -0.5, 0.2}), false), &resp).error_code(),
            grpc::StatusCode::UNAVAILABLE);
  fake_->SetPublishing(true);
  WaitForStates();
  const grpc::Status again = Execute(PoseRequest(TopDownPose({0.0, -0.5, 0.2}), false), &resp);
  EXPECT_TRUE(again.ok()) << again.error_message();
}

// Observes until the camera's newest image was published after `since_ns`: the status of
// Observe(min_stamp = since_ns), which fails fast when that image was refused.
grpc::Status ObserveSince(v1::RobotBridge::Stub* stub, int64_t since_ns, v1::ObserveResponse* resp) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  v1::ObserveRequest req;
  req.set_min_stamp_ns(since_ns);
  return stub->Observe(&ctx, req, resp);
}

uint64_t DropCount(v1::RobotBridge::Stub* stub, const std::string& topic, const std::string& reason) {
  grpc::ClientContext ctx;
  v1::BridgeStats stats;
  EXPECT_TRUE(stub->GetStats(&ctx, v1::GetStatsRequest(), &stats).ok());
  for (const v1::SampleDrop& d : stats.drops()) {
    if (d.topic() == topic && d.reason() == reason) return d.count();
  }
  return 0;
}

TEST_F(BridgeTest, AnUnsupportedEncodingFailsObserveWithTheReasonAndIsCounted) {
  const std::string topic = "rt/camera/front/color/image_raw";
  const uint64_t before = DropCount(stub_.get(), topic, "unsupported_encoding");
  testing::FakeArmCamera images;
  images.color_encoding = "yuv422";
  fake_->SetCameraImages(0, images);
  v1::ObserveResponse resp;
  const grpc::Status s = ObserveSince(stub_.get(), dds::NowNs(), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
  EXPECT_EQ(s.error_message(),
            "camera front: rt/camera/front/color/image_raw has encoding 'yuv422', which is not one of rgb8, bgr8, "
            "rgba8, bgra8, mono8");
  EXPECT_GT(DropCount(stub_.get(), topic, "unsupported_encoding"), before);

  fake_->SetCameraImages(0, testing::FakeArmCamera{});
  const grpc::Status ok = ObserveSince(stub_.get(), dds::NowNs(), &resp);
  EXPECT_TRUE(ok.ok()) << ok.error_message();
}

TEST_F(BridgeTest, AColourEncodingOnTheDepthTopicIsRefused) {
  const std::string topic = "rt/camera/front/depth/image_raw";
  const uint64_t before = DropCount(stub_.get(), topic, "unsupported_encoding");
  testing::FakeArmCamera images;
  images.depth_encoding = "rgb8";
  fake_->SetCameraImages(0, images);
  v1::ObserveResponse resp;
  const grpc::Status s = ObserveSince(stub_.get(), dds::NowNs(), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
  EXPECT_EQ(s.error_message(),
            "camera front: rt/camera/front/depth/image_raw has encoding 'rgb8', which is not one of 16UC1, 32FC1 "
            "(a colour encoding on a depth topic)");
  EXPECT_GT(DropCount(stub_.get(), topic, "unsupported_encoding"), before);
  fake_->SetCameraImages(0, testing::FakeArmCamera{});
  EXPECT_TRUE(ObserveSince(stub_.get(), dds::NowNs(), &resp).ok());
}

TEST_F(BridgeTest, AnImageWhoseSizeDisagreesWithItsStepIsDroppedAndCounted) {
  const std::string topic = "rt/camera/front/color/image_raw";
  const uint64_t before = DropCount(stub_.get(), topic, "size_mismatch");
  testing::FakeArmCamera images;
  images.color_truncate_bytes = 5;  // 16x12 rgb8: 576 bytes expected
  fake_->SetCameraImages(0, images);
  v1::ObserveResponse resp;
  const grpc::Status s = ObserveSince(stub_.get(), dds::NowNs(), &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
  EXPECT_EQ(s.error_message(),
            "camera front: rt/camera/front/color/image_raw has 571 bytes of data for 12 rows of step 48 (576 "
            "expected)");
  EXPECT_GT(DropCount(stub_.get(), topic, "size_mismatch"), before);
  fake_->SetCameraImages(0, testing::FakeArmCamera{});
  EXPECT_TRUE(ObserveSince(stub_.get(), dds::NowNs(), &resp).ok());
}

// The same picture in every supported encoding (with row padding and both byte orders) decodes
// to the same rgb and depth; topics under a namespace of their own.
TEST(DdsArmClientImageTest, EveryEncodingDecodesToTheSamePicture) {
  dds::RosInterface ros = dds::DefaultRosInterface({"front"});
  ros.ns = "/encodings_test";
  testing::FakeArmCamera cam;
  cam.animate = false;
  testing::FakeArmOptions arm;
  arm.domain_id = TestDomain();
  arm.ros = ros;
  arm.joint_names = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                     "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
  arm.frame_every_ticks = 2;
  arm.cameras = {cam};
  auto fake = testing::FakeArm::Create(arm);
  ASSERT_TRUE(fake.ok()) << fake.status().ToString();
  DdsArmClientOptions copt;
  copt.domain_id = TestDomain();
  copt.ros = ros;
  copt.joint_names = arm.joint_names;
  CameraConfig cc;
  cc.name = "front";
  cc.intrinsics = {cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy};
  copt.cameras = {cc};
  auto client = DdsArmClient::Create(copt);
  ASSERT_TRUE(client.ok()) << client.status().ToString();

  std::vector<uint8_t> rgb;
  std::vector<float> depth;
  testing::FakeArm::Picture(cam, 0, &rgb, &depth);
  struct Case {
    const char* color;
    const char* depth;
    bool big_endian;
    int padding;
  };
  for (const Case& c :
       {Case{"rgb8", "32FC1", false, 0}, Case{"bgr8", "16UC1", false, 3}, Case{"rgba8", "32FC1", true, 0},
        Case{"bgra8", "16UC1", true, 5}, Case{"mono8", "32FC1", false, 1}}) {
    SCOPED_TRACE(std::string(c.color) + " + " + c.depth + (c.big_endian ? " big-endian" : "") + " padding " +
                 std::to_string(c.padding));
    testing::FakeArmCamera images = cam;
    images.color_encoding = c.color;
    images.depth_encoding = c.depth;
    images.depth_big_endian = c.big_endian;
    images.row_padding = c.padding;
    (*fake)->SetCameraImages(0, images);
    const int64_t since = dds::NowNs();
    std::vector<RgbdFrame> frames;
    const auto until = Clock::now() + std::chrono::seconds(10);
    while (Clock::now() < until) {
      frames = (*client)->LatestFrames(since);
      if (!frames.empty()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ASSERT_EQ(frames.size(), 1u) << (*client)->CameraFault("front", 0).ToString();
    std::vector<uint8_t> want = rgb;
    if (std::string(c.color) == "mono8") {
      for (size_t i = 0; i < want.size(); i += 3) {
        const auto grey = static_cast<uint8_t>(std::lround(0.299 * rgb[i] + 0.587 * rgb[i + 1] + 0.114 * rgb[i + 2]));
        want[i] = want[i + 1] = want[i + 2] = grey;
      }
    }
    EXPECT_EQ(frames[0].rgb, want);
    ASSERT_EQ(frames[0].depth_m.size(), depth.size());
    double worst = 0;
    for (size_t i = 0; i < depth.size(); ++i)
      worst = std::max(worst, double(std::abs(frames[0].depth_m[i] - depth[i])));
    EXPECT_LT(worst, 1e-6);
    EXPECT_EQ(frames[0].depth_m[1], 0.f);  // no return stays no return
  }
  EXPECT_TRUE((*client)->SampleDrops().empty());
}

// Joint states that do not name all six of the arm's joints are dropped and counted.
TEST(DdsArmClientImageTest, JointStatesForOtherJointsAreDroppedAndCounted) {
  dds::RosInterface ros = dds::DefaultRosInterface({});
  ros.ns = "/joint_names_test";
  const std::vector<std::string> names = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                          "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
  testing::FakeArmOptions arm;
  arm.domain_id = TestDomain();
  arm.ros = ros;
  arm.joint_names = names;
  arm.joint_names[2] = "finger_joint";
  auto fake = testing::FakeArm::Create(arm);
  ASSERT_TRUE(fake.ok());
  DdsArmClientOptions copt;
  copt.domain_id = TestDomain();
  copt.ros = ros;
  copt.joint_names = names;
  auto client = DdsArmClient::Create(copt);
  ASSERT_TRUE(client.ok());
  const auto until = Clock::now() + std::chrono::seconds(10);
  std::vector<dds::SampleDropCount> drops;
  while (Clock::now() < until && drops.empty()) {
    drops = (*client)->SampleDrops();
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ASSERT_EQ(drops.size(), 1u);
  EXPECT_EQ(drops[0].topic, "rt/joint_names_test/joint_states");
  EXPECT_EQ(drops[0].reason, "missing_joints");
  EXPECT_EQ(drops[0].last_detail, "lacks the positions of elbow_joint");
  EXPECT_FALSE((*client)->Snapshot().has_joint_state);
}

// The UR ROS 2 driver example resolves to the driver's DDS topics.
TEST(DdsArmClientImageTest, TheUrDriverExampleCellNamesTheDriversTopics) {
  auto ros = dds::LoadRosInterface(ResolveProjectPath("configs/cell_ur5e_ros2.json"));
  ASSERT_TRUE(ros.ok()) << ros.status().ToString();
  EXPECT_EQ(ros->DdsTopic(ros->joint_states), "rt/joint_states");
  EXPECT_EQ(ros->DdsTopic(ros->joint_trajectory), "rt/scaled_joint_trajectory_controller/joint_trajectory");
  EXPECT_EQ(ros->suction, dds::SuctionInterface::kStdBool);
  EXPECT_EQ(ros->DdsTopic(ros->suction_command), "rt/suction_gripper/command");
  EXPECT_EQ(ros->DdsTopic(ros->suction_state), "rt/suction_gripper/holding");
  ASSERT_NE(ros->Camera("front"), nullptr);
  EXPECT_EQ(ros->DdsTopic(ros->Camera("front")->color), "rt/camera/camera/color/image_raw");
  EXPECT_EQ(ros->DdsTopic(ros->Camera("front")->depth), "rt/camera/camera/aligned_depth_to_color/image_raw");
  EXPECT_EQ(ros->DdsTopic(ros->Camera("front")->camera_info), "rt/camera/camera/color/camera_info");
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell_ur5e_ros2.json"));
  ASSERT_TRUE(cell.ok());
  EXPECT_EQ(cell->cameras.size(), 1u);
}

}  // namespace
}  // namespace behact::bridge
