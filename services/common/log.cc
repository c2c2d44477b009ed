#include "services/common/log.h"

#include <atomic>
#include <cstdio>
#include <mutex>

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

namespace behact::log {
namespace {

struct LoggerState {
  std::mutex mu;
  std::shared_ptr<spdlog::logger> logger;  // shared with spdlog's registry-free API
  std::string service = "behact";
  bool json = false;
};

LoggerState& State() {
  static LoggerState* state = new LoggerState();  // never destroyed: safe at exit
  return *state;
}

std::atomic<int> g_min_level{static_cast<int>(Level::kInfo)};

spdlog::logger& Logger() {
  LoggerState& s = State();
  std::lock_guard<std::mutex> lock(s.mu);
  if (!s.logger) {
    s.logger = std::make_shared<spdlog::logger>("behact", std::make_shared<spdlog::sinks::stderr_sink_mt>());
    s.logger->set_pattern("%Y-%m-%dT%H:%M:%S.%eZ %l %v", spdlog::pattern_time_type::utc);
    s.logger->set_level(spdlog::level::trace);
  }
  return *s.logger;
}

constexpr std::string_view LevelName(Level l) {
  switch (l) {
    case Level::kDebug:
      return "debug";
    case Level::kInfo:
      return "info";
    case Level::kWarn:
      return "warn";
    case Level::kError:
      return "error";
  }
  return "info";
}

bool NeedsQuotes(std::string_view v) {
  if (v.empty()) return true;
  for (char c : v) {
    if (c == ' ' || c == '"' || c == '=' || c == '\n' || c == '\t') return true;
  }
  return false;
}

}  // namespace

Field::Field(std::string_view k, double v) : key(k), quoted(false) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  value = buf;
}

Status Init(std::string_view service, std::string_view level, std::string_view format) {
  Level l;
  if (level == "debug")
    l = Level::kDebug;
  else if (level == "info")
    l = Level::kInfo;
  else if (level == "warn")
    l = Level::kWarn;
  else if (level == "error")
    l = Level::kError;
  else
    return InvalidArgumentError("log level must be debug, info, warn or error, got '" + std::string(level) + "'");
  if (format != "text" && format != "json") {
    return InvalidArgumentError("log format must be text or json, got '" + std::string(format) + "'");
  }
  spdlog::logger& logger = Logger();
  {
    LoggerState& s = State();
    std::lock_guard<std::mutex> lock(s.mu);
    s.service = std::string(service);
    s.json = format == "json";
  }
  logger.set_pattern(format == "json" ? "%v" : "%Y-%m-%dT%H:%M:%S.%eZ %l %v", spdlog::pattern_time_type::utc);
  g_min_level = static_cast<int>(l);
  return Status::Ok();
}

void Write(Level level, std::string_view event, std::initializer_list<Field> fields) {
  if (static_cast<int>(level) < g_min_level.load(std::memory_order_relaxed)) return;
  spdlog::logger& logger = Logger();
  std::string service;
  bool json;
  {
    LoggerState& s = State();
    std::lock_guard<std::mutex> lock(s.mu);
    service = s.service;
    json = s.json;
  }
  std::string line;
  if (json) {
    nlohmann::json j;
    j["ts"] = std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
                  .count();
    j["level"] = LevelName(level);
    j["service"] = service;
    j["event"] = event;
    for (const Field& f : fields) {
      // Unquoted fields are numbers or booleans: keep their JSON type.
      nlohmann::json v = f.quoted ? nlohmann::json(f.value) : nlohmann::json::parse(f.value, nullptr, false);
      j[std::string(f.key)] = v.is_discarded() ? nlohmann::json(f.value) : v;
    }
    line = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  } else {
    line = service;
    line += ' ';
    line += event;
    for (const Field& f : fields) {
      line += ' ';
      line += f.key;
      line += '=';
      if (f.quoted && NeedsQuotes(f.value)) {
        line += nlohmann::json(f.value).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
      } else {
        line += f.value;
      }
    }
  }
  switch (level) {
    case Level::kDebug:
      logger.debug(line);
      break;
    case Level::kInfo:
      logger.info(line);
      break;
    case Level::kWarn:
      logger.warn(line);
      break;
    case Level::kError:
      logger.error(line);
      break;
  }
}

}  // namespace behact::log
