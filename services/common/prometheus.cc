#include "services/common/prometheus.h"

#include <cstdio>

namespace behact::prometheus {
namespace {

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

std::string Escaped(const std::string& value) {
  std::string escaped;
  for (char c : value) {
    if (c == '\\' || c == '"') escaped += '\\';
    if (c == '\n') {
      escaped += "\\n";
      continue;
    }
    escaped += c;
  }
  return escaped;
}

}  // namespace

void AppendSample(const std::string& name, const std::vector<std::pair<std::string, std::string>>& labels, double value,
                  std::string* out) {
  *out += name;
  for (size_t i = 0; i < labels.size(); ++i) {
    *out += (i ? "," : "{") + labels[i].first + "=\"" + Escaped(labels[i].second) + "\"";
  }
  *out += (labels.empty() ? " " : "} ") + Num(value) + "\n";
}

void AppendHeader(const std::string& name, const std::string& help, const char* type, std::string* out) {
  *out += "# HELP " + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
}

void AppendValue(const std::string& name, const std::string& help, const char* type, double value, std::string* out) {
  AppendHeader(name, help, type, out);
  *out += name + " " + Num(value) + "\n";
}

CounterFamily::CounterFamily(std::string label, std::vector<std::string> always) : label_(std::move(label)) {
  for (std::string& v : always) counts_.emplace(std::move(v), 0);
}

void CounterFamily::Increment(const std::string& label_value, uint64_t by) {
  std::lock_guard<std::mutex> lock(mu_);
  counts_[label_value] += by;
}

uint64_t CounterFamily::Get(const std::string& label_value) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = counts_.find(label_value);
  return it == counts_.end() ? 0 : it->second;
}

void CounterFamily::Render(const std::string& name, const std::string& help, std::string* out) const {
  AppendHeader(name, help, "counter", out);
  std::lock_guard<std::mutex> lock(mu_);
  for (const auto& [value, n] : counts_)
    *out += name + "{" + label_ + "=\"" + Escaped(value) + "\"} " + std::to_string(n) + "\n";
}

Histogram::Histogram(std::vector<double> upper_bounds)
    : bounds_(std::move(upper_bounds)), counts_(bounds_.size() + 1, 0) {}

void Histogram::Observe(double v) {
  std::lock_guard<std::mutex> lock(mu_);
  size_t i = 0;
  while (i < bounds_.size() && v > bounds_[i]) ++i;
  ++counts_[i];
  sum_ += v;
  ++count_;
}

void Histogram::Render(const std::string& name, const std::string& help, std::string* out) const {
  std::lock_guard<std::mutex> lock(mu_);
  AppendHeader(name, help, "histogram", out);
  uint64_t cumulative = 0;
  for (size_t i = 0; i < bounds_.size(); ++i) {
    cumulative += counts_[i];
    *out += name + "_bucket{le=\"" + Num(bounds_[i]) + "\"} " + std::to_string(cumulative) + "\n";
  }
  cumulative += counts_[bounds_.size()];
  *out += name + "_bucket{le=\"+Inf\"} " + std::to_string(cumulative) + "\n";
  *out += name + "_sum " + Num(sum_) + "\n" + name + "_count " + std::to_string(count_) + "\n";
}

}  // namespace behact::prometheus
