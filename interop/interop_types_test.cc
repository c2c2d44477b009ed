// Every message type the bridge and the simulator publish or consume, sent by Cyclone DDS (our
// proto/dds types) and received by eProsima Fast DDS (fastddsgen types from interop/idl), and
// back, on the topics ROS 2 uses; every field of every received sample is compared with what
// was sent. Both participants live in this process, on a domain of its own, Cyclone in its
// loopback-only configuration and Fast DDS with interop::LoopbackParticipantQos.
#include <unistd.h>

#include <deque>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "behact_msgs/msg/SuctionCommandPubSubTypes.h"
#include "behact_msgs/msg/SuctionStatePubSubTypes.h"
#include "interop/fastdds_participant.h"
#include "interop/testing/cyclone_peer.h"
#include "sensor_msgs/msg/CameraInfoPubSubTypes.h"
#include "sensor_msgs/msg/ImagePubSubTypes.h"
#include "sensor_msgs/msg/JointStatePubSubTypes.h"
#include "std_msgs/msg/BoolPubSubTypes.h"
#include "std_msgs/msg/StringPubSubTypes.h"
#include "tf2_msgs/msg/TFMessagePubSubTypes.h"
#include "trajectory_msgs/msg/JointTrajectoryPubSubTypes.h"

namespace behact::interop {
namespace {

using std::chrono::milliseconds;
using testing::DiffOf;

// A DDS domain of this process's own (the interop tests use 20..99).
uint32_t TestDomain() { return 20 + static_cast<uint32_t>(getpid() % 80); }

// Storage behind the pointers of Cyclone's C samples; element addresses stay fixed.
class Arena {
 public:
  char* Str(const std::string& s) { return strings_.emplace_back(s).data(); }
  dds_sequence_string Strs(const std::vector<std::string>& v) {
    std::vector<char*>& p = pointers_.emplace_back();
    for (const std::string& s : v) p.push_back(Str(s));
    return {Size(p), Size(p), p.data(), false};
  }
  dds_sequence_double Doubles(const std::vector<double>& v) {
    std::vector<double>& b = doubles_.emplace_back(v);
    return {Size(b), Size(b), b.data(), false};
  }
  dds_sequence_uint8 Bytes(const std::vector<uint8_t>& v) {
    std::vector<uint8_t>& b = bytes_.emplace_back(v);
    return {Size(b), Size(b), b.data(), false};
  }
  template <class T>
  T* Array(size_t n) {
    auto v = std::make_shared<std::vector<T>>(n);
    T* data = v->data();
    blocks_.push_back(std::move(v));
    return data;
  }

