#include "sim/dds_driver.h"

#include <unistd.h>

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "behact_msgs.h"
#include "sensor_msgs.h"
#include "services/common/cell_config.h"
#include "services/common/config.h"
#include "services/dds/participant.h"
#include "services/dds/ros_interface.h"
#include "topics.h"
#include "trajectory_msgs.h"

namespace behact::sim {
namespace {

using Clock = std::chrono::steady_clock;

// A DDS domain of this test process's own, in 20..79 (apart from the bridge's and the
// participant's tests, 100..229).
uint32_t TestDomain() { return 20 + static_cast<uint32_t>(getpid() % 60); }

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

TEST(DdsDriverTest, JointStatesFollowAPublishedTrajectoryAndSuctionAnswers) {
  const uint32_t domain = TestDomain();
  auto cell = LoadCellConfig(DefaultCellConfigPath());
  ASSERT_TRUE(cell.ok());
  auto vars = LoadTaskVariations(DefaultTasksPath());
  ASSERT_TRUE(vars.ok());
  auto core = SimCore::Create(*cell, *vars);
  ASSERT_TRUE(core.ok()) << core.status().ToString();
  ASSERT_TRUE((*core)->ResetScene("press/button", 0, 0).ok());
  DdsDriverOptions options;
  options.domain_id = domain;
  auto driver = DdsArmDriver::Create(core->get(), options);
  ASSERT_TRUE(driver.ok()) << driver.status().ToString();
  (*driver)->Start();

  auto pp = dds::CreateParticipant(domain);
  ASSERT_TRUE(pp.ok());
  using namespace dds_topics;
  const dds::RosInterface ros = dds::DefaultRosInterface({"front"});
  const std::string js_name = ros.DdsTopic(ros.joint_states), ss_name = ros.DdsTopic(ros.suction_state);
  const std::string tr_name = ros.DdsTopic(ros.joint_trajectory), sc_name = ros.DdsTopic(ros.suction_command);
  const dds_entity_t js_topic =
      dds_create_topic(pp->get(), &sensor_msgs_msg_dds__JointState__desc, js_name.c_str(), nullptr, nullptr);
  dds_qos_t* sq = dds::CreateStateQos(kStateHistoryDepth);
  const dds_entity_t js_reader = dds_create_reader(pp->get(), js_topic, sq, nullptr);
  dds_delete_qos(sq);
  const dds_entity_t ss_topic =
      dds_create_topic(pp->get(), &behact_msgs_msg_dds__SuctionState__desc, ss_name.c_str(), nullptr, nullptr);
  sq = dds::CreateStateQos(kStateHistoryDepth);
  const dds_entity_t ss_reader = dds_create_reader(pp->get(), ss_topic, sq, nullptr);
  dds_delete_qos(sq);
  const std::string color = ros.DdsTopic(ros.cameras[0].color);
  const dds_entity_t img_topic =
      dds_create_topic(pp->get(), &sensor_msgs_msg_dds__Image__desc, color.c_str(), nullptr, nullptr);
  sq = dds::CreateStateQos(kStateHistoryDepth);
  const dds_entity_t img_reader = dds_create_reader(pp->get(), img_topic, sq, nullptr);
  dds_delete_qos(sq);
  const dds_entity_t tr_topic =
      dds_create_topic(pp->get(), &trajectory_msgs_msg_dds__JointTrajectory__desc, tr_name.c_str(), nullptr, nullptr);
  dds_qos_t* cq = dds::CreateCommandQos(kCommandHistoryDepth);
  const dds_entity_t tr_writer = dds_create_writer(pp->get(), tr_topic, cq, nullptr);
  dds_delete_qos(cq);
  const dds_entity_t sc_topic =
      dds_create_topic(pp->get(), &behact_msgs_msg_dds__SuctionCommand__desc, sc_name.c_str(), nullptr, nullptr);
  cq = dds::CreateCommandQos(kCommandHistoryDepth);
  const dds_entity_t sc_writer = dds_create_writer(pp->get(), sc_topic, cq, nullptr);
  dds_delete_qos(cq);
  ASSERT_GT(js_reader, 0);
  ASSERT_GT(tr_writer, 0);
  ASSERT_TRUE(WaitFor(
      [&] {
        dds_publication_matched_status_t st;
        return dds_get_publication_matched_status(tr_writer, &st) == 0 && st.current_count > 0;
      },
      10.0));

  JointVector latest = JointVector::Constant(1e9);
  auto read_js = [&] {
    void* samples[5] = {};
    dds_sample_info_t infos[5];
    const int n = dds_take(js_reader, samples, infos, 5, 5);
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      const auto& m = *static_cast<const sensor_msgs_msg_dds__JointState_*>(samples[i]);
      if (m.position._length == kArmDof) {
        for (int k = 0; k < kArmDof; ++k) latest[k] = m.position._buffer[k];
      }
    }
    if (n > 0) dds_return_loan(js_reader, samples, n);
  };
  const JointVector home = (*core)->home_q();
  ASSERT_TRUE(WaitFor(
      [&] {
        read_js();
        return (latest - home).cwiseAbs().maxCoeff() < 1e-3;
      },
      10.0));

