// behact-sim watched by two independent DDS stacks at once: a Fast DDS subscriber (fastddsgen
// types from interop/idl) and a Cyclone subscriber (our proto/dds types) read the joint states,
// the camera's colour, depth and camera_info, and tf_static; every pair of samples with the same
// header stamp must be equal in every field (image bytes included), and the values must be what
// the simulated cell publishes (six named joints, a 128x128 rgb8 frame, 32FC1 depth).
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "interop/fastdds_participant.h"
#include "interop/testing/cyclone_peer.h"
#include "sensor_msgs/msg/CameraInfoPubSubTypes.h"
#include "sensor_msgs/msg/ImagePubSubTypes.h"
#include "sensor_msgs/msg/JointStatePubSubTypes.h"
#include "services/common/child_process.h"
#include "services/dds/ros_interface.h"
#include "tf2_msgs/msg/TFMessagePubSubTypes.h"

namespace behact::interop {
namespace {

using std::chrono::milliseconds;
using testing::DiffOf;

// A DDS domain of this process's own (the interop tests use 20..99).
uint32_t TestDomain() { return 20 + static_cast<uint32_t>((getpid() + 37) % 80); }

std::string SimBinary() {
  const char* bin = std::getenv("BEHACT_BIN");
  return std::string(bin ? bin : "build/bin") + "/behact-sim";
}

int64_t StampNs(const builtin_interfaces::msg::Time& t) { return int64_t{t.sec()} * 1000000000 + t.nanosec(); }
int64_t StampNs(const builtin_interfaces_msg_dds__Time_& t) { return int64_t{t.sec} * 1000000000 + t.nanosec; }

class InteropSimTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto ros = dds::LoadRosInterface("configs/cell.json");
    ASSERT_TRUE(ros.ok()) << ros.status().ToString();
    ros_ = new dds::RosInterface(*ros);
    ASSERT_FALSE(ros_->cameras.empty());
    sim_ = new process::ChildProcess();
    process::ChildOptions o;
    o.name = "sim";
    o.merge_stderr = true;
    ASSERT_TRUE(sim_->Start({SimBinary(), "--listen", "127.0.0.1:0", "--dds-domain", std::to_string(TestDomain()),
                             "--log-level", "warn"},
                            o)
                    .ok());
    auto listening = sim_->WaitForListening(std::chrono::seconds(30));
    ASSERT_TRUE(listening.ok()) << listening.status().ToString();
    auto c = dds::CreateParticipant(TestDomain());
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    cyclone_ = new dds::Entity(std::move(*c));
    auto f = Participant::Create(TestDomain(), "interop_sim_test");
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    fastdds_ = f->release();
  }
  static void TearDownTestSuite() {
    delete fastdds_;
    delete cyclone_;
    if (sim_) sim_->Stop(std::chrono::seconds(5));
    delete sim_;
    delete ros_;
  }

  // Reads `topic` with both stacks and compares `pairs` samples of equal stamps; `check` tests
  // the plausibility of each Fast DDS sample. Best-effort topics may lose a sample on either
  // side: a Cyclone sample whose stamp Fast DDS never saw is skipped, within a bounded time.
  template <class C, class F, class FPubSub>
  void CompareStreams(const dds_topic_descriptor_t* desc, const std::string& topic, const EndpointQos& qos,
                      dds_qos_t* cyclone_qos, int pairs, const std::function<void(const F&)>& check) {
    ASSERT_TRUE(fastdds_ && cyclone_);
    SCOPED_TRACE(topic);
    auto fast = Reader<F, FPubSub>::Create(fastdds_, topic, qos, nullptr, 128);
    ASSERT_TRUE(fast.ok()) << fast.status().ToString();
    auto cyc = testing::CycloneCreate(cyclone_->get(), desc, topic, cyclone_qos, false);
    ASSERT_TRUE(cyc.ok()) << cyc.status().ToString();
    int compared = 0, skipped = 0;
    std::string diff;
    testing::CycloneTakeUntil<C>(
        cyc->entity.get(),
        [&](const C& c) {
          const int64_t stamp = StampOf(c);
          bool same = false;
          const auto f = (*fast)->WaitFor(
              [&](const F& x) {
                if (StampOf(x) != stamp) return false;
                const std::string d = DiffOf(c, x);
                if (d.empty()) same = true;
                if (!same && diff.empty()) diff = d;
                return same;
              },
              milliseconds(500));
          if (!f) {
            ++skipped;
            return !diff.empty();  // a stamp matched but the values differ: stop and fail below
          }
          check(*f);
          return ++compared >= pairs;
        },
        milliseconds(15000));
    std::printf("%s: %d sample pairs equal, %d Cyclone samples without a Fast DDS twin\n", topic.c_str(), compared,
                skipped);
    EXPECT_EQ(diff, "") << "same stamp, different values";
    EXPECT_GE(compared, pairs);
  }

