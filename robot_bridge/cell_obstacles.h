#pragma once
/// Static obstacles of the cell for the bridge's planner, read from the cell file's
/// optional "obstacles" array: [{"name": "shelf", "center_m": [x, y, z], "size_m": [x, y, z]}]
/// (axis-aligned boxes in the robot base frame, metres).

#include <string>
#include <vector>

#include "robot_bridge/collision_checker.h"
#include "services/common/status.h"

namespace behact::bridge {

/// The obstacles of `cell_path` (none when the key is absent). Errors name the file and key.
StatusOr<std::vector<BoxObstacle>> LoadCellObstacles(const std::string& cell_path);

}  // namespace behact::bridge
