#include "robot_bridge/cell_obstacles.h"

#include <nlohmann/json.hpp>

#include "services/common/config.h"

namespace behact::bridge {

StatusOr<std::vector<BoxObstacle>> LoadCellObstacles(const std::string& cell_path) {
  const std::string path = ResolveProjectPath(cell_path);
  BEHACT_ASSIGN_OR_RETURN(const nlohmann::json doc, LoadJsonFile(path));
  std::vector<BoxObstacle> out;
  ConfigReader root(doc, cell_path);
  const nlohmann::json* list = root.Find("obstacles");
  if (!list) return out;
  if (!list->is_array()) return root.Error("obstacles", "expected an array of boxes");
  for (size_t i = 0; i < list->size(); ++i) {
    ConfigReader r((*list)[i], cell_path + ": obstacles[" + std::to_string(i) + "]");
    BoxObstacle b;
    Status err;
    b.name = r.GetStringOr("name", "obstacle_" + std::to_string(i), &err);
    BEHACT_RETURN_IF_ERROR(err);
    BEHACT_ASSIGN_OR_RETURN(b.center_m, r.GetVector3("center_m"));
    BEHACT_ASSIGN_OR_RETURN(b.size_m, r.GetVector3("size_m"));
    if (!(b.size_m.minCoeff() > 0.0)) return r.Error("size_m", "every size must be positive");
    out.push_back(std::move(b));
  }
  return out;
}

}  // namespace behact::bridge
