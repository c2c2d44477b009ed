#pragma once
/// Structured logging: one line per event, `event key=value ...` as text or as JSON
/// lines, to stderr. Thread-safe. Backed by spdlog, whose headers stay in log.cc.

#include <cstdint>
#include <initializer_list>
#include <string>
#include <string_view>

#include "services/common/status.h"

namespace behact::log {

enum class Level { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3 };

/// One key=value pair of a log line.
struct Field {
  Field(std::string_view k, std::string_view v) : key(k), value(v), quoted(true) {}
  Field(std::string_view k, const char* v) : key(k), value(v), quoted(true) {}
  Field(std::string_view k, const std::string& v) : key(k), value(v), quoted(true) {}
  Field(std::string_view k, double v);
  Field(std::string_view k, int64_t v) : key(k), value(std::to_string(v)), quoted(false) {}
  Field(std::string_view k, int v) : key(k), value(std::to_string(v)), quoted(false) {}
  Field(std::string_view k, uint64_t v) : key(k), value(std::to_string(v)), quoted(false) {}
  Field(std::string_view k, bool v) : key(k), value(v ? "true" : "false"), quoted(false) {}
  std::string_view key;
  std::string value;
  bool quoted;
};

/// Sets the service name stamped on every line, the minimum level and the format.
/// `level` is one of debug, info, warn, error; `format` is text or json.
Status Init(std::string_view service, std::string_view level = "info", std::string_view format = "text");

void Write(Level level, std::string_view event, std::initializer_list<Field> fields);
inline void Debug(std::string_view e, std::initializer_list<Field> f = {}) { Write(Level::kDebug, e, f); }
inline void Info(std::string_view e, std::initializer_list<Field> f = {}) { Write(Level::kInfo, e, f); }
inline void Warn(std::string_view e, std::initializer_list<Field> f = {}) { Write(Level::kWarn, e, f); }
inline void Error(std::string_view e, std::initializer_list<Field> f = {}) { Write(Level::kError, e, f); }

}  // namespace behact::log
