// The simulator's DDS driver and the bridge's DDS client in one process, meeting only over DDS
// topics as they do across processes: the arm's ROS 2 interface configured away from the
// defaults reaches the bridge, and only through the configured names.

#include <unistd.h>

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "robot_bridge/dds_arm_client.h"
#include "services/common/cell_config.h"
#include "services/dds/ros_interface.h"
#include "sim/dds_driver.h"
#include "sim/sim_core.h"
#include "sim/tasks.h"

namespace behact::sim {
namespace {

using Clock = std::chrono::steady_clock;

// A DDS domain of this test process's own, in 180..219 (apart from the other DDS tests).
uint32_t TestDomain() { return 180 + static_cast<uint32_t>(getpid() % 40); }

// Polls `pred` every 2 ms for at most `seconds` of wall time.
template <typename F>
bool WaitFor(F pred, double seconds) {
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return pred();
}

// The simulator and the bridge's DDS client on a namespaced interface (std_msgs/Bool suction,
// bgr8 colour and 16UC1 depth): states, images, a trajectory and suction pass; a client on
// the default names, in the same domain, hears nothing of this arm.
TEST(SimBridgeDdsTest, NamespacedArmTalksToTheBridgeClientAndNotToDefaultNames) {
  const uint32_t domain = TestDomain();
  auto cell = LoadCellConfig(DefaultCellConfigPath());
  ASSERT_TRUE(cell.ok());
  auto vars = LoadTaskVariations(DefaultTasksPath());
  ASSERT_TRUE(vars.ok());
  auto core = SimCore::Create(*cell, *vars);
  ASSERT_TRUE(core.ok()) << core.status().ToString();
  ASSERT_TRUE((*core)->ResetScene("press/button", 0, 0).ok());

  dds::RosInterface ros = dds::DefaultRosInterface({"front"});
  ros.ns = "/cell7";
  ros.suction = dds::SuctionInterface::kStdBool;
  ros.suction_command = "gripper/suction_on";
  ros.suction_state = "gripper/holding";
  DdsDriverOptions dopt;
  dopt.domain_id = domain;
  dopt.image_period_s = 0.05;
  dopt.ros = ros;
  dopt.color_encoding = "bgr8";
  dopt.depth_encoding = "16UC1";
  auto driver = DdsArmDriver::Create(core->get(), dopt);
  ASSERT_TRUE(driver.ok()) << driver.status().ToString();

  bridge::DdsArmClientOptions copt;
  copt.domain_id = domain;
  copt.joint_names = (*core)->joint_names();
  copt.cameras = cell->cameras;
  copt.ros = ros;
  auto client = bridge::DdsArmClient::Create(copt);
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  bridge::DdsArmClientOptions dflt = copt;
  dflt.ros = dds::DefaultRosInterface({"front"});
  auto deaf = bridge::DdsArmClient::Create(dflt);
  ASSERT_TRUE(deaf.ok()) << deaf.status().ToString();
  (*driver)->Start();

  // Joint states: the simulator's home pose, by name.
  const JointVector home = (*core)->home_q();
  ASSERT_TRUE(WaitFor([&] { return (*client)->Snapshot().has_joint_state; }, 10.0));
  EXPECT_LT(((*client)->Snapshot().position_rad - home).cwiseAbs().maxCoeff(), 1e-6);

  // Images: bgr8 decodes to the renderer's rgb exactly; 16UC1 to its depth within half a millimetre.
  std::vector<RgbdFrame> frames;
  ASSERT_TRUE(WaitFor(
      [&] {
        frames = (*client)->LatestFrames(0);
        return frames.size() == 1;
      },
      10.0));
  auto rendered = (*core)->Render(0, 0, 1);
  ASSERT_TRUE(rendered.ok());
  EXPECT_EQ(frames[0].rgb, rendered->rgb);
  ASSERT_EQ(frames[0].depth_m.size(), rendered->depth_m.size());
  int returns = 0;
  for (size_t i = 0; i < rendered->depth_m.size(); ++i) {
    EXPECT_NEAR(frames[0].depth_m[i], rendered->depth_m[i], 0.0005 + 1e-6) << "pixel " << i;
    returns += rendered->depth_m[i] > 0 ? 1 : 0;
  }
  EXPECT_GT(returns, 1000);  // the picture is a scene, not an empty frame
  EXPECT_TRUE((*client)->CameraFault("front", 0).ok());

  // A trajectory: the arm goes where it was sent.
  ASSERT_TRUE((*client)->WaitForCommandSubscribers(std::chrono::seconds(10)));
  JointVector target = home;
  target[0] += 0.25;
  target[3] -= 0.2;
  bridge::JointTrajectory tr;
  bridge::TrajectoryPoint pt;
  pt.position = target;
  pt.time_from_start_s = 0.4;
  tr.points.push_back(pt);
  ASSERT_TRUE((*client)->SendTrajectory(tr).ok());
  EXPECT_TRUE(WaitFor([&] { return ((*client)->Snapshot().position_rad - target).cwiseAbs().maxCoeff() < 2e-3; }, 20.0))
      << "joint 0 at " << (*client)->Snapshot().position_rad[0] << ", want " << target[0];

  // Suction as std_msgs/Bool: the simulator's cup turns on; the state (holding) comes back.
  const uint64_t before = (*client)->Snapshot().suction_count;
  ASSERT_TRUE((*client)->SendSuction(true).ok());
  EXPECT_TRUE(WaitFor([&] { return (*core)->Snapshot().suction_on; }, 10.0));
  ASSERT_TRUE(WaitFor([&] { return (*client)->Snapshot().suction_count > before + 2; }, 10.0));
  const bridge::ArmSnapshot snap = (*client)->Snapshot();
  EXPECT_TRUE(snap.suction_on);  // the commanded value
  EXPECT_EQ(snap.holding, (*core)->Snapshot().holding);
  EXPECT_EQ(snap.held_object, "");
  ASSERT_TRUE((*client)->SendSuction(false).ok());
  EXPECT_TRUE(WaitFor([&] { return !(*core)->Snapshot().suction_on; }, 10.0));

  // The default names heard nothing of all this, and nobody takes their commands.
  const bridge::ArmSnapshot none = (*deaf)->Snapshot();
  EXPECT_FALSE(none.has_joint_state);
  EXPECT_FALSE(none.has_suction_state);
  EXPECT_TRUE((*deaf)->LatestFrames(0).empty());
  EXPECT_FALSE((*deaf)->WaitForCommandSubscribers(std::chrono::milliseconds(200)));
  EXPECT_TRUE((*client)->SampleDrops().empty());
  (*driver)->Stop();
}

}  // namespace
}  // namespace behact::sim
