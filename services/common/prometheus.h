#pragma once
/// Pieces of the Prometheus text exposition format (version 0.0.4) that the services' /metrics
/// endpoints share: a fixed-bucket histogram and the HELP/TYPE header. Thread-safe.

#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

namespace behact::prometheus {

/// Appends "# HELP name help" and "# TYPE name type" (type: counter, gauge, histogram).
void AppendHeader(const std::string& name, const std::string& help, const char* type, std::string* out);

/// A histogram over fixed upper bounds (ascending; +Inf is implied), exported cumulatively.
class Histogram {
 public:
  explicit Histogram(std::vector<double> upper_bounds);
  void Observe(double v);
  /// Appends the header and the `_bucket`, `_sum` and `_count` lines of `name`.
  void Render(const std::string& name, const std::string& help, std::string* out) const;

 private:
  const std::vector<double> bounds_;
  mutable std::mutex mu_;
  std::vector<uint64_t> counts_;  // per bucket, the last one for +Inf; not cumulative
  uint64_t count_ = 0;
  double sum_ = 0;
};

}  // namespace behact::prometheus
