// behact-bridge driving an arm it has never met: the Fast DDS stand-in driver
// (interop/fastdds_driver.h), as a lab's ROS 2 arm driver would be. The bridge plans and sends a
// trajectory, the driver follows it, and the test checks what arrived on the wire against the
// plan and the URDF: joint names and order, times, the start and the goal, velocity limits, the
// stamp, and the suction command. Then the driver goes silent and the bridge's watchdog must
// abort the motion with UNAVAILABLE and command a stop.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <future>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "interop/fastdds_driver.h"
#include "interop/testing/cyclone_peer.h"
#include "robot_bridge/collision_checker.h"
#include "services/common/cell_config.h"
#include "services/common/child_process.h"
#include "services/dds/participant.h"
#include "services/dds/ros_interface.h"
#include "services/kinematics/arm_model.h"
#include "services/kinematics/ik_solver.h"
#include "services/wire/wire.h"

namespace behact::interop {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;

// A DDS domain of this process's own (the interop tests use 20..99).
uint32_t TestDomain() { return 20 + static_cast<uint32_t>((getpid() + 59) % 80); }

std::string BridgeBinary() {
  const char* bin = std::getenv("BEHACT_BIN");
  return std::string(bin ? bin : "build/bin") + "/behact-bridge";
}

Eigen::Isometry3d TopDownPose(const Eigen::Vector3d& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.translation() = p;
  return T;
}

double Seconds(const builtin_interfaces::msg::Duration& d) { return d.sec() + d.nanosec() * 1e-9; }

class InteropDriverTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto cell = LoadCellConfig("configs/cell.json");
    ASSERT_TRUE(cell.ok()) << cell.status().ToString();
    auto model = ArmModel::FromUrdfFile(cell->urdf_path, cell->base_link, cell->tool_link);
    ASSERT_TRUE(model.ok()) << model.status().ToString();
    model_ = new ArmModel(std::move(*model));
    auto ros = dds::LoadRosInterface("configs/cell.json");
    ASSERT_TRUE(ros.ok()) << ros.status().ToString();

    // A collision-free elbow-up home above the table, as a lab would park the arm.
    bridge::CollisionOptions co;
    co.table_height_m = cell->table_height_m;
    bridge::CollisionChecker checker(model_, co);
    IkSolver ik(model_);
    bool found = false;
    for (double q2 : {-1.0, -1.5, -0.5, -2.0}) {
      for (double q3 : {1.5, 2.5, -1.5}) {
        JointVector seed;
        seed << -M_PI / 2, q2, q3, -M_PI / 2, -M_PI / 2, 0;
        auto r = ik.Solve(TopDownPose({0.0, -0.5, 0.2}), seed);
        if (!found && r.ok() && checker.IsValid(r->q)) {
          home_ = r->q;
          found = true;
        }
      }
    }
    ASSERT_TRUE(found) << "no collision-free home pose";

    FastDdsDriverOptions o;
    o.domain_id = TestDomain();
    o.joint_names = model_->joint_names();
    o.initial_position_rad.assign(home_.data(), home_.data() + kArmDof);
    o.state_rate_hz = 100.0;
    o.joint_states_topic = ros->DdsTopic(ros->joint_states);
    o.trajectory_topic = ros->DdsTopic(ros->joint_trajectory);
    o.suction_command_topic = ros->DdsTopic(ros->suction_command);
    o.suction_state_topic = ros->DdsTopic(ros->suction_state);
    auto driver = FastDdsDriver::Create(o);
    ASSERT_TRUE(driver.ok()) << driver.status().ToString();
    driver_ = driver->release();