  JointVector target = home;
  target[0] += 0.3;
  target[2] -= 0.2;
  double pos[kArmDof];
  for (int k = 0; k < kArmDof; ++k) pos[k] = target[k];
  trajectory_msgs_msg_dds__JointTrajectoryPoint_ pt{};
  pt.positions = {kArmDof, kArmDof, pos, false};
  pt.time_from_start = {0, 500000000};
  std::vector<std::string> names = (*core)->joint_names();
  std::vector<char*> name_ptrs;
  for (auto& n : names) name_ptrs.push_back(n.data());
  trajectory_msgs_msg_dds__JointTrajectory_ msg{};
  char frame[] = "base_link";
  msg.header.frame_id = frame;
  msg.joint_names = {kArmDof, kArmDof, name_ptrs.data(), false};
  msg.points = {1, 1, &pt, false};
  ASSERT_EQ(dds_write(tr_writer, &msg), 0);
  EXPECT_TRUE(WaitFor(
      [&] {
        read_js();
        return (latest - target).cwiseAbs().maxCoeff() < 2e-3;
      },
      20.0))
      << "joint 0 at " << latest[0] << ", want " << target[0];

  behact_msgs_msg_dds__SuctionCommand_ on{};
  on.header.frame_id = frame;
  on.on = true;
  ASSERT_EQ(dds_write(sc_writer, &on), 0);
  bool suction_seen = false;
  EXPECT_TRUE(WaitFor(
      [&] {
        void* samples[5] = {};
        dds_sample_info_t infos[5];
        const int n = dds_take(ss_reader, samples, infos, 5, 5);
        for (int i = 0; i < n; ++i) {
          if (infos[i].valid_data && static_cast<const behact_msgs_msg_dds__SuctionState_*>(samples[i])->on)
            suction_seen = true;
        }
        if (n > 0) dds_return_loan(ss_reader, samples, n);
        return suction_seen;
      },
      10.0));

