#pragma once
/// The Prometheus text exposition format (version 0.0.4): the one writer of the services'
/// /metrics text. Counters with one label, fixed-bucket histograms, single values, and the
/// HELP/TYPE header. Thread-safe.

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace behact::prometheus {

/// Appends "# HELP name help" and "# TYPE name type" (type: counter, gauge, histogram).
void AppendHeader(const std::string& name, const std::string& help, const char* type, std::string* out);

/// Appends the header and one unlabelled sample (type: counter or gauge).
void AppendValue(const std::string& name, const std::string& help, const char* type, double value, std::string* out);

/// Appends one sample with labels: `name{k1="v1",k2="v2"} value`, the values escaped. For
/// counters kept elsewhere (another process's counts mirrored here), after AppendHeader.
void AppendSample(const std::string& name, const std::vector<std::pair<std::string, std::string>>& labels, double value,
                  std::string* out);

/// A counter with one label ("code", "service"), one sample per label value seen; the values in
/// `always` are rendered even at 0, so that a dashboard's series exist from the start.
class CounterFamily {
 public:
  explicit CounterFamily(std::string label, std::vector<std::string> always = {});
  void Increment(const std::string& label_value, uint64_t by = 1);
  uint64_t Get(const std::string& label_value) const;
  /// Appends the header and the samples of `name`, in label-value order.
  void Render(const std::string& name, const std::string& help, std::string* out) const;

 private:
  const std::string label_;
  mutable std::mutex mu_;
  std::map<std::string, uint64_t> counts_;
};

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
