#pragma once
/// eProsima Fast DDS participants that discover BehAct's loopback-only Cyclone participants
/// (services/dds/participant.h), with typed readers and writers over the fastddsgen types of
/// interop/idl. The discovery settings are those a ROS 2 node on rmw_fastrtps needs to talk
/// to our bridge and simulator (interop/README.md): UDPv4 on 127.0.0.1 only, no multicast,
/// unicast discovery with the initial peer 127.0.0.1 over the participant indices Cyclone uses.
///
/// Ownership: readers and writers point into their Participant, which must outlive them.
/// Thread safety: Write, Samples, WaitFor and the match queries may be called from any thread;
/// reader callbacks run on Fast DDS's receive threads.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "services/common/status.h"

namespace behact::interop {

/// Cyclone's LoopbackConfigXml lets participant indices go up to this (MaxAutoParticipantIndex);
/// the Fast DDS participant sends its discovery to every one of them.
inline constexpr uint32_t kCycloneMaxParticipantIndex = 32;

/// The participant QoS that discovers our Cyclone configuration: only a UDPv4 transport
/// restricted to 127.0.0.1 (no shared memory, no multicast), metatraffic and user unicast
/// locators on 127.0.0.1, and the initial peer 127.0.0.1 tried at the ports of participant
/// indices 0..kCycloneMaxParticipantIndex.
eprosima::fastdds::dds::DomainParticipantQos LoopbackParticipantQos(const std::string& name);

/// QoS of one endpoint, in ROS 2's terms.
struct EndpointQos {
  bool reliable = true;
  bool transient_local = false;
  int depth = 10;  ///< keep-last history depth
};
/// ROS 2's defaults for commands (reliable keep-last 10) and our state topics (best effort
/// keep-last 5, proto/dds/topics.h).
inline EndpointQos CommandQos() { return {true, false, 10}; }
inline EndpointQos StateQos() { return {false, false, 5}; }
/// tf_static: reliable, transient-local (latched).
inline EndpointQos LatchedQos(int depth = 1) { return {true, true, depth}; }

class Participant {
 public:
  /// A participant on `domain_id` (0..232) with LoopbackParticipantQos. UNAVAILABLE when Fast DDS
  /// refuses (it logs why).
  static StatusOr<std::unique_ptr<Participant>> Create(uint32_t domain_id, const std::string& name);
  /// A participant with the QoS of `profile` in the Fast DDS XML file `xml_path` (what a ROS 2
  /// node on rmw_fastrtps reads from FASTRTPS_DEFAULT_PROFILES_FILE). NOT_FOUND when the file
  /// or the profile cannot be loaded.
  static StatusOr<std::unique_ptr<Participant>> CreateFromProfile(uint32_t domain_id, const std::string& xml_path,
                                                                  const std::string& profile);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  /// The topic `name` of the type registered by PubSubType (ROS 2's pkg::msg::dds_::Name_),
  /// created on first use.
  template <class PubSubType>
  StatusOr<eprosima::fastdds::dds::Topic*> GetTopic(const std::string& name) {
    return GetTopic(name, eprosima::fastdds::dds::TypeSupport(new PubSubType()));
  }

  eprosima::fastdds::dds::DomainParticipant* get() const { return participant_; }
  eprosima::fastdds::dds::Publisher* publisher() const { return publisher_; }
  eprosima::fastdds::dds::Subscriber* subscriber() const { return subscriber_; }

 private:
  Participant() = default;
  static StatusOr<std::unique_ptr<Participant>> Create(uint32_t domain_id,
                                                       const eprosima::fastdds::dds::DomainParticipantQos& qos);
  StatusOr<eprosima::fastdds::dds::Topic*> GetTopic(const std::string& name, eprosima::fastdds::dds::TypeSupport type);

  eprosima::fastdds::dds::DomainParticipant* participant_ = nullptr;
  eprosima::fastdds::dds::Publisher* publisher_ = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber_ = nullptr;
  std::mutex mu_;  // guards topics_
  std::map<std::string, eprosima::fastdds::dds::Topic*> topics_;
};

/// The DataWriter QoS for `qos`.
eprosima::fastdds::dds::DataWriterQos WriterQos(const EndpointQos& qos);
/// The DataReader QoS for `qos`.
eprosima::fastdds::dds::DataReaderQos ReaderQos(const EndpointQos& qos);

/// Counts matched remote endpoints and lets callers wait for them.
class MatchCounter {
 public:
  void Set(int32_t n);
  int32_t count() const;
  /// Waits until at least `n` endpoints match; false after `timeout`.
  bool WaitFor(int32_t n, std::chrono::milliseconds timeout) const;

