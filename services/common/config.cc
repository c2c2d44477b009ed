#include "services/common/config.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "services/common/path_list.h"

#ifndef BEHACT_SOURCE_DIR
#define BEHACT_SOURCE_DIR "."
#endif

namespace behact {
namespace {

using nlohmann::json;

std::string TypeName(const json& j) {
  if (j.is_null()) return "null";
  if (j.is_boolean()) return "boolean";
  if (j.is_number_integer() || j.is_number_unsigned()) return "integer";
  if (j.is_number()) return "number";
  if (j.is_string()) return "string";
  if (j.is_array()) return "array";
  return "object";
}

}  // namespace

StatusOr<json> LoadJsonFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(path + ": cannot open file");
  std::stringstream buffer;
  buffer << in.rdbuf();
  json doc = json::parse(buffer.str(), nullptr, /*allow_exceptions=*/false, /*ignore_comments=*/true);
  if (doc.is_discarded()) {
    // Parse again with exceptions only to recover the position for the message.
    try {
      const json reparsed = json::parse(buffer.str(), nullptr, true, true);
      (void)reparsed;
    } catch (const json::parse_error& e) {
      return InvalidArgumentError(path + ": malformed JSON at byte " + std::to_string(e.byte) + ": " + e.what());
    } catch (const json::exception& e) {
      // Not every parse failure is a parse_error: a number too large for a double is out_of_range.
      return InvalidArgumentError(path + ": malformed JSON: " + e.what());
    }
    return InvalidArgumentError(path + ": malformed JSON");
  }
  return doc;
}

const json* ConfigReader::Find(std::string_view key) const {
  const json* node = doc_;
  size_t start = 0;
  while (start <= key.size()) {
    const size_t dot = key.find('.', start);
    const std::string part(key.substr(start, dot == std::string_view::npos ? key.size() - start : dot - start));
    if (!node->is_object()) return nullptr;
    auto it = node->find(part);
    if (it == node->end()) return nullptr;
    node = &*it;
    if (dot == std::string_view::npos) break;
    start = dot + 1;
  }
  return node;
}

bool ConfigReader::Has(std::string_view key) const { return Find(key) != nullptr; }

Status ConfigReader::Error(std::string_view key, std::string_view what) const {
  return InvalidArgumentError(source_ + ": key '" + prefix_ + std::string(key) + "': " + std::string(what));
}

StatusOr<double> ConfigReader::GetDouble(std::string_view key) const {
  const json* n = Find(key);
  if (!n) return Error(key, "missing (expected a number)");
  if (!n->is_number()) return Error(key, "expected a number, got " + TypeName(*n));
  return n->get<double>();
}

