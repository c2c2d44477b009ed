#pragma once
/// Cyclone DDS participants for BehAct: loopback-only by default (unicast discovery on
/// 127.0.0.1, as ROS 2's rmw does for localhost), ROS 2 time stamps, and RAII for entities.

#include <cstdint>
#include <string>

#include <dds/dds.h>

#include "builtin_interfaces.h"
#include "services/common/status.h"
#include "services/dds/sample_drops.h"

namespace behact::dds {

/// The Cyclone XML used when CYCLONEDDS_URI is not set: loopback interface, no multicast,
/// unicast discovery with automatic participant indices.
std::string LoopbackConfigXml();

/// Owns a DDS entity (participant, topic, reader, writer, waitset); deletes it on destruction.
class Entity {
 public:
  Entity() = default;
  explicit Entity(dds_entity_t e) : e_(e) {}
  Entity(Entity&& o) noexcept : e_(o.e_) { o.e_ = 0; }
  Entity& operator=(Entity&& o) noexcept {
    if (this != &o) {
      Reset();
      e_ = o.e_;
      o.e_ = 0;
    }
    return *this;
  }
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;
  ~Entity() { Reset(); }

  dds_entity_t get() const { return e_; }
  explicit operator bool() const { return e_ > 0; }
  void Reset();

 private:
  dds_entity_t e_ = 0;
};

/// A participant on `domain_id` (0..232). Unless CYCLONEDDS_URI is set, the domain is
/// configured with LoopbackConfigXml(). UNAVAILABLE when Cyclone refuses.
StatusOr<Entity> CreateParticipant(uint32_t domain_id);

/// Samples Cyclone dropped because their CDR did not deserialise into the reader's type (truncated
/// or malformed payloads), counted per type as topic "type:<DDS type name>", reason "malformed_cdr".
/// Cyclone drops these before any of our code runs and says so only in its log, so the process's
/// first participant installs a Cyclone log sink that keeps printing every message to stderr, as
/// Cyclone's own sink does, and counts these. Process-wide.
const SampleDrops& MalformedSamples();

/// Converts a negative Cyclone return code into a Status naming `what`.
Status FromDdsReturn(dds_return_t rc, const std::string& what);

/// QoS habits: commands reliable keep-last `depth`; states and images best-effort keep-last 5.
dds_qos_t* CreateCommandQos(int depth);
dds_qos_t* CreateStateQos(int depth);

builtin_interfaces_msg_dds__Time_ ToRosTime(int64_t ns);
int64_t FromRosTime(const builtin_interfaces_msg_dds__Time_& t);
/// Nanoseconds on the system clock (what ROS 2 stamps headers with).
int64_t NowNs();

}  // namespace behact::dds
