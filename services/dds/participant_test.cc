#include "services/dds/participant.h"

#include <unistd.h>

#include <gtest/gtest.h>

#include "sensor_msgs.h"
#include "topics.h"

namespace behact::dds {
namespace {

// A domain of its own per test process, so concurrent test runs never hear each other.
uint32_t TestDomain() { return 100 + static_cast<uint32_t>(getpid() % 100); }

TEST(DdsParticipantTest, JointStateRoundTripsOnLoopback) {
  auto pp = CreateParticipant(TestDomain());
  ASSERT_TRUE(pp.ok()) << pp.status().ToString();
  Entity topic(
      dds_create_topic(pp->get(), &sensor_msgs_msg_dds__JointState__desc, dds_topics::kJointStates, nullptr, nullptr));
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

TEST(DdsParticipantTest, BadDomainIsRejected) {
  EXPECT_EQ(CreateParticipant(500).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace behact::dds