    bridge_ = new process::ChildProcess();
    process::ChildOptions co2;
    co2.name = "bridge";
    co2.merge_stderr = true;
    ASSERT_TRUE(bridge_
                    ->Start({BridgeBinary(), "--listen", "127.0.0.1:0", "--dds-domain", std::to_string(TestDomain()),
                             "--log-level", "warn"},
                            co2)
                    .ok());
    auto addr = bridge_->WaitForListening(seconds(30));
    ASSERT_TRUE(addr.ok()) << addr.status().ToString();
    stub_ = v1::RobotBridge::NewStub(grpc::CreateChannel(*addr, grpc::InsecureChannelCredentials())).release();
    // Discovery both ways: the bridge's command writers matched by the driver's readers.
    ASSERT_TRUE(driver_->WaitForCommandWriters(seconds(10)));
  }

  static void TearDownTestSuite() {
    delete stub_;
    if (bridge_) bridge_->Stop(seconds(5));
    delete bridge_;
    delete driver_;
    delete model_;
  }

  static grpc::Status Execute(const Eigen::Isometry3d& T, bool suction, double speed, v1::ExecuteResponse* resp) {
    v1::ExecuteRequest req;
    *req.mutable_tool_pose() = wire::ToProto(T);
    req.set_suction_on(suction);
    req.set_speed_scale(speed);
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + seconds(20));
    return stub_->Execute(&ctx, req, resp);
  }

  // Executes once the bridge has the driver's joint states. Right after discovery the bridge's
  // reader may not know the driver's writer yet and refuses with UNAVAILABLE before sending
  // anything; then it is tried again after ten more published states (bounded).
  static grpc::Status ExecuteOnceStatesFlow(const Eigen::Isometry3d& T, bool suction, v1::ExecuteResponse* resp) {
    EXPECT_TRUE(driver_->WaitForStateReaders(seconds(10)));
    grpc::Status s;
    for (int attempt = 0; attempt < 30; ++attempt) {
      driver_->WaitForStatesPublished(driver_->states_published() + 10, seconds(2));
      s = Execute(T, suction, 1.0, resp);
      if (s.error_code() != grpc::StatusCode::UNAVAILABLE || !driver_->trajectories().empty()) return s;
    }
    return s;
  }

  static ArmModel* model_;
  static JointVector home_;
  static FastDdsDriver* driver_;
  static process::ChildProcess* bridge_;
  static v1::RobotBridge::Stub* stub_;
};

ArmModel* InteropDriverTest::model_ = nullptr;
JointVector InteropDriverTest::home_ = JointVector::Zero();
FastDdsDriver* InteropDriverTest::driver_ = nullptr;
process::ChildProcess* InteropDriverTest::bridge_ = nullptr;
v1::RobotBridge::Stub* InteropDriverTest::stub_ = nullptr;

TEST_F(InteropDriverTest, BridgeTrajectoryArrivesAsPlannedAndIsFollowed) {
  ASSERT_TRUE(driver_);
  const std::vector<double> start = driver_->position();
  const int64_t sent_after_ns = dds::NowNs();
  const Eigen::Isometry3d target = TopDownPose({0.1, -0.55, 0.15});
  v1::ExecuteResponse resp;
  const grpc::Status s = ExecuteOnceStatesFlow(target, true, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_LT(resp.position_error_m(), 1e-3);
  EXPECT_TRUE(resp.suction_on());

  const auto trajectories = driver_->trajectories();
  ASSERT_EQ(trajectories.size(), 1u);
  EXPECT_EQ(driver_->trajectories_refused(), 0);
  const trajectory_msgs::msg::JointTrajectory& t = trajectories[0];
  EXPECT_EQ(t.joint_names(), model_->joint_names());
  ASSERT_FALSE(t.points().empty());
  const int64_t stamp_ns = int64_t{t.header().stamp().sec()} * 1000000000 + t.header().stamp().nanosec();
  EXPECT_GE(stamp_ns, sent_after_ns);
  EXPECT_LE(stamp_ns, dds::NowNs());

  double prev_t = 0.0;
  for (size_t i = 0; i < t.points().size(); ++i) {
    const auto& p = t.points()[i];
    SCOPED_TRACE("point " + std::to_string(i));
    ASSERT_EQ(p.positions().size(), 6u);
    ASSERT_EQ(p.velocities().size(), 6u);
    EXPECT_GT(Seconds(p.time_from_start()), prev_t);
    prev_t = Seconds(p.time_from_start());
    for (int j = 0; j < kArmDof; ++j) {
      EXPECT_LE(std::abs(p.velocities()[j]), model_->joints()[j].velocity_limit_rad_s * (1 + 1e-9)) << "joint " << j;
    }
  }
  // The trajectory starts at rest from the joints the driver published: its first point lies a
  // constant-acceleration step (t0, a0) away from them (ros2_control's controller takes the
  // current state as the implicit point at t = 0).
  const auto& first = t.points().front();
  ASSERT_EQ(first.accelerations().size(), 6u);
  const double t0 = Seconds(first.time_from_start());
  for (int j = 0; j < kArmDof; ++j) {
    EXPECT_NEAR(first.positions()[j] - 0.5 * first.accelerations()[j] * t0 * t0, start[j], 1e-6) << "joint " << j;
    EXPECT_NEAR(first.velocities()[j], first.accelerations()[j] * t0, 1e-9) << "joint " << j;
  }
  // It ends at rest at the IK goal.
  const auto& last = t.points().back();
  JointVector q_last;
  for (int j = 0; j < kArmDof; ++j) {
    q_last[j] = last.positions()[j];
    EXPECT_EQ(last.velocities()[j], 0.0) << "joint " << j;
  }
  double pos_err = 0, rot_err = 0;
  PoseError(target, model_->ForwardKinematics(q_last), &pos_err, &rot_err);
  EXPECT_LT(pos_err, 1e-4);
  EXPECT_LT(rot_err, 1e-3);
  // The driver followed it there.
  ASSERT_TRUE(driver_->WaitForIdle(seconds(5)));
  const std::vector<double> now = driver_->position();
  for (int j = 0; j < kArmDof; ++j) EXPECT_NEAR(now[j], q_last[j], 1e-12);

  const auto suction = driver_->suction_commands();
  ASSERT_FALSE(suction.empty());
  EXPECT_TRUE(suction.back().on());
  std::printf("trajectory: %zu points over %.3f s; goal error %.2g m (bridge: %.2g m)\n", t.points().size(), prev_t,
              pos_err, resp.position_error_m());
}

TEST_F(InteropDriverTest, WatchdogAbortsAndStopsWhenTheDriverGoesSilent) {
  ASSERT_TRUE(driver_);
  const size_t before = driver_->trajectories().size();
  const int stops_before = driver_->stops_received();
  auto motion = std::async(std::launch::async, [] {
    v1::ExecuteResponse resp;
    // Slow (speed 0.1): the motion lasts seconds, so the silence falls in the middle of it.
    return Execute(TopDownPose({-0.1, -0.6, 0.15}), false, 0.1, &resp);
  });
  ASSERT_TRUE(driver_->WaitForTrajectories(before + 1, seconds(10)));
  driver_->SetPublishing(false);
  ASSERT_EQ(motion.wait_for(seconds(10)), std::future_status::ready);
  const grpc::Status s = motion.get();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE) << s.error_message();
  EXPECT_TRUE(driver_->WaitForStops(stops_before + 1, seconds(5))) << "no stop (empty trajectory) arrived";

  // Silent before an Execute: refused before anything is sent.
  const size_t sent = driver_->trajectories().size();
  v1::ExecuteResponse resp;
  const grpc::Status again = Execute(TopDownPose({0.0, -0.5, 0.2}), false, 1.0, &resp);
  EXPECT_EQ(again.error_code(), grpc::StatusCode::UNAVAILABLE) << again.error_message();
  EXPECT_EQ(driver_->trajectories().size(), sent);
  driver_->SetPublishing(true);
}