 private:
  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  int32_t count_ = 0;
};

/// A typed DataWriter. T is the fastddsgen class, PubSubType its TopicDataType.
template <class T, class PubSubType>
class Writer {
 public:
  static StatusOr<std::unique_ptr<Writer>> Create(Participant* participant, const std::string& topic,
                                                  const EndpointQos& qos) {
    BEHACT_ASSIGN_OR_RETURN(eprosima::fastdds::dds::Topic * t, participant->GetTopic<PubSubType>(topic));
    std::unique_ptr<Writer> w(new Writer(participant));
    w->writer_ = participant->publisher()->create_datawriter(t, WriterQos(qos), &w->listener_);
    if (!w->writer_) return UnavailableError("Fast DDS create_datawriter " + topic + " failed");
    return w;
  }
  ~Writer() {
    if (!writer_) return;
    writer_->set_listener(nullptr);
    participant_->publisher()->delete_datawriter(writer_);
  }

  /// Publishes `sample`; UNAVAILABLE when Fast DDS refuses (e.g. serialization failed).
  Status Write(const T& sample) {
    if (!writer_->write(const_cast<T*>(&sample))) return UnavailableError("Fast DDS write failed");
    return Status::Ok();
  }
  const MatchCounter& matched() const { return listener_.matched; }

 private:
  struct Listener : eprosima::fastdds::dds::DataWriterListener {
    void on_publication_matched(eprosima::fastdds::dds::DataWriter*,
                                const eprosima::fastdds::dds::PublicationMatchedStatus& s) override {
      matched.Set(s.current_count);
    }
    MatchCounter matched;
  };
  explicit Writer(Participant* p) : participant_(p) {}
  Participant* participant_;
  Listener listener_;
  eprosima::fastdds::dds::DataWriter* writer_ = nullptr;
};

/// A typed DataReader that keeps the newest `keep` samples and calls `on_sample` (on Fast DDS's
/// receive thread) for each valid one.
template <class T, class PubSubType>
class Reader {
 public:
  using Callback = std::function<void(const T&)>;
  static StatusOr<std::unique_ptr<Reader>> Create(Participant* participant, const std::string& topic,
                                                  const EndpointQos& qos, Callback on_sample = nullptr,
                                                  size_t keep = 64) {
    BEHACT_ASSIGN_OR_RETURN(eprosima::fastdds::dds::Topic * t, participant->GetTopic<PubSubType>(topic));
    std::unique_ptr<Reader> r(new Reader(participant, std::move(on_sample), keep));
    r->reader_ = participant->subscriber()->create_datareader(t, ReaderQos(qos), &r->listener_);
    if (!r->reader_) return UnavailableError("Fast DDS create_datareader " + topic + " failed");
    return r;
  }
  ~Reader() {
    if (!reader_) return;
    reader_->set_listener(nullptr);
    participant_->subscriber()->delete_datareader(reader_);
  }

  /// Waits (bounded) for a kept sample for which `match` is true and returns a copy of the
  /// newest such; nullopt after `timeout`.
  std::optional<T> WaitFor(const std::function<bool(const T&)>& match, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(listener_.mu);
    std::optional<T> found;
    listener_.cv.wait_for(lock, timeout, [&] {
      for (auto it = listener_.samples.rbegin(); it != listener_.samples.rend(); ++it) {
        if (match(*it)) {
          found = *it;
          return true;
        }
      }
      return false;
    });
    return found;
  }
  /// The kept samples, oldest first.
  std::vector<T> Samples() const {
    std::lock_guard<std::mutex> lock(listener_.mu);
    return {listener_.samples.begin(), listener_.samples.end()};
  }
  /// Valid samples received so far.
  uint64_t received() const {
    std::lock_guard<std::mutex> lock(listener_.mu);
    return listener_.received;
  }
  const MatchCounter& matched() const { return listener_.matched; }

 private:
  struct Listener : eprosima::fastdds::dds::DataReaderListener {
    void on_data_available(eprosima::fastdds::dds::DataReader* reader) override {
      T sample;
      eprosima::fastdds::dds::SampleInfo info;
      while (reader->take_next_sample(&sample, &info) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
        if (!info.valid_data) continue;
        if (on_sample) on_sample(sample);
        {
          std::lock_guard<std::mutex> lock(mu);
          ++received;
          samples.push_back(sample);
          while (samples.size() > keep) samples.pop_front();
        }
        cv.notify_all();
      }
    }
    void on_subscription_matched(eprosima::fastdds::dds::DataReader*,
                                 const eprosima::fastdds::dds::SubscriptionMatchedStatus& s) override {
      matched.Set(s.current_count);
    }
    Callback on_sample;
    size_t keep = 64;
    mutable std::mutex mu;  // guards samples and received
    std::condition_variable cv;
    std::deque<T> samples;
    uint64_t received = 0;
    MatchCounter matched;
  };
  Reader(Participant* p, Callback cb, size_t keep) : participant_(p) {
    listener_.on_sample = std::move(cb);
    listener_.keep = std::max<size_t>(1, keep);
  }
  Participant* participant_;
  Listener listener_;
  eprosima::fastdds::dds::DataReader* reader_ = nullptr;
};

}  // namespace behact::interop
