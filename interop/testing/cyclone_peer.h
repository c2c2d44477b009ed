#pragma once
/// Test helpers that put the two DDS implementations side by side: field-by-field comparison
/// of a Cyclone sample (idlc's C structs from proto/dds) with a Fast DDS sample (fastddsgen's
/// classes from interop/idl), and small Cyclone readers and writers with bounded waits.
/// Header-only; for the interop tests and benchmark.

#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include <dds/dds.h>

#include "behact_msgs.h"
#include "behact_msgs/msg/SuctionCommand.h"
#include "behact_msgs/msg/SuctionState.h"
#include "sensor_msgs.h"
#include "sensor_msgs/msg/CameraInfo.h"
#include "sensor_msgs/msg/Image.h"
#include "sensor_msgs/msg/JointState.h"
#include "services/common/status.h"
#include "services/dds/participant.h"
#include "std_msgs.h"
#include "std_msgs/msg/Bool.h"
#include "std_msgs/msg/String.h"
#include "tf2_msgs.h"
#include "tf2_msgs/msg/TFMessage.h"
#include "trajectory_msgs.h"
#include "trajectory_msgs/msg/JointTrajectory.h"

namespace behact::interop::testing {

/// Collects the fields on which a Cyclone sample and a Fast DDS sample differ.
class Diff {
 public:
  template <class A, class B>
  void Eq(const std::string& field, const A& cyclone, const B& fastdds) {
    if (cyclone == fastdds) return;
    std::ostringstream s;
    s.precision(17);
    s << field << ": cyclone " << +cyclone << " vs fast dds " << +fastdds;
    Add(s.str());
  }
  void Eq(const std::string& field, double cyclone, double fastdds) {
    if (cyclone == fastdds || (std::isnan(cyclone) && std::isnan(fastdds))) return;
    std::ostringstream s;
    s.precision(17);
    s << field << ": cyclone " << cyclone << " vs fast dds " << fastdds;
    Add(s.str());
  }
  void Str(const std::string& field, const char* cyclone, const std::string& fastdds) {
    const std::string c = cyclone ? cyclone : "";
    if (c != fastdds) Add(field + ": cyclone '" + c + "' vs fast dds '" + fastdds + "'");
  }
  template <class Seq, class Vec>
  bool Length(const std::string& field, const Seq& cyclone, const Vec& fastdds) {
    if (cyclone._length == fastdds.size()) return true;
    Add(field + ": cyclone has " + std::to_string(cyclone._length) + " elements, fast dds " +
        std::to_string(fastdds.size()));
    return false;
  }
  template <class Seq, class T>
  void Values(const std::string& field, const Seq& cyclone, const std::vector<T>& fastdds) {
    if (!Length(field, cyclone, fastdds)) return;
    for (uint32_t i = 0; i < cyclone._length; ++i)
      Eq(field + "[" + std::to_string(i) + "]", cyclone._buffer[i], fastdds[i]);
  }
  void Bytes(const std::string& field, const dds_sequence_uint8& cyclone, const std::vector<uint8_t>& fastdds) {
    if (!Length(field, cyclone, fastdds)) return;
    for (uint32_t i = 0; i < cyclone._length; ++i) {
      if (cyclone._buffer[i] != fastdds[i]) {
        Add(field + ": first differing byte at " + std::to_string(i));
        return;
      }
    }
  }
  void Strings(const std::string& field, const dds_sequence_string& cyclone, const std::vector<std::string>& fastdds) {
    if (!Length(field, cyclone, fastdds)) return;
    for (uint32_t i = 0; i < cyclone._length; ++i) {
      Str(field + "[" + std::to_string(i) + "]", cyclone._buffer[i], fastdds[i]);
    }
  }
  void Add(const std::string& line) {
    if (++count_ <= 12) text_ += line + "\n";
  }
  /// "" when every compared field was equal.
  std::string str() const {
    return count_ <= 12 ? text_ : text_ + "... " + std::to_string(count_ - 12) + " more differences\n";
  }

