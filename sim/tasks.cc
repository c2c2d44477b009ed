#include "sim/tasks.h"

#include <sstream>

#include <nlohmann/json.hpp>

#include "services/common/config.h"

namespace behact::sim {

std::string DefaultTasksPath() { return ResolveProjectPath("configs/tasks.json"); }

std::string ObjectNameOfToken(const std::string& t) {
  if (t == "yellow" || t == "green" || t == "pink" || t == "blue") return t + " block";
  return t;
}

StatusOr<std::vector<TaskVariation>> LoadTaskVariations(const std::string& path) {
  BEHACT_ASSIGN_OR_RETURN(nlohmann::json doc, LoadJsonFile(path));
  std::vector<TaskVariation> out;
  try {
    if (!doc.contains("variations") || !doc["variations"].is_array()) {
      return InvalidArgumentError(path + ": key 'variations': expected an array");
    }
    for (const auto& v : doc["variations"]) {
      TaskVariation t;
      t.id = v.at("id").get<std::string>();
      t.task_family = v.at("task_family").get<std::string>();
      t.command = v.at("command").get<std::string>();
      t.seen = v.value("seen", false);
      t.expressible = v.value("expressible", true);
      if (v.contains("behaviors")) t.behaviors = v["behaviors"].get<std::vector<std::string>>();
      const auto slash = t.id.find('/');
      if (slash == std::string::npos) return InvalidArgumentError(path + ": variation id '" + t.id + "' has no '/'");
      t.family_key = t.id.substr(0, slash);
      std::stringstream ss(t.id.substr(slash + 1));
      std::string tok;
      while (std::getline(ss, tok, '_')) {
        if (tok == "on" || tok == "to") continue;
        t.args.push_back(ObjectNameOfToken(tok));
      }
      out.push_back(std::move(t));
    }
  } catch (const std::exception& e) {
    return InvalidArgumentError(path + ": " + e.what());
  }
  return out;
}

}  // namespace behact::sim