// A trajectory for other joints (sent here by a Cyclone peer) is refused and counted; the arm
// does not move.
TEST_F(InteropDriverTest, DriverRefusesATrajectoryForOtherJoints) {
  ASSERT_TRUE(driver_);
  auto pp = dds::CreateParticipant(TestDomain());
  ASSERT_TRUE(pp.ok()) << pp.status().ToString();
  auto w = testing::CycloneCreate(pp->get(), &trajectory_msgs_msg_dds__JointTrajectory__desc,
                                  "rt/joint_trajectory_controller/joint_trajectory", dds::CreateCommandQos(10), true);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  // One match: the driver's trajectory reader (the bridge only writes this topic).
  ASSERT_TRUE(testing::CycloneWaitForMatch(w->entity.get(), DDS_PUBLICATION_MATCHED_STATUS, 1, seconds(10)));
  const std::vector<double> before = driver_->position();
  const int refused = driver_->trajectories_refused();
  const size_t accepted = driver_->trajectories().size();
  char a[] = "joint_a", b[] = "joint_b", c[] = "joint_c", d[] = "joint_d", e[] = "joint_e", f[] = "joint_f";
  char* names[] = {a, b, c, d, e, f};
  double q[6] = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6};
  trajectory_msgs_msg_dds__JointTrajectoryPoint_ point{};
  point.positions = {6, 6, q, false};
  point.time_from_start.sec = 1;
  trajectory_msgs_msg_dds__JointTrajectory_ msg{};
  char frame[] = "base_link";
  msg.header.frame_id = frame;
  msg.joint_names = {6, 6, names, false};
  msg.points = {1, 1, &point, false};
  ASSERT_EQ(dds_write(w->entity.get(), &msg), DDS_RETCODE_OK);
  EXPECT_TRUE(driver_->WaitForRefused(refused + 1, seconds(5)));
  EXPECT_EQ(driver_->trajectories().size(), accepted);
  EXPECT_EQ(driver_->position(), before);
}

}  // namespace
}  // namespace behact::interop
