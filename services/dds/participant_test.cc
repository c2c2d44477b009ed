#include "services/dds/participant.h"

#include <unistd.h>

#include <gtest/gtest.h>

#include "sensor_msgs.h"
#include "services/dds/ros_interface.h"
#include "std_msgs.h"

namespace behact::dds {
namespace {

// A domain of its own per test process, so concurrent test runs never hear each other.
uint32_t TestDomain() { return 100 + static_cast<uint32_t>(getpid() % 100); }

// Waits (bounded) until `writer` has matched `count` readers.
bool WaitForMatch(dds_entity_t writer, int count) {
  for (int i = 0; i < 2500; ++i) {
    dds_publication_matched_status_t st;
    if (dds_get_publication_matched_status(writer, &st) == 0 && int(st.current_count) >= count) return true;
    dds_sleepfor(DDS_MSECS(2));
  }
  return false;
}

TEST(DdsParticipantTest, JointStateRoundTripsOnLoopback) {
  auto pp = CreateParticipant(TestDomain());
  ASSERT_TRUE(pp.ok()) << pp.status().ToString();
  Entity topic(
      dds_create_topic(pp->get(), &sensor_msgs_msg_dds__JointState__desc, "rt/joint_states", nullptr, nullptr));
  ASSERT_TRUE(topic);
  dds_qos_t* qos = CreateCommandQos(10);
  Entity reader(dds_create_reader(pp->get(), topic.get(), qos, nullptr));
  Entity writer(dds_create_writer(pp->get(), topic.get(), qos, nullptr));
  dds_delete_qos(qos);
  ASSERT_TRUE(reader && writer);

  // Wait until the writer has matched the reader (bounded), then publish.
  Entity waitset(dds_create_waitset(pp->get()));
  ASSERT_EQ(dds_set_status_mask(writer.get(), DDS_PUBLICATION_MATCHED_STATUS), 0);
  ASSERT_GE(dds_waitset_attach(waitset.get(), writer.get(), writer.get()), 0);
  ASSERT_GT(dds_waitset_wait(waitset.get(), nullptr, 0, DDS_SECS(5)), 0);

  double position[2] = {0.5, -1.25};
  char name0[] = "shoulder_pan_joint";
  char name1[] = "elbow_joint";
  char* names[2] = {name0, name1};
  char frame[] = "base_link";
  sensor_msgs_msg_dds__JointState_ msg{};
  msg.header.stamp = ToRosTime(1234567890123);
  msg.header.frame_id = frame;
  msg.name._buffer = names;
  msg.name._length = msg.name._maximum = 2;
  msg.position._buffer = position;
  msg.position._length = msg.position._maximum = 2;
  ASSERT_EQ(dds_write(writer.get(), &msg), 0);

  Entity rs(dds_create_waitset(pp->get()));
  Entity cond(dds_create_readcondition(reader.get(), DDS_ANY_STATE));
  ASSERT_GE(dds_waitset_attach(rs.get(), cond.get(), 0), 0);
  ASSERT_GT(dds_waitset_wait(rs.get(), nullptr, 0, DDS_SECS(5)), 0);
  void* samples[1] = {nullptr};
  dds_sample_info_t info[1];
  ASSERT_EQ(dds_take(reader.get(), samples, info, 1, 1), 1);
  ASSERT_TRUE(info[0].valid_data);
  auto* got = static_cast<sensor_msgs_msg_dds__JointState_*>(samples[0]);
  EXPECT_EQ(got->position._length, 2u);
  EXPECT_DOUBLE_EQ(got->position._buffer[1], -1.25);
  EXPECT_STREQ(got->name._buffer[0], "shoulder_pan_joint");
  EXPECT_EQ(FromRosTime(got->header.stamp), 1234567890123);
  dds_return_loan(reader.get(), samples, 1);
}

// A malformed sample never reaches a reader: Cyclone deserialises (and validates) the CDR of
// every sample against the reader's type before it is stored, and drops one that is cut
// short. Here the bad bytes come from a writer whose type carries the JointState name but
// only a Header (no XTypes information, so it matches by name, as a non-XTypes DDS would):
// each of its samples is a JointState truncated after the header.
TEST(DdsParticipantTest, TruncatedCdrIsDroppedBeforeTheReaderSeesIt) {
  auto reader_pp = CreateParticipant(TestDomain());
  auto bad_pp = CreateParticipant(TestDomain());
  auto good_pp = CreateParticipant(TestDomain());
  ASSERT_TRUE(reader_pp.ok() && bad_pp.ok() && good_pp.ok());
  const char* name = "rt/truncated_test/joint_states";
  Entity topic(dds_create_topic(reader_pp->get(), &sensor_msgs_msg_dds__JointState__desc, name, nullptr, nullptr));
  dds_qos_t* qos = CreateCommandQos(10);
  Entity reader(dds_create_reader(reader_pp->get(), topic.get(), qos, nullptr));

  const dds_topic_descriptor_t& header = std_msgs_msg_dds__Header__desc;
  const dds_topic_descriptor_t truncated = {
      .m_size = header.m_size,
      .m_align = header.m_align,
      .m_flagset = header.m_flagset & ~uint32_t(DDS_TOPIC_XTYPES_METADATA),
      .m_nkeys = 0,
      .m_typename = sensor_msgs_msg_dds__JointState__desc.m_typename,
      .m_keys = nullptr,
      .m_nops = header.m_nops,
      .m_ops = header.m_ops,
      .m_meta = "",
      .type_information = {nullptr, 0},
      .type_mapping = {nullptr, 0},
      .restrict_data_representation = 0,
  };
  Entity bad_topic(dds_create_topic(bad_pp->get(), &truncated, name, nullptr, nullptr));
  ASSERT_TRUE(bad_topic) << dds_strretcode(bad_topic.get());
  Entity bad_writer(dds_create_writer(bad_pp->get(), bad_topic.get(), qos, nullptr));
  Entity good_topic(dds_create_topic(good_pp->get(), &sensor_msgs_msg_dds__JointState__desc, name, nullptr, nullptr));
  Entity good_writer(dds_create_writer(good_pp->get(), good_topic.get(), qos, nullptr));
  dds_delete_qos(qos);
  ASSERT_TRUE(reader && bad_writer && good_writer);
  ASSERT_TRUE(WaitForMatch(bad_writer.get(), 1)) << "the truncated writer never matched the reader";
  ASSERT_TRUE(WaitForMatch(good_writer.get(), 1));

  char frame[] = "base_link";
  std_msgs_msg_dds__Header_ cut{};
  cut.stamp = ToRosTime(111);
  cut.frame_id = frame;
  for (int i = 0; i < 3; ++i) ASSERT_EQ(dds_write(bad_writer.get(), &cut), 0);
  // Then a well-formed sample. Delivery between participants of one process is synchronous in
  // dds_write, so once it has arrived the bad ones have been delivered or dropped.
  double position[1] = {0.25};
  sensor_msgs_msg_dds__JointState_ good{};
  good.header.stamp = ToRosTime(222);
  good.header.frame_id = frame;
  good.position = {1, 1, position, false};
  ASSERT_EQ(dds_write(good_writer.get(), &good), 0);

  int valid = 0;
  int64_t stamp = 0;
  for (int i = 0; i < 2500 && valid == 0; ++i) {
    void* samples[8] = {nullptr};
    dds_sample_info_t info[8];
    const int n = dds_take(reader.get(), samples, info, 8, 8);
    for (int k = 0; k < n; ++k) {
      if (!info[k].valid_data) continue;
      ++valid;
      stamp = FromRosTime(static_cast<sensor_msgs_msg_dds__JointState_*>(samples[k])->header.stamp);
    }
    if (n > 0) dds_return_loan(reader.get(), samples, n);
    if (valid == 0) dds_sleepfor(DDS_MSECS(2));
  }
  EXPECT_EQ(valid, 1);
  EXPECT_EQ(stamp, 222);
  // Nothing else is queued: the truncated samples were dropped, not delayed.
  void* samples[8] = {nullptr};
  dds_sample_info_t info[8];
  const int n = dds_take(reader.get(), samples, info, 8, 8);
  int late = 0;
  for (int k = 0; k < n; ++k) late += info[k].valid_data ? 1 : 0;
  if (n > 0) dds_return_loan(reader.get(), samples, n);
  EXPECT_EQ(late, 0);
  // Cyclone said so in its log, and the drops are counted per type.
  EXPECT_GT(MalformedSamples().Get("type:sensor_msgs::msg::dds_::JointState_", "malformed_cdr"), 0u);
}

TEST(DdsParticipantTest, BadDomainIsRejected) {
  EXPECT_EQ(CreateParticipant(500).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace behact::dds