  static int64_t StampOf(const sensor_msgs_msg_dds__JointState_& m) { return StampNs(m.header.stamp); }
  static int64_t StampOf(const sensor_msgs::msg::JointState& m) { return StampNs(m.header().stamp()); }
  static int64_t StampOf(const sensor_msgs_msg_dds__Image_& m) { return StampNs(m.header.stamp); }
  static int64_t StampOf(const sensor_msgs::msg::Image& m) { return StampNs(m.header().stamp()); }
  static int64_t StampOf(const sensor_msgs_msg_dds__CameraInfo_& m) { return StampNs(m.header.stamp); }
  static int64_t StampOf(const sensor_msgs::msg::CameraInfo& m) { return StampNs(m.header().stamp()); }
  static int64_t StampOf(const tf2_msgs_msg_dds__TFMessage_& m) {
    return m.transforms._length ? StampNs(m.transforms._buffer[0].header.stamp) : -1;
  }
  static int64_t StampOf(const tf2_msgs::msg::TFMessage& m) {
    return m.transforms().empty() ? -1 : StampNs(m.transforms()[0].header().stamp());
  }

  static dds::RosInterface* ros_;
  static process::ChildProcess* sim_;
  static dds::Entity* cyclone_;
  static Participant* fastdds_;
};

dds::RosInterface* InteropSimTest::ros_ = nullptr;
process::ChildProcess* InteropSimTest::sim_ = nullptr;
dds::Entity* InteropSimTest::cyclone_ = nullptr;
Participant* InteropSimTest::fastdds_ = nullptr;

TEST_F(InteropSimTest, JointStatesDecodeTheSameInBothStacks) {
  const std::vector<std::string> ur = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                       "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
  CompareStreams<sensor_msgs_msg_dds__JointState_, sensor_msgs::msg::JointState,
                 sensor_msgs::msg::JointStatePubSubType>(
      &sensor_msgs_msg_dds__JointState__desc, ros_->DdsTopic(ros_->joint_states), StateQos(), dds::CreateStateQos(5),
      10, [&](const sensor_msgs::msg::JointState& m) {
        EXPECT_EQ(m.name(), ur);
        ASSERT_EQ(m.position().size(), 6u);
        for (double q : m.position()) EXPECT_TRUE(std::isfinite(q) && std::abs(q) < 2 * M_PI + 1e-9) << q;
        EXPECT_GT(StampOf(m), 0);
      });
}

