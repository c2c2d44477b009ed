#pragma once
/// The embedded (offline, default) planner.
///
/// Each example of the knowledge base becomes a template: its object mentions become slots
/// ordered by role (what is acted on first, then where it goes), its directions a direction
/// slot, and every behavior that names a slot's object or direction is parameterised
/// ("get {0}", "drop {1}", "move {dir}"). A command is analysed the same way; the templates
/// are ranked by the IDF-weighted cosine of their action and relation concepts (plus slot
/// structure), the best compatible ones are instantiated, and every behavior is checked
/// against the library. When the instantiated plan needs a behavior the library lacks
/// ("above poker"), the answer is infeasible with that reason. No sentence is special-cased:
/// all knowledge is in the KB's examples, objects and lexicon.
/// Immutable after construction; thread-safe.

#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "services/brain/analyzer.h"
#include "services/brain/knowledge_base.h"
#include "services/brain/planner.h"

namespace behact::brain {

class EmbeddedPlanner : public Planner {
 public:
  /// Keeps a reference to `kb`, which must outlive the planner.
  explicit EmbeddedPlanner(const KnowledgeBase& kb);

  std::string name() const override { return "embedded"; }
  StatusOr<PlanOutput> Plan(const PlanInput& input) const override;

 private:
  struct Step {
    std::string prefix;  // "get ", "drop cover on ", "move "
    int slot = -1;       // object slot, or -1
    bool dir = false;    // direction slot
    std::string constant;  // the behavior as is when no slot
  };
  struct Template {
    std::string example_id;
    std::string command;
    std::vector<std::string> slots;      // objects of the example, role-ordered
    std::vector<std::string> slot_roles;
    bool has_dir = false;
    std::set<std::string> constants;     // objects the behaviors use but the command does not name
    std::vector<Step> steps;
    std::map<std::string, double> features;  // concept -> weight (normalised)
  };

  StatusOr<PlanOutput> PlanText(const std::string& command, int depth) const;
  std::map<std::string, double> Features(const Analysis& a) const;

  const KnowledgeBase& kb_;
  Analyzer analyzer_;
  std::vector<Template> templates_;
  std::map<std::string, double> idf_;
};

}  // namespace behact::brain
