#include "interop/fastdds_participant.h"

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>

namespace behact::interop {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;

namespace {

Locator_t Loopback() {
  Locator_t l;
  l.kind = LOCATOR_KIND_UDPv4;
  IPLocator::setIPv4(l, 127, 0, 0, 1);
  l.port = 0;  // 0: the RTPS well-known port of this participant (or, for a peer, of index 0)
  return l;
}

}  // namespace

dds::DomainParticipantQos LoopbackParticipantQos(const std::string& name) {
  dds::DomainParticipantQos q;
  q.name(name);
  // Only UDPv4 on the loopback interface: Cyclone speaks neither Fast DDS's shared memory nor,
  // in our configuration, multicast.
  q.transport().use_builtin_transports = false;
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  udp->interfaceWhiteList.push_back("127.0.0.1");
  // An initial peer without a port is tried at the discovery ports of participant indices
  // 0..maxInitialPeersRange-1; Cyclone's automatic indices go up to kCycloneMaxParticipantIndex.
  udp->maxInitialPeersRange = kCycloneMaxParticipantIndex + 1;
  q.transport().user_transports.push_back(udp);
  auto& builtin = q.wire_protocol().builtin;
  builtin.initialPeersList.push_back(Loopback());
  // Giving unicast metatraffic locators (and no multicast ones) keeps Fast DDS from adding its
  // default multicast discovery locator.
  builtin.metatrafficUnicastLocatorList.push_back(Loopback());
  q.wire_protocol().default_unicast_locator_list.push_back(Loopback());
  return q;
}

StatusOr<std::unique_ptr<Participant>> Participant::Create(uint32_t domain_id, const std::string& name) {
  return Create(domain_id, LoopbackParticipantQos(name));
}

StatusOr<std::unique_ptr<Participant>> Participant::CreateFromProfile(uint32_t domain_id, const std::string& xml_path,
                                                                      const std::string& profile) {
  auto* factory = dds::DomainParticipantFactory::get_instance();
  if (factory->load_XML_profiles_file(xml_path) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
    return NotFoundError("Fast DDS could not load the XML profiles " + xml_path);
  }
  dds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(profile, qos) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
    return NotFoundError("no participant profile '" + profile + "' in " + xml_path);
  }
  return Create(domain_id, qos);
}

StatusOr<std::unique_ptr<Participant>> Participant::Create(uint32_t domain_id, const dds::DomainParticipantQos& qos) {
  if (domain_id > 232) return InvalidArgumentError("DDS domain id must be in 0..232, got " + std::to_string(domain_id));
  std::unique_ptr<Participant> p(new Participant());
  p->participant_ = dds::DomainParticipantFactory::get_instance()->create_participant(domain_id, qos);
  if (!p->participant_) return UnavailableError("Fast DDS create_participant on domain " + std::to_string(domain_id));
  p->publisher_ = p->participant_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  p->subscriber_ = p->participant_->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  if (!p->publisher_ || !p->subscriber_) return UnavailableError("Fast DDS create_publisher/subscriber failed");
  return p;
}

Participant::~Participant() {
  if (!participant_) return;
  participant_->delete_contained_entities();
  dds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
}

StatusOr<dds::Topic*> Participant::GetTopic(const std::string& name, dds::TypeSupport type) {
  std::lock_guard<std::mutex> lock(mu_);
  if (auto it = topics_.find(name); it != topics_.end()) return it->second;
  // Registering an already registered type name is accepted (RETCODE_OK).
  if (type.register_type(participant_) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
    return UnavailableError("Fast DDS register_type " + type.get_type_name());
  }
  dds::Topic* t = participant_->create_topic(name, type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
  if (!t) return UnavailableError("Fast DDS create_topic " + name);
  topics_[name] = t;
  return t;
}

namespace {

// Reliability, durability and keep-last depth on a DataWriterQos or DataReaderQos.
template <class Q>
Q WithEndpointQos(Q q, const EndpointQos& qos) {
  q.reliability().kind = qos.reliable ? dds::RELIABLE_RELIABILITY_QOS : dds::BEST_EFFORT_RELIABILITY_QOS;
  q.durability().kind = qos.transient_local ? dds::TRANSIENT_LOCAL_DURABILITY_QOS : dds::VOLATILE_DURABILITY_QOS;
  q.history().kind = dds::KEEP_LAST_HISTORY_QOS;
  q.history().depth = qos.depth;
  return q;
}

}  // namespace

dds::DataWriterQos WriterQos(const EndpointQos& qos) { return WithEndpointQos(dds::DATAWRITER_QOS_DEFAULT, qos); }

dds::DataReaderQos ReaderQos(const EndpointQos& qos) { return WithEndpointQos(dds::DATAREADER_QOS_DEFAULT, qos); }

void MatchCounter::Set(int32_t n) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    count_ = n;
  }
  cv_.notify_all();
}

int32_t MatchCounter::count() const {
  std::lock_guard<std::mutex> lock(mu_);
  return count_;
}

bool MatchCounter::WaitFor(int32_t n, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_for(lock, timeout, [&] { return count_ >= n; });
}

}  // namespace behact::interop
