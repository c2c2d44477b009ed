#pragma once
/// The embedded (offline, default) planner.
///
/// Each example of the knowledge base becomes a template: its object mentions become slots
/// ordered by role (what is acted on first, then where it goes), its directions a direction
/// slot, and every behavior that names a slot's object or direction is parameterised
/// ("get {0}", "drop {1}", "move {dir}"). A command is split into clauses at the lexicon's
/// "and" phrases ("and", "then", "after that", ...) and at punctuation; consecutive clauses
/// are planned together when one example covers them ("uncover the bowl and pick up the
/// oil"), otherwise one by one, and the plans are joined in the order of the words. Pronouns
/// stand for the object of the clause before, and a clause without a verb takes the verb
/// before it ("put the nuts in the bowl and the poker in the box").
///
/// A clause is analysed like an example; templates are ranked by the IDF-weighted cosine of
/// their action and relation concepts (plus slot structure), the compatible ones are
/// instantiated and checked against the library. A clause that states an outcome instead of
/// a motion ("the oil should end up under the bowl") has no action: it is matched on its
/// relations alone, with the lexicon's inverses ("under" is "on" with the objects swapped).
///
/// Nothing is dropped in silence: every action word must be accounted for by the chosen
/// example or the plan's behaviors, every object must fill a slot, an unknown word in a
/// clause that asks for something makes the command infeasible (named, with "did you mean"
/// candidates), and a clause that cannot be planned makes the whole command infeasible.
/// Every plan carries a confidence; below `min_confidence` the answer is infeasible with
/// candidates. No sentence is special-cased: all knowledge is in the KB's examples, objects
/// and lexicon. Immutable after construction; thread-safe.

#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "services/brain/analyzer.h"
#include "services/brain/knowledge_base.h"
#include "services/brain/planner.h"

namespace behact::brain {

struct EmbeddedPlannerOptions {
  /// Plans less sure than this are answered infeasible with "did you mean" candidates.
  double min_confidence = 0.45;
};

class EmbeddedPlanner : public Planner {
 public:
  /// Keeps a reference to `kb`, which must outlive the planner.
  explicit EmbeddedPlanner(const KnowledgeBase& kb, EmbeddedPlannerOptions options = {});

  std::string name() const override { return "embedded"; }
  StatusOr<PlanOutput> Plan(const PlanInput& input) const override;

  /// Most clauses in one command, and most words in one clause; longer is infeasible.
  static constexpr size_t kMaxClauses = 10;
  static constexpr size_t kMaxClauseWords = 40;

 private:
  struct Step {
    std::string prefix;    // "get ", "drop cover on ", "move "
    int slot = -1;         // object slot, or -1
    bool dir = false;      // direction slot
    std::string constant;  // the behavior as is when no slot
  };
  struct Template {
    std::string example_id;
    std::string command;
    std::string pattern;             // the command with "{0}", "{1}", "{dir}" for the slots
    std::vector<std::string> slots;  // objects of the example, role-ordered
    std::vector<std::string> slot_roles;
    bool has_dir = false;
    std::string dir;                  // the example's own direction
    std::set<std::string> constants;  // objects the behaviors use but the command does not name
    std::vector<Step> steps;
    std::map<std::string, double> features;  // concept -> weight (normalised)
    double outcome_norm = 0;                 // norm of the features that are not actions (what it produces)
  };
  // The plan of one clause or of consecutive clauses planned together.
  struct Part {
    bool planned = false;
    std::vector<std::string> behaviors;
    std::string reason;  // why not planned
    double confidence = 0;
    std::string rationale;
    std::string command;  // the example's command with this part's objects
    std::vector<std::string> candidates;
    std::vector<std::string> unknown;
  };

  Part PlanClause(const std::vector<std::string>& tokens, int depth) const;
  std::map<std::string, double> Features(const Analysis& a) const;
  std::string Render(const Template& t, const std::vector<std::string>& objects, const std::string& dir) const;

  const KnowledgeBase& kb_;
  EmbeddedPlannerOptions options_;
  Analyzer analyzer_;
  std::vector<Template> templates_;
  std::map<std::string, double> idf_;
  std::set<std::string> separators_;  // clause separators (the lexicon's "and" phrases), tokenised
  size_t max_separator_words_ = 1;
  std::set<std::string> pronouns_;
  // First word of a behavior name -> the action concepts it expresses ("drop" -> put).
  std::map<std::string, std::set<std::string>> behavior_verbs_;
};

}  // namespace behact::brain
