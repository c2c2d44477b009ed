#pragma once
/// The task variations of configs/tasks.json, and the objects each one is about.

#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::sim {

struct TaskVariation {
  std::string id;           ///< "put_in/poker_box"
  std::string task_family;  ///< "Put in"
  std::string command;
  bool seen = false;
  bool expressible = true;
  std::vector<std::string> behaviors;
  /// The family key before the slash ("put_in") and the scene objects named by the id,
  /// in order, e.g. {"poker", "box"}; for move/push the last entry is the direction.
  std::string family_key;
  std::vector<std::string> args;
};

/// Loads the variations; INVALID_ARGUMENT (naming the file) for a malformed file.
StatusOr<std::vector<TaskVariation>> LoadTaskVariations(const std::string& path);
/// configs/tasks.json resolved against the project root.
std::string DefaultTasksPath();

/// "yellow" -> "yellow block", "poker" -> "poker"; directions pass through.
std::string ObjectNameOfToken(const std::string& token);

}  // namespace behact::sim