std::string DumpJson(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

bool JsonToInt(const json& j, int* out) {
  constexpr int kMin = std::numeric_limits<int>::min(), kMax = std::numeric_limits<int>::max();
  if (j.is_number_unsigned()) {
    const uint64_t v = j.get<uint64_t>();
    if (v > uint64_t{kMax}) return false;
    *out = static_cast<int>(v);
  } else if (j.is_number_integer()) {
    const int64_t v = j.get<int64_t>();
    if (v < kMin || v > kMax) return false;
    *out = static_cast<int>(v);
  } else if (j.is_number_float()) {
    const double v = j.get<double>();
    if (!(v >= kMin && v <= kMax) || v != std::trunc(v)) return false;
    *out = static_cast<int>(v);
  } else {
    return false;
  }
  return true;
}

StatusOr<int> ConfigReader::GetInt(std::string_view key) const {
  const json* n = Find(key);
  if (!n) return Error(key, "missing (expected an integer)");
  if (!n->is_number_integer()) return Error(key, "expected an integer, got " + TypeName(*n));
  int v = 0;
  if (!JsonToInt(*n, &v)) return Error(key, "integer out of range");
  return v;
}

StatusOr<bool> ConfigReader::GetBool(std::string_view key) const {
  const json* n = Find(key);
  if (!n) return Error(key, "missing (expected a boolean)");
  if (!n->is_boolean()) return Error(key, "expected a boolean, got " + TypeName(*n));
  return n->get<bool>();
}

StatusOr<std::string> ConfigReader::GetString(std::string_view key) const {
  const json* n = Find(key);
  if (!n) return Error(key, "missing (expected a string)");
  if (!n->is_string()) return Error(key, "expected a string, got " + TypeName(*n));
  return n->get<std::string>();
}

StatusOr<std::vector<double>> ConfigReader::GetDoubleArray(std::string_view key) const {
  const json* n = Find(key);
  if (!n) return Error(key, "missing (expected an array of numbers)");
  if (!n->is_array()) return Error(key, "expected an array of numbers, got " + TypeName(*n));
  std::vector<double> out;
  out.reserve(n->size());
  for (size_t i = 0; i < n->size(); ++i) {
    if (!(*n)[i].is_number()) {
      return Error(key, "element " + std::to_string(i) + ": expected a number, got " + TypeName((*n)[i]));
    }
    out.push_back((*n)[i].get<double>());
  }
  return out;
}

StatusOr<Eigen::Vector3d> ConfigReader::GetVector3(std::string_view key) const {
  BEHACT_ASSIGN_OR_RETURN(std::vector<double> v, GetDoubleArray(key));
  if (v.size() != 3) return Error(key, "expected 3 numbers, got " + std::to_string(v.size()));
  return Eigen::Vector3d(v[0], v[1], v[2]);
}

double ConfigReader::GetDoubleOr(std::string_view key, double fallback, Status* error) const {
  if (!Has(key)) return fallback;
  auto v = GetDouble(key);
  if (!v.ok()) {
    if (error->ok()) *error = v.status();
    return fallback;
  }
  return *v;
}

int ConfigReader::GetIntOr(std::string_view key, int fallback, Status* error) const {
  if (!Has(key)) return fallback;
  auto v = GetInt(key);
  if (!v.ok()) {
    if (error->ok()) *error = v.status();
    return fallback;
  }
  return *v;
}

bool ConfigReader::GetBoolOr(std::string_view key, bool fallback, Status* error) const {
  if (!Has(key)) return fallback;
  auto v = GetBool(key);
  if (!v.ok()) {
    if (error->ok()) *error = v.status();
    return fallback;
  }
  return *v;
}

std::string ConfigReader::GetStringOr(std::string_view key, std::string fallback, Status* error) const {
  if (!Has(key)) return fallback;
  auto v = GetString(key);
  if (!v.ok()) {
    if (error->ok()) *error = v.status();
    return fallback;
  }
  return *v;
}

StatusOr<ConfigReader> ConfigReader::Child(std::string_view key) const {
  const json* n = Find(key);
  if (!n) return Error(key, "missing (expected an object)");
  if (!n->is_object()) return Error(key, "expected an object, got " + TypeName(*n));
  ConfigReader child(*n, source_);
  child.prefix_ = prefix_ + std::string(key) + ".";
  return child;
}

std::string ResolveProjectPath(const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty() || fs::path(path).is_absolute()) return path;
  if (fs::exists(path)) return path;
  if (const char* root = std::getenv("BEHACT_ROOT"); root && *root) {
    fs::path p = fs::path(root) / path;
    if (fs::exists(p)) return p.string();
  }
  fs::path p = fs::path(BEHACT_SOURCE_DIR) / path;
  if (fs::exists(p)) return p.string();
  return path;
}

StatusOr<std::vector<std::string>> ResolveProjectPathList(const std::string& list) {
  std::vector<std::string> out;
  for (size_t at = 0;;) {
    const size_t comma = list.find(',', at);
    const std::string entry = list.substr(at, comma == std::string::npos ? std::string::npos : comma - at);
    if (entry.empty()) return InvalidArgumentError("an empty path in the list '" + list + "'");
    out.push_back(ResolveProjectPath(entry));
    if (comma == std::string::npos) return out;
    at = comma + 1;
  }
}

std::string JoinPathList(const std::vector<std::string>& paths) {
  std::string out;
  for (const std::string& p : paths) out += (out.empty() ? "" : ",") + p;
  return out;
}

}  // namespace behact
