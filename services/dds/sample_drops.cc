#include "services/dds/sample_drops.h"

#include "services/common/log.h"

namespace behact::dds {

SampleDrops::SampleDrops(std::string component, std::chrono::milliseconds log_period)
    : event_(std::move(component) + ".sample_dropped"), log_period_(log_period) {}

void SampleDrops::Count(const std::string& topic, const std::string& reason, const std::string& detail) {
  const auto now = std::chrono::steady_clock::now();
  uint64_t dropped = 0, total = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    SampleDropCount& c = counts_[{topic, reason}];
    if (c.count == 0) {
      c.topic = topic;
      c.reason = reason;
    }
    ++c.count;
    c.last_detail = detail;
    total = c.count;
    TopicLog& l = logs_[{topic, reason}];
    ++l.since_last;
    if (l.logged && now - l.last < log_period_) return;
    l.logged = true;
    l.last = now;
    dropped = l.since_last;
    l.since_last = 0;
  }
  log::Warn(event_, {{"topic", topic},
                     {"reason", reason},
                     {"detail", detail},
                     {"dropped_since_last_line", dropped},
                     {"total", total}});
}

std::vector<SampleDropCount> SampleDrops::Counts() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<SampleDropCount> out;
  for (const auto& [key, c] : counts_) out.push_back(c);
  return out;
}

uint64_t SampleDrops::Get(const std::string& topic, const std::string& reason) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = counts_.find({topic, reason});
  return it == counts_.end() ? 0 : it->second.count;
}

}  // namespace behact::dds
