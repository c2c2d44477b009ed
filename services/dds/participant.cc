#include "services/dds/participant.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <set>
#include <string_view>

namespace behact::dds {

namespace {

SampleDrops& Malformed() {
  static SampleDrops* drops = new SampleDrops("dds");
  return *drops;
}

// Cyclone's log lines, printed as its default sink does; "deserialization <type> failed ..." lines
// (a sample whose CDR does not fit the reader's type, dropped by Cyclone) are also counted.
void LogSink(void*, const dds_log_data_t* data) {
  // As Cyclone's default sink: the header, the message and its newline (message[size]).
  std::fwrite(data->message - data->hdrsize, 1, data->hdrsize + data->size + 1, stderr);
  std::fflush(stderr);
  const std::string_view message(data->message, data->size);
  constexpr std::string_view kPrefix = "deserialization ";
  const size_t at = message.find(kPrefix);
  if (at == std::string_view::npos || message.find(" failed", at) == std::string_view::npos) return;
  const size_t type_begin = at + kPrefix.size();
  const size_t type_end = message.find(' ', type_begin);
  std::string detail(message);
  while (!detail.empty() && (detail.back() == '\n' || detail.back() == ' ')) detail.pop_back();
  Malformed().Count("type:" + std::string(message.substr(type_begin, type_end - type_begin)), "malformed_cdr", detail);
}

}  // namespace

const SampleDrops& MalformedSamples() { return Malformed(); }

std::string LoopbackConfigXml() {
  return "<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>"
         "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
         "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers>"
         "</Discovery></Domain></CycloneDDS>";
}

void Entity::Reset() {
  if (e_ > 0) dds_delete(e_);
  e_ = 0;
}

Status FromDdsReturn(dds_return_t rc, const std::string& what) {
  if (rc >= 0) return Status::Ok();
  return UnavailableError(what + ": " + dds_strretcode(rc));
}

StatusOr<Entity> CreateParticipant(uint32_t domain_id) {
  if (domain_id > 232) return InvalidArgumentError("DDS domain id must be in 0..232, got " + std::to_string(domain_id));
  static std::once_flag sink_once;
  std::call_once(sink_once, [] { dds_set_log_sink(LogSink, nullptr); });
  const char* uri = std::getenv("CYCLONEDDS_URI");
  if (!uri || !*uri) {
    // A domain can be configured once per process; later participants reuse it.
    static std::mutex mu;
    static std::set<uint32_t>* configured = new std::set<uint32_t>();
    std::lock_guard<std::mutex> lock(mu);
    if (!configured->count(domain_id)) {
      const dds_entity_t domain = dds_create_domain(domain_id, LoopbackConfigXml().c_str());
      if (domain < 0 && domain != DDS_RETCODE_PRECONDITION_NOT_MET) {
        return FromDdsReturn(domain, "dds_create_domain " + std::to_string(domain_id));
      }
      configured->insert(domain_id);
    }
  }
  const dds_entity_t pp = dds_create_participant(domain_id, nullptr, nullptr);
  if (pp < 0) return FromDdsReturn(pp, "dds_create_participant");
  return Entity(pp);
}

dds_qos_t* CreateCommandQos(int depth) {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, depth);
  return qos;
}

dds_qos_t* CreateStateQos(int depth) {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, depth);
  return qos;
}

builtin_interfaces_msg_dds__Time_ ToRosTime(int64_t ns) {
  builtin_interfaces_msg_dds__Time_ t;
  t.sec = static_cast<int32_t>(ns / 1000000000);
  t.nanosec = static_cast<uint32_t>(ns % 1000000000);
  return t;
}

int64_t FromRosTime(const builtin_interfaces_msg_dds__Time_& t) { return int64_t{t.sec} * 1000000000 + t.nanosec; }

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace behact::dds