TEST_F(InteropSimTest, ColorImagesDecodeTheSameInBothStacks) {
  CompareStreams<sensor_msgs_msg_dds__Image_, sensor_msgs::msg::Image, sensor_msgs::msg::ImagePubSubType>(
      &sensor_msgs_msg_dds__Image__desc, ros_->DdsTopic(ros_->cameras[0].color), StateQos(), dds::CreateStateQos(5), 3,
      [](const sensor_msgs::msg::Image& m) {
        EXPECT_EQ(m.width(), 128u);
        EXPECT_EQ(m.height(), 128u);
        EXPECT_EQ(m.encoding(), "rgb8");
        EXPECT_EQ(m.step(), 128u * 3);
        ASSERT_EQ(m.data().size(), 128u * 128 * 3);
        // A rendered scene, not a blank buffer.
        const auto [lo, hi] = std::minmax_element(m.data().begin(), m.data().end());
        EXPECT_GT(int{*hi} - int{*lo}, 50);
      });
}

TEST_F(InteropSimTest, DepthImagesDecodeTheSameInBothStacks) {
  CompareStreams<sensor_msgs_msg_dds__Image_, sensor_msgs::msg::Image, sensor_msgs::msg::ImagePubSubType>(
      &sensor_msgs_msg_dds__Image__desc, ros_->DdsTopic(ros_->cameras[0].depth), StateQos(), dds::CreateStateQos(5), 3,
      [](const sensor_msgs::msg::Image& m) {
        EXPECT_EQ(m.width(), 128u);
        EXPECT_EQ(m.height(), 128u);
        EXPECT_EQ(m.encoding(), "32FC1");
        EXPECT_EQ(m.is_bigendian(), 0);
        EXPECT_EQ(m.step(), 128u * 4);
        ASSERT_EQ(m.data().size(), 128u * 128 * 4);
        // Metres to the table and objects in front of the camera: some returns, all plausible.
        int returns = 0;
        for (size_t i = 0; i < 128 * 128; ++i) {
          float d;
          std::memcpy(&d, &m.data()[i * 4], 4);
          if (std::isfinite(d) && d > 0) {
            ++returns;
            EXPECT_LT(d, 10.0f);
          }
        }
        EXPECT_GT(returns, 128 * 128 / 4);
      });
}

TEST_F(InteropSimTest, CameraInfoDecodesTheSameInBothStacks) {
  CompareStreams<sensor_msgs_msg_dds__CameraInfo_, sensor_msgs::msg::CameraInfo,
                 sensor_msgs::msg::CameraInfoPubSubType>(
      &sensor_msgs_msg_dds__CameraInfo__desc, ros_->DdsTopic(ros_->cameras[0].camera_info), StateQos(),
      dds::CreateStateQos(5), 3, [](const sensor_msgs::msg::CameraInfo& m) {
        EXPECT_EQ(m.width(), 128u);
        EXPECT_EQ(m.height(), 128u);
        EXPECT_GT(m.k()[0], 0.0);  // fx
        EXPECT_GT(m.k()[4], 0.0);  // fy
        EXPECT_EQ(m.k()[8], 1.0);
      });
}

TEST_F(InteropSimTest, TfStaticDecodesTheSameInBothStacks) {
  dds_qos_t* latched = dds::CreateCommandQos(1);
  dds_qset_durability(latched, DDS_DURABILITY_TRANSIENT_LOCAL);
  const std::string optical = ros_->cameras[0].camera + "_optical_frame";
  CompareStreams<tf2_msgs_msg_dds__TFMessage_, tf2_msgs::msg::TFMessage, tf2_msgs::msg::TFMessagePubSubType>(
      &tf2_msgs_msg_dds__TFMessage__desc, ros_->DdsTopic(ros_->tf_static), LatchedQos(), latched, 1,
      [&](const tf2_msgs::msg::TFMessage& m) {
        bool found = false;
        for (const auto& t : m.transforms()) {
          if (t.child_frame_id() != optical) continue;
          found = true;
          const auto& r = t.transform().rotation();
          EXPECT_NEAR(r.x() * r.x() + r.y() * r.y() + r.z() * r.z() + r.w() * r.w(), 1.0, 1e-6);
        }
        EXPECT_TRUE(found) << "no transform to " << optical;
      });
}

}  // namespace
}  // namespace behact::interop