  bool image_seen = false;
  EXPECT_TRUE(WaitFor(
      [&] {
        void* samples[5] = {};
        dds_sample_info_t infos[5];
        const int n = dds_take(img_reader, samples, infos, 5, 5);
        for (int i = 0; i < n; ++i) {
          const auto* m = static_cast<const sensor_msgs_msg_dds__Image_*>(samples[i]);
          if (infos[i].valid_data && m->width == 128 && m->data._length == 128u * 128u * 3u) image_seen = true;
        }
        if (n > 0) dds_return_loan(img_reader, samples, n);
        return image_seen;
      },
      10.0));
  (*driver)->Stop();
}

// A trajectory for other joints, or with points of the wrong size, is refused: counted per
// reason, and the arm does not move.
TEST(DdsDriverTest, TrajectoriesForOtherJointsAreRefusedCountedAndNothingMoves) {
  const uint32_t domain = TestDomain();
  auto cell = LoadCellConfig(DefaultCellConfigPath());
  ASSERT_TRUE(cell.ok());
  auto vars = LoadTaskVariations(DefaultTasksPath());
  ASSERT_TRUE(vars.ok());
  auto core = SimCore::Create(*cell, *vars);
  ASSERT_TRUE(core.ok());
  ASSERT_TRUE((*core)->ResetScene("press/button", 0, 0).ok());
  DdsDriverOptions dopt;
  dopt.domain_id = domain;
  auto driver = DdsArmDriver::Create(core->get(), dopt);
  ASSERT_TRUE(driver.ok());
  (*driver)->Start();

  auto pp = dds::CreateParticipant(domain);
  ASSERT_TRUE(pp.ok());
  const dds::RosInterface ros = dds::DefaultRosInterface({"front"});
  const std::string topic = ros.DdsTopic(ros.joint_trajectory);
  const dds_entity_t tr_topic =
      dds_create_topic(pp->get(), &trajectory_msgs_msg_dds__JointTrajectory__desc, topic.c_str(), nullptr, nullptr);
  dds_qos_t* cq = dds::CreateCommandQos(dds_topics::kCommandHistoryDepth);
  const dds_entity_t writer = dds_create_writer(pp->get(), tr_topic, cq, nullptr);
  dds_delete_qos(cq);
  ASSERT_TRUE(WaitFor(
      [&] {
        dds_publication_matched_status_t st;
        return dds_get_publication_matched_status(writer, &st) == 0 && st.current_count > 0;
      },
      10.0));

  const JointVector home = (*core)->home_q();
  double pos[kArmDof];
  for (int k = 0; k < kArmDof; ++k) pos[k] = home[k] + 0.3;
  trajectory_msgs_msg_dds__JointTrajectoryPoint_ pt{};
  pt.positions = {kArmDof, kArmDof, pos, false};
  pt.time_from_start = {0, 200000000};
  std::vector<std::string> names = (*core)->joint_names();
  names[5] = "gripper_finger_joint";  // one joint that is not the arm's
  std::vector<char*> ptrs;
  for (auto& n : names) ptrs.push_back(n.data());
  trajectory_msgs_msg_dds__JointTrajectory_ msg{};
  char frame[] = "base_link";
  msg.header.frame_id = frame;
  msg.joint_names = {kArmDof, kArmDof, ptrs.data(), false};
  msg.points = {1, 1, &pt, false};
  ASSERT_EQ(dds_write(writer, &msg), 0);

  // The arm's names, but a point with five positions.
  std::vector<std::string> good = (*core)->joint_names();
  std::vector<char*> good_ptrs;
  for (auto& n : good) good_ptrs.push_back(n.data());
  msg.joint_names = {kArmDof, kArmDof, good_ptrs.data(), false};
  pt.positions = {kArmDof - 1, kArmDof - 1, pos, false};
  ASSERT_EQ(dds_write(writer, &msg), 0);

  const auto count = [&](const std::string& reason) -> uint64_t {
    for (const dds::SampleDropCount& d : (*driver)->SampleDrops()) {
      if (d.topic == topic && d.reason == reason) return d.count;
    }
    return 0;
  };
  ASSERT_TRUE(WaitFor([&] { return count("joint_names_mismatch") == 1 && count("size_mismatch") == 1; }, 10.0));
  for (const dds::SampleDropCount& d : (*driver)->SampleDrops()) {
    if (d.reason == "joint_names_mismatch") {
      EXPECT_NE(d.last_detail.find("gripper_finger_joint"), std::string::npos) << d.last_detail;
    }
    if (d.reason == "size_mismatch") {
      EXPECT_EQ(d.last_detail, "point 0 has 5 positions and 0 velocities for 6 joints");
    }
  }
  const ArmSnapshot s = (*core)->Snapshot();
  EXPECT_FALSE(s.moving);
  EXPECT_LT((s.q - home).cwiseAbs().maxCoeff(), 1e-3);
  (*driver)->Stop();
}

}  // namespace
}  // namespace behact::sim