 private:
  std::string text_;
  int count_ = 0;
};

inline void Compare(Diff& d, const std::string& f, const builtin_interfaces_msg_dds__Time_& c,
                    const builtin_interfaces::msg::Time& x) {
  d.Eq(f + ".sec", c.sec, x.sec());
  d.Eq(f + ".nanosec", c.nanosec, x.nanosec());
}
inline void Compare(Diff& d, const std::string& f, const builtin_interfaces_msg_dds__Duration_& c,
                    const builtin_interfaces::msg::Duration& x) {
  d.Eq(f + ".sec", c.sec, x.sec());
  d.Eq(f + ".nanosec", c.nanosec, x.nanosec());
}
inline void Compare(Diff& d, const std::string& f, const std_msgs_msg_dds__Header_& c, const std_msgs::msg::Header& x) {
  Compare(d, f + ".stamp", c.stamp, x.stamp());
  d.Str(f + ".frame_id", c.frame_id, x.frame_id());
}
inline void Compare(Diff& d, const std::string& f, const std_msgs_msg_dds__Bool_& c, const std_msgs::msg::Bool& x) {
  d.Eq(f + "data", c.data, x.data());
}
inline void Compare(Diff& d, const std::string& f, const std_msgs_msg_dds__String_& c, const std_msgs::msg::String& x) {
  d.Str(f + "data", c.data, x.data());
}
inline void Compare(Diff& d, const std::string& f, const geometry_msgs_msg_dds__Vector3_& c,
                    const geometry_msgs::msg::Vector3& x) {
  d.Eq(f + ".x", c.x, x.x());
  d.Eq(f + ".y", c.y, x.y());
  d.Eq(f + ".z", c.z, x.z());
}
inline void Compare(Diff& d, const std::string& f, const geometry_msgs_msg_dds__Quaternion_& c,
                    const geometry_msgs::msg::Quaternion& x) {
  d.Eq(f + ".x", c.x, x.x());
  d.Eq(f + ".y", c.y, x.y());
  d.Eq(f + ".z", c.z, x.z());
  d.Eq(f + ".w", c.w, x.w());
}
inline void Compare(Diff& d, const std::string& f, const geometry_msgs_msg_dds__TransformStamped_& c,
                    const geometry_msgs::msg::TransformStamped& x) {
  Compare(d, f + ".header", c.header, x.header());
  d.Str(f + ".child_frame_id", c.child_frame_id, x.child_frame_id());
  Compare(d, f + ".transform.translation", c.transform.translation, x.transform().translation());
  Compare(d, f + ".transform.rotation", c.transform.rotation, x.transform().rotation());
}
inline void Compare(Diff& d, const std::string& f, const tf2_msgs_msg_dds__TFMessage_& c,
                    const tf2_msgs::msg::TFMessage& x) {
  if (!d.Length(f + "transforms", c.transforms, x.transforms())) return;
  for (uint32_t i = 0; i < c.transforms._length; ++i) {
    Compare(d, f + "transforms[" + std::to_string(i) + "]", c.transforms._buffer[i], x.transforms()[i]);
  }
}
inline void Compare(Diff& d, const std::string& f, const sensor_msgs_msg_dds__JointState_& c,
                    const sensor_msgs::msg::JointState& x) {
  Compare(d, f + "header", c.header, x.header());
  d.Strings(f + "name", c.name, x.name());
  d.Values(f + "position", c.position, x.position());
  d.Values(f + "velocity", c.velocity, x.velocity());
  d.Values(f + "effort", c.effort, x.effort());
}
inline void Compare(Diff& d, const std::string& f, const sensor_msgs_msg_dds__Image_& c,
                    const sensor_msgs::msg::Image& x) {
  Compare(d, f + "header", c.header, x.header());
  d.Eq(f + "height", c.height, x.height());
  d.Eq(f + "width", c.width, x.width());
  d.Str(f + "encoding", c.encoding, x.encoding());
  d.Eq(f + "is_bigendian", c.is_bigendian, x.is_bigendian());
  d.Eq(f + "step", c.step, x.step());
  d.Bytes(f + "data", c.data, x.data());
}
inline void Compare(Diff& d, const std::string& f, const sensor_msgs_msg_dds__CameraInfo_& c,
                    const sensor_msgs::msg::CameraInfo& x) {
  Compare(d, f + "header", c.header, x.header());
  d.Eq(f + "height", c.height, x.height());
  d.Eq(f + "width", c.width, x.width());
  d.Str(f + "distortion_model", c.distortion_model, x.distortion_model());
  d.Values(f + "d", c.d, x.d());
  for (int i = 0; i < 9; ++i) d.Eq(f + "k[" + std::to_string(i) + "]", c.k[i], x.k()[i]);
  for (int i = 0; i < 9; ++i) d.Eq(f + "r[" + std::to_string(i) + "]", c.r[i], x.r()[i]);
  for (int i = 0; i < 12; ++i) d.Eq(f + "p[" + std::to_string(i) + "]", c.p[i], x.p()[i]);
  d.Eq(f + "binning_x", c.binning_x, x.binning_x());
  d.Eq(f + "binning_y", c.binning_y, x.binning_y());
  d.Eq(f + "roi.x_offset", c.roi.x_offset, x.roi().x_offset());
  d.Eq(f + "roi.y_offset", c.roi.y_offset, x.roi().y_offset());
  d.Eq(f + "roi.height", c.roi.height, x.roi().height());
  d.Eq(f + "roi.width", c.roi.width, x.roi().width());
  d.Eq(f + "roi.do_rectify", c.roi.do_rectify, x.roi().do_rectify());
}
inline void Compare(Diff& d, const std::string& f, const trajectory_msgs_msg_dds__JointTrajectory_& c,
                    const trajectory_msgs::msg::JointTrajectory& x) {
  Compare(d, f + "header", c.header, x.header());
  d.Strings(f + "joint_names", c.joint_names, x.joint_names());
  if (!d.Length(f + "points", c.points, x.points())) return;
  for (uint32_t i = 0; i < c.points._length; ++i) {
    const auto& cp = c.points._buffer[i];
    const auto& xp = x.points()[i];
    const std::string p = f + "points[" + std::to_string(i) + "]";
    d.Values(p + ".positions", cp.positions, xp.positions());
    d.Values(p + ".velocities", cp.velocities, xp.velocities());
    d.Values(p + ".accelerations", cp.accelerations, xp.accelerations());
    d.Values(p + ".effort", cp.effort, xp.effort());
    Compare(d, p + ".time_from_start", cp.time_from_start, xp.time_from_start());
  }
}
inline void Compare(Diff& d, const std::string& f, const behact_msgs_msg_dds__SuctionCommand_& c,
                    const behact_msgs::msg::SuctionCommand& x) {
  Compare(d, f + "header", c.header, x.header());
  d.Eq(f + "on", c.on, x.on());
}
inline void Compare(Diff& d, const std::string& f, const behact_msgs_msg_dds__SuctionState_& c,
                    const behact_msgs::msg::SuctionState& x) {
  Compare(d, f + "header", c.header, x.header());
  d.Eq(f + "on", c.on, x.on());
  d.Eq(f + "holding", c.holding, x.holding());
  d.Str(f + "held_object", c.held_object, x.held_object());
}

/// "" when the two samples are equal in every field, else the differing fields.
template <class C, class F>
std::string DiffOf(const C& cyclone, const F& fastdds) {
  Diff d;
  Compare(d, "", cyclone, fastdds);
  return d.str();
}

/// Waits (bounded, on a waitset) until `entity`'s matched count reaches `n`; `status` is
/// DDS_PUBLICATION_MATCHED_STATUS for a writer, DDS_SUBSCRIPTION_MATCHED_STATUS for a reader.
inline bool CycloneWaitForMatch(dds_entity_t entity, uint32_t status, uint32_t n, std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  const dds_entity_t ws = dds_create_waitset(dds_get_participant(entity));
  dds_set_status_mask(entity, status);
  dds_waitset_attach(ws, entity, entity);
  bool ok = false;
  for (;;) {
    uint32_t count = 0;
    if (status == DDS_PUBLICATION_MATCHED_STATUS) {
      dds_publication_matched_status_t s;
      if (dds_get_publication_matched_status(entity, &s) >= 0) count = s.current_count;
    } else {
      dds_subscription_matched_status_t s;
      if (dds_get_subscription_matched_status(entity, &s) >= 0) count = s.current_count;
    }
    if (count >= n) {
      ok = true;
      break;
    }
    const auto left = until - std::chrono::steady_clock::now();
    if (left <= std::chrono::steady_clock::duration::zero()) break;
    dds_waitset_wait(ws, nullptr, 0, std::chrono::duration_cast<std::chrono::nanoseconds>(left).count());
  }
  dds_delete(ws);
  return ok;
}

/// A Cyclone topic endpoint on one participant, deleted with it.
struct CycloneEndpoint {
  dds::Entity topic, entity;
};

/// A Cyclone reader or writer of `desc` on `topic` with `qos` (taken).
inline StatusOr<CycloneEndpoint> CycloneCreate(dds_entity_t participant, const dds_topic_descriptor_t* desc,
                                               const std::string& topic, dds_qos_t* qos, bool writer) {
  CycloneEndpoint e;
  e.topic = dds::Entity(dds_create_topic(participant, desc, topic.c_str(), nullptr, nullptr));
  if (!e.topic) {
    dds_delete_qos(qos);
    return UnavailableError("dds_create_topic " + topic);
  }
  const dds_entity_t x = writer ? dds_create_writer(participant, e.topic.get(), qos, nullptr)
                                : dds_create_reader(participant, e.topic.get(), qos, nullptr);
  dds_delete_qos(qos);
  if (x < 0) return dds::FromDdsReturn(x, (writer ? "dds_create_writer " : "dds_create_reader ") + topic);
  e.entity = dds::Entity(x);
  return e;
}

/// Takes samples from a Cyclone reader, each lent to `visit` (as a C), until `visit` returns
/// true (then true) or `timeout` passes (false). Waits on a waitset, not by sleeping.
template <class C>
bool CycloneTakeUntil(dds_entity_t reader, const std::function<bool(const C&)>& visit,
                      std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  const dds_entity_t ws = dds_create_waitset(dds_get_participant(reader));
  const dds_entity_t rc = dds_create_readcondition(reader, DDS_ANY_STATE);
  dds_waitset_attach(ws, rc, rc);
  bool done = false;
  while (!done) {
    void* samples[8] = {nullptr};
    dds_sample_info_t infos[8];
    const int n = dds_take(reader, samples, infos, 8, 8);
    for (int i = 0; i < n && !done; ++i) {
      if (infos[i].valid_data) done = visit(*static_cast<const C*>(samples[i]));
    }
    if (n > 0) dds_return_loan(reader, samples, n);
    if (done || n > 0) continue;
    const auto left = until - std::chrono::steady_clock::now();
    if (left <= std::chrono::steady_clock::duration::zero()) break;
    dds_waitset_wait(ws, nullptr, 0, std::chrono::duration_cast<std::chrono::nanoseconds>(left).count());
  }
  dds_delete(rc);
  dds_delete(ws);
  return done;
}

}  // namespace behact::interop::testing
