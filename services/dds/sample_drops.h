#pragma once
/// Counts the DDS samples an endpoint refuses (an image it cannot decode, a trajectory for
/// other joints), per topic and reason, and logs each refusal as a warning
/// `<component>.sample_dropped topic=... reason=... detail="..."`: the first one of each topic
/// and reason at once, then at most one line per topic and reason every `log_period` (the line
/// carries how many were dropped since the last). Thread-safe; cheap enough to call from a
/// Cyclone listener.

#include <chrono>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace behact::dds {

struct SampleDropCount {
  std::string topic;   ///< the DDS topic ("rt/camera/front/color/image_raw")
  std::string reason;  ///< a short label ("unsupported_encoding", "size_mismatch", ...)
  uint64_t count = 0;
  std::string last_detail;  ///< the newest refusal's sentence
};

class SampleDrops {
 public:
  /// `component` names the log event's source ("bridge", "sim").
  explicit SampleDrops(std::string component, std::chrono::milliseconds log_period = std::chrono::seconds(5));

  /// Counts one refused sample on `topic` and logs it (rate-limited per topic).
  void Count(const std::string& topic, const std::string& reason, const std::string& detail);
  /// Every (topic, reason) counted so far, in topic then reason order.
  std::vector<SampleDropCount> Counts() const;
  /// The count of one (topic, reason); 0 when never counted.
  uint64_t Get(const std::string& topic, const std::string& reason) const;

 private:
  struct TopicLog {
    std::chrono::steady_clock::time_point last{};
    uint64_t since_last = 0;
    bool logged = false;
  };
  const std::string event_;
  const std::chrono::milliseconds log_period_;
  mutable std::mutex mu_;  // guards the maps
  std::map<std::pair<std::string, std::string>, SampleDropCount> counts_;
  std::map<std::pair<std::string, std::string>, TopicLog> logs_;
};

}  // namespace behact::dds
