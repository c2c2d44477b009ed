#pragma once
/// Flags that take a comma-separated list of paths (an actor ensemble's checkpoints).

#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact {

/// Splits "A,B,..." at the commas and resolves each entry with ResolveProjectPath (config.h).
/// INVALID_ARGUMENT naming the list for an empty list or an empty entry ("a.pt,,b.pt").
StatusOr<std::vector<std::string>> ResolveProjectPathList(const std::string& list);

/// The entries joined with commas again.
std::string JoinPathList(const std::vector<std::string>& paths);

}  // namespace behact
