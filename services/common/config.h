#pragma once
/// JSON configuration files with errors that name the file, the key and the
/// expected type ("configs/cell.json: key 'grid.dims': expected an integer, got string").

#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include "services/common/status.h"

namespace behact {

/// Reads and parses a JSON file; NOT_FOUND when missing, INVALID_ARGUMENT when malformed
/// (with the line and column of the parse error).
StatusOr<nlohmann::json> LoadJsonFile(const std::string& path);

/// Typed, path-aware access to a JSON document. Keys are dotted paths ("grid.dims").
/// Not thread-safe; cheap to copy (holds a pointer to the document).
class ConfigReader {
 public:
  ConfigReader(const nlohmann::json& doc, std::string source) : doc_(&doc), source_(std::move(source)) {}

  const std::string& source() const { return source_; }
  bool Has(std::string_view key) const;

  StatusOr<double> GetDouble(std::string_view key) const;
  StatusOr<int> GetInt(std::string_view key) const;
  StatusOr<bool> GetBool(std::string_view key) const;
  StatusOr<std::string> GetString(std::string_view key) const;
  StatusOr<Eigen::Vector3d> GetVector3(std::string_view key) const;
  StatusOr<std::vector<double>> GetDoubleArray(std::string_view key) const;

  double GetDoubleOr(std::string_view key, double fallback, Status* error) const;
  int GetIntOr(std::string_view key, int fallback, Status* error) const;
  bool GetBoolOr(std::string_view key, bool fallback, Status* error) const;
  std::string GetStringOr(std::string_view key, std::string fallback, Status* error) const;

  /// A reader over the object at `key` (the source is kept, the key prefixed).
  StatusOr<ConfigReader> Child(std::string_view key) const;
  /// The raw node at `key`, or null when absent.
  const nlohmann::json* Find(std::string_view key) const;

  /// An INVALID_ARGUMENT error worded like the others: "<source>: key '<key>': <what>".
  Status Error(std::string_view key, std::string_view what) const;

 private:
  const nlohmann::json* doc_;
  std::string source_;
  std::string prefix_;
};

/// `j` as an int: an integer, or a float with an integral value, within int's range; false
/// otherwise. nlohmann's get<int>() converts any number unchecked (a float outside int's range is
/// undefined behaviour, a large integer wraps), so every reader of outside JSON uses this.
bool JsonToInt(const nlohmann::json& j, int* out);

/// `j` as compact JSON text, never throwing: bytes of a string that are not valid UTF-8 (a
/// client's path or header, a file's text) become U+FFFD. nlohmann's dump() throws on them, so
/// every answer, log line or record that may carry outside bytes is written with this.
std::string DumpJson(const nlohmann::json& j);

/// Resolves `path` against the project root: absolute paths are kept; relative paths are
/// tried as given, then under $BEHACT_ROOT, then under the compiled-in source directory.
std::string ResolveProjectPath(const std::string& path);

}  // namespace behact