 private:
  template <class V>
  static uint32_t Size(const V& v) {
    return static_cast<uint32_t>(v.size());
  }
  std::deque<std::string> strings_;
  std::deque<std::vector<char*>> pointers_;
  std::deque<std::vector<double>> doubles_;
  std::deque<std::vector<uint8_t>> bytes_;
  std::deque<std::shared_ptr<void>> blocks_;
};

// Fast DDS sample -> the same values as a Cyclone sample.
builtin_interfaces_msg_dds__Time_ ToCyclone(const builtin_interfaces::msg::Time& t) {
  builtin_interfaces_msg_dds__Time_ c;
  c.sec = t.sec();
  c.nanosec = t.nanosec();
  return c;
}
builtin_interfaces_msg_dds__Duration_ ToCyclone(const builtin_interfaces::msg::Duration& t) {
  builtin_interfaces_msg_dds__Duration_ c;
  c.sec = t.sec();
  c.nanosec = t.nanosec();
  return c;
}
std_msgs_msg_dds__Header_ ToCyclone(Arena& a, const std_msgs::msg::Header& h) {
  std_msgs_msg_dds__Header_ c;
  c.stamp = ToCyclone(h.stamp());
  c.frame_id = a.Str(h.frame_id());
  return c;
}
sensor_msgs_msg_dds__JointState_ ToCyclone(Arena& a, const sensor_msgs::msg::JointState& m) {
  sensor_msgs_msg_dds__JointState_ c;
  c.header = ToCyclone(a, m.header());
  c.name = a.Strs(m.name());
  c.position = a.Doubles(m.position());
  c.velocity = a.Doubles(m.velocity());
  c.effort = a.Doubles(m.effort());
  return c;
}
trajectory_msgs_msg_dds__JointTrajectory_ ToCyclone(Arena& a, const trajectory_msgs::msg::JointTrajectory& m) {
  trajectory_msgs_msg_dds__JointTrajectory_ c;
  c.header = ToCyclone(a, m.header());
  c.joint_names = a.Strs(m.joint_names());
  const uint32_t n = static_cast<uint32_t>(m.points().size());
  auto* points = a.Array<trajectory_msgs_msg_dds__JointTrajectoryPoint_>(n);
  for (uint32_t i = 0; i < n; ++i) {
    const auto& p = m.points()[i];
    points[i].positions = a.Doubles(p.positions());
    points[i].velocities = a.Doubles(p.velocities());
    points[i].accelerations = a.Doubles(p.accelerations());
    points[i].effort = a.Doubles(p.effort());
    points[i].time_from_start = ToCyclone(p.time_from_start());
  }
  c.points = {n, n, points, false};
  return c;
}
sensor_msgs_msg_dds__Image_ ToCyclone(Arena& a, const sensor_msgs::msg::Image& m) {
  sensor_msgs_msg_dds__Image_ c;
  c.header = ToCyclone(a, m.header());
  c.height = m.height();
  c.width = m.width();
  c.encoding = a.Str(m.encoding());
  c.is_bigendian = m.is_bigendian();
  c.step = m.step();
  c.data = a.Bytes(m.data());
  return c;
}
sensor_msgs_msg_dds__CameraInfo_ ToCyclone(Arena& a, const sensor_msgs::msg::CameraInfo& m) {
  sensor_msgs_msg_dds__CameraInfo_ c;
  c.header = ToCyclone(a, m.header());
  c.height = m.height();
  c.width = m.width();
  c.distortion_model = a.Str(m.distortion_model());
  c.d = a.Doubles(m.d());
  for (int i = 0; i < 9; ++i) c.k[i] = m.k()[i];
  for (int i = 0; i < 9; ++i) c.r[i] = m.r()[i];
  for (int i = 0; i < 12; ++i) c.p[i] = m.p()[i];
  c.binning_x = m.binning_x();
  c.binning_y = m.binning_y();
  c.roi.x_offset = m.roi().x_offset();
  c.roi.y_offset = m.roi().y_offset();
  c.roi.height = m.roi().height();
  c.roi.width = m.roi().width();
  c.roi.do_rectify = m.roi().do_rectify();
  return c;
}
tf2_msgs_msg_dds__TFMessage_ ToCyclone(Arena& a, const tf2_msgs::msg::TFMessage& m) {
  tf2_msgs_msg_dds__TFMessage_ c;
  const uint32_t n = static_cast<uint32_t>(m.transforms().size());
  auto* t = a.Array<geometry_msgs_msg_dds__TransformStamped_>(n);
  for (uint32_t i = 0; i < n; ++i) {
    const auto& x = m.transforms()[i];
    t[i].header = ToCyclone(a, x.header());
    t[i].child_frame_id = a.Str(x.child_frame_id());
    const auto& tr = x.transform().translation();
    const auto& r = x.transform().rotation();
    t[i].transform.translation.x = tr.x();
    t[i].transform.translation.y = tr.y();
    t[i].transform.translation.z = tr.z();
    t[i].transform.rotation.x = r.x();
    t[i].transform.rotation.y = r.y();
    t[i].transform.rotation.z = r.z();
    t[i].transform.rotation.w = r.w();
  }
  c.transforms = {n, n, t, false};
  return c;
}
behact_msgs_msg_dds__SuctionCommand_ ToCyclone(Arena& a, const behact_msgs::msg::SuctionCommand& m) {
  behact_msgs_msg_dds__SuctionCommand_ c;
  c.header = ToCyclone(a, m.header());
  c.on = m.on();
  return c;
}
behact_msgs_msg_dds__SuctionState_ ToCyclone(Arena& a, const behact_msgs::msg::SuctionState& m) {
  behact_msgs_msg_dds__SuctionState_ c;
  c.header = ToCyclone(a, m.header());
  c.on = m.on();
  c.holding = m.holding();
  c.held_object = a.Str(m.held_object());
  return c;
}
std_msgs_msg_dds__Bool_ ToCyclone(Arena&, const std_msgs::msg::Bool& m) {
  std_msgs_msg_dds__Bool_ c;
  c.data = m.data();
  return c;
}
std_msgs_msg_dds__String_ ToCyclone(Arena& a, const std_msgs::msg::String& m) {
  std_msgs_msg_dds__String_ c;
  c.data = a.Str(m.data());
  return c;
}

// Samples with distinctive values in every field: odd and negative stamps, odd strings,
// empty and non-empty sequences. `v` picks one of two different samples.
std_msgs::msg::Header Header(int v, const std::string& frame) {
  std_msgs::msg::Header h;
  h.stamp().sec(v == 1 ? -7 : 1700000123);
  h.stamp().nanosec(v == 1 ? 999999999u : 1u);
  h.frame_id(frame);
  return h;
}

sensor_msgs::msg::JointState JointStateSample(int v) {
  sensor_msgs::msg::JointState m;
  m.header(Header(v, v == 1 ? "base_link" : "odd frame/with spaces & #"));
  m.name({"shoulder_pan_joint", "", "wrist 3 ~!@"});
  if (v == 1) {
    m.position({-2.718281828459045, 1e-300, 6.02214076e23});
    m.effort({0.25});  // velocity stays empty
  } else {
    m.velocity({-0.5, 3.25, -1e-12});
    m.effort({});  // position stays empty
  }
  return m;
}

trajectory_msgs::msg::JointTrajectory TrajectorySample(int v) {
  trajectory_msgs::msg::JointTrajectory m;
  m.header(Header(v, "base_link"));
  m.joint_names(
      {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"});
  for (int i = 0; i < 4; ++i) {
    trajectory_msgs::msg::JointTrajectoryPoint p;
    std::vector<double> q;
    for (int j = 0; j < 6; ++j) q.push_back((v == 1 ? 0.1 : -0.3) * (i + 1) + 0.01 * j);
    p.positions(q);
    if (i != 2) p.velocities(std::vector<double>(6, 0.5 * i - (v == 1 ? 0.75 : 1.25)));
    if (i == 1) p.accelerations({-4.0, 4.0, 0.0, 1.5, -1.5, 2.0});
    if (i == 3) p.effort({10.5});
    p.time_from_start().sec(i == 0 ? -1 : i);
    p.time_from_start().nanosec(i == 0 ? 999999999u : 20000000u * static_cast<uint32_t>(i + v));
    m.points().push_back(p);
  }
  return m;
}

sensor_msgs::msg::Image ImageSample(int v) {
  sensor_msgs::msg::Image m;
  m.header(Header(v, "front_optical_frame"));
  // A 128x128 frame (larger than one UDP datagram: fragmented) with row padding.
  m.height(v == 1 ? 128 : 3);
  m.width(v == 1 ? 128 : 5);
  m.encoding(v == 1 ? "bgr8" : "16UC1");
  m.is_bigendian(v == 1 ? 0 : 1);
  m.step(v == 1 ? 128 * 3 + 8 : 5 * 2 + 2);
  std::vector<uint8_t> data(static_cast<size_t>(m.step()) * m.height());
  for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<uint8_t>(i * 37 + v * 11 + i / 251);
  m.data(data);
  return m;
}

sensor_msgs::msg::CameraInfo CameraInfoSample(int v) {
  sensor_msgs::msg::CameraInfo m;
  m.header(Header(v, "front_optical_frame"));
  m.height(v == 1 ? 480 : 128);
  m.width(v == 1 ? 640 : 96);
  m.distortion_model(v == 1 ? "plumb_bob" : "equidistant");
  if (v == 1) m.d({-0.28, 0.07, 1e-4, -2e-4, 0.0125});  // v == 2: empty
  for (int i = 0; i < 9; ++i) m.k()[i] = 100.0 * v + i + 0.5;
  for (int i = 0; i < 9; ++i) m.r()[i] = -0.1 * i - v;
  for (int i = 0; i < 12; ++i) m.p()[i] = 1000.25 * v - i;
  m.binning_x(2 + v);
  m.binning_y(3 + v);
  m.roi().x_offset(11u * v);
  m.roi().y_offset(13u * v);
  m.roi().height(17u * v);
  m.roi().width(19u * v);
  m.roi().do_rectify(true);
  return m;
}

tf2_msgs::msg::TFMessage TfSample(int v) {
  tf2_msgs::msg::TFMessage m;
  for (int i = 0; i < 2; ++i) {
    geometry_msgs::msg::TransformStamped t;
    t.header(Header(v, i == 0 ? "base_link" : "world"));
    t.child_frame_id(i == 0 ? "front_optical_frame" : "tool0 (suction)");
    t.transform().translation().x(0.1 * v + i);
    t.transform().translation().y(-1.2 * v - i);
    t.transform().translation().z(0.6 + 1e-9 * i);
    t.transform().rotation().x(0.5 * v);
    t.transform().rotation().y(-0.5);
    t.transform().rotation().z(0.25 * i);
    t.transform().rotation().w(-0.75);
    m.transforms().push_back(t);
  }
  return m;
}

behact_msgs::msg::SuctionCommand SuctionCommandSample(int v) {
  behact_msgs::msg::SuctionCommand m;
  m.header(Header(v, "tool0"));
  m.on(true);
  return m;
}

behact_msgs::msg::SuctionState SuctionStateSample(int v) {
  behact_msgs::msg::SuctionState m;
  m.header(Header(v, "tool0"));
  m.on(true);
  m.holding(v == 1);
  m.held_object(v == 1 ? "red_cube#3" : "poker_box (lid)");
  return m;
}

std_msgs::msg::Bool BoolSample(int) {
  std_msgs::msg::Bool m;
  m.data(true);
  return m;
}

std_msgs::msg::String StringSample(int v) {
  std_msgs::msg::String m;
  m.data(v == 1 ? "{\"plan\": [\"pick\", \"place\"], \"tab\":\t\"x\"}" : std::string(300, 'z') + " end");
  return m;
}

class InteropTypesTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto c = dds::CreateParticipant(TestDomain());
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    cyclone_ = new dds::Entity(std::move(*c));
    auto f = Participant::Create(TestDomain(), "interop_types_test");
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    fastdds_ = f->release();
  }
  static void TearDownTestSuite() {
    delete fastdds_;
    delete cyclone_;
  }

  // Cyclone writes ToCyclone(MakeSample(1)) and Fast DDS must receive exactly MakeSample(1);
  // then Fast DDS writes MakeSample(2) and Cyclone must decode exactly those values.
  template <class C, class F, class FPubSub>
  void RoundTrip(const dds_topic_descriptor_t* desc, const std::string& topic, F (*make_sample)(int),
                 Participant* fast = nullptr) {
    if (!fast) fast = fastdds_;
    ASSERT_TRUE(cyclone_ && fast);
    const auto discovery = milliseconds(10000);
    const auto delivery = milliseconds(5000);
    {
      SCOPED_TRACE("Cyclone -> Fast DDS on " + topic);
      const F sent = make_sample(1);
      Arena arena;
      const C sent_c = ToCyclone(arena, sent);
      auto reader = Reader<F, FPubSub>::Create(fast, topic, CommandQos());
      ASSERT_TRUE(reader.ok()) << reader.status().ToString();
      auto writer = testing::CycloneCreate(cyclone_->get(), desc, topic, dds::CreateCommandQos(10), true);
      ASSERT_TRUE(writer.ok()) << writer.status().ToString();
      ASSERT_TRUE(testing::CycloneWaitForMatch(writer->entity.get(), DDS_PUBLICATION_MATCHED_STATUS, 1, discovery));
      ASSERT_TRUE((*reader)->matched().WaitFor(1, discovery));
      ASSERT_EQ(dds_write(writer->entity.get(), &sent_c), DDS_RETCODE_OK);
      const std::optional<F> got = (*reader)->WaitFor([](const F&) { return true; }, delivery);
      ASSERT_TRUE(got.has_value()) << "Fast DDS received nothing";
      EXPECT_EQ(DiffOf(sent_c, *got), "");
      EXPECT_TRUE(*got == sent);  // fastddsgen's operator==: every field
    }
    {
      SCOPED_TRACE("Fast DDS -> Cyclone on " + topic);
      const F sent = make_sample(2);
      auto writer = Writer<F, FPubSub>::Create(fast, topic, CommandQos());
      ASSERT_TRUE(writer.ok()) << writer.status().ToString();
      auto reader = testing::CycloneCreate(cyclone_->get(), desc, topic, dds::CreateCommandQos(10), false);
      ASSERT_TRUE(reader.ok()) << reader.status().ToString();
      ASSERT_TRUE(testing::CycloneWaitForMatch(reader->entity.get(), DDS_SUBSCRIPTION_MATCHED_STATUS, 1, discovery));
      ASSERT_TRUE((*writer)->matched().WaitFor(1, discovery));
      ASSERT_TRUE((*writer)->Write(sent).ok());
      std::string diff = "nothing received";
      testing::CycloneTakeUntil<C>(
          reader->entity.get(),
          [&](const C& got) {
            diff = DiffOf(got, sent);
            return true;
          },
          delivery);
      EXPECT_EQ(diff, "");
    }
  }

  static dds::Entity* cyclone_;
  static Participant* fastdds_;
};

dds::Entity* InteropTypesTest::cyclone_ = nullptr;
Participant* InteropTypesTest::fastdds_ = nullptr;

TEST_F(InteropTypesTest, JointState) {
  RoundTrip<sensor_msgs_msg_dds__JointState_, sensor_msgs::msg::JointState, sensor_msgs::msg::JointStatePubSubType>(
      &sensor_msgs_msg_dds__JointState__desc, "rt/joint_states", JointStateSample);
}

TEST_F(InteropTypesTest, JointTrajectory) {
  RoundTrip<trajectory_msgs_msg_dds__JointTrajectory_, trajectory_msgs::msg::JointTrajectory,
            trajectory_msgs::msg::JointTrajectoryPubSubType>(&trajectory_msgs_msg_dds__JointTrajectory__desc,
                                                             "rt/joint_trajectory_controller/joint_trajectory",
                                                             TrajectorySample);
}

TEST_F(InteropTypesTest, Image) {
  RoundTrip<sensor_msgs_msg_dds__Image_, sensor_msgs::msg::Image, sensor_msgs::msg::ImagePubSubType>(
      &sensor_msgs_msg_dds__Image__desc, "rt/camera/front/color/image_raw", ImageSample);
}

TEST_F(InteropTypesTest, CameraInfo) {
  RoundTrip<sensor_msgs_msg_dds__CameraInfo_, sensor_msgs::msg::CameraInfo, sensor_msgs::msg::CameraInfoPubSubType>(
      &sensor_msgs_msg_dds__CameraInfo__desc, "rt/camera/front/color/camera_info", CameraInfoSample);
}

TEST_F(InteropTypesTest, TfMessage) {
  RoundTrip<tf2_msgs_msg_dds__TFMessage_, tf2_msgs::msg::TFMessage, tf2_msgs::msg::TFMessagePubSubType>(
      &tf2_msgs_msg_dds__TFMessage__desc, "rt/tf_static", TfSample);
}

TEST_F(InteropTypesTest, SuctionCommand) {
  RoundTrip<behact_msgs_msg_dds__SuctionCommand_, behact_msgs::msg::SuctionCommand,
            behact_msgs::msg::SuctionCommandPubSubType>(&behact_msgs_msg_dds__SuctionCommand__desc,
                                                        "rt/suction/command", SuctionCommandSample);
}

TEST_F(InteropTypesTest, SuctionState) {
  RoundTrip<behact_msgs_msg_dds__SuctionState_, behact_msgs::msg::SuctionState,
            behact_msgs::msg::SuctionStatePubSubType>(&behact_msgs_msg_dds__SuctionState__desc, "rt/suction/state",
                                                      SuctionStateSample);
}

TEST_F(InteropTypesTest, StdBool) {
  RoundTrip<std_msgs_msg_dds__Bool_, std_msgs::msg::Bool, std_msgs::msg::BoolPubSubType>(
      &std_msgs_msg_dds__Bool__desc, "rt/suction_gripper/command", BoolSample);
}

TEST_F(InteropTypesTest, StdString) {
  RoundTrip<std_msgs_msg_dds__String_, std_msgs::msg::String, std_msgs::msg::StringPubSubType>(
      &std_msgs_msg_dds__String__desc, "rt/behact/job", StringSample);
}

// The XML profile interop/README.md gives ROS 2 nodes on rmw_fastrtps discovers Cyclone too.
TEST_F(InteropTypesTest, XmlProfileForRos2NodesDiscoversCyclone) {
  auto p = Participant::CreateFromProfile(TestDomain(), "interop/fastdds_loopback_profile.xml", "behact_loopback");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  RoundTrip<sensor_msgs_msg_dds__JointState_, sensor_msgs::msg::JointState, sensor_msgs::msg::JointStatePubSubType>(
      &sensor_msgs_msg_dds__JointState__desc, "rt/joint_states_xml", JointStateSample, p->get());
}

}  // namespace
}  // namespace behact::interop
