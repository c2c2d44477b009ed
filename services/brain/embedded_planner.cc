#include "services/brain/embedded_planner.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>

#include "services/brain/text.h"

namespace behact::brain {
namespace {

constexpr double kRelationWeight = 1.0;
constexpr double kStructureWeight = 0.35;
// Which direction: a tie-breaker between examples that differ only in it, for the behaviors that
// depend on it beyond the direction slot ("push ... to the right" starts from "left of X").
constexpr double kDirectionWeight = 0.1;
// Templates scoring within this fraction of the best compatible one are tried in turn when
// the better one needs a behavior the library lacks ("slide" = move or push).
constexpr double kAlternativeRatio = 0.8;

std::vector<Mention> RoleOrdered(const std::vector<Mention>& mentions) {
  std::vector<Mention> out;
  std::set<std::string> seen;
  for (int pass = 0; pass < 2; ++pass) {
    for (const Mention& m : mentions) {
      const bool goal = m.role == "goal";
      if ((pass == 0) == goal) continue;
      if (!seen.insert(m.object).second) continue;
      out.push_back(m);
    }
  }
  return out;
}

std::string Quote(const std::string& s) { return "'" + s + "'"; }

}  // namespace

EmbeddedPlanner::EmbeddedPlanner(const KnowledgeBase& kb) : kb_(kb), analyzer_(kb) {
  std::set<std::string> directions;
  for (const auto& [dir, phrases] : kb.lexicon().directions) directions.insert(dir);
  directions.insert("down");
  const std::set<std::string>& objects = analyzer_.object_names();

  std::vector<std::map<std::string, double>> raw;
  for (const Document* ex : kb.OfKind("example")) {
    const Analysis a = analyzer_.Analyze(ex->command, /*correct_typos=*/false);
    Template t;
    t.example_id = ex->id;
    t.command = ex->command;
    for (const Mention& m : RoleOrdered(a.mentions)) {
      t.slots.push_back(m.object);
      t.slot_roles.push_back(m.role == "goal" ? "goal" : "theme");
    }
    const std::string dir = a.directions.empty() ? "" : a.directions.front();
    t.has_dir = !dir.empty();
    for (const std::string& b : ex->behaviors) {
      Step s;
      s.constant = b;
      // The argument is the longest object name (or a direction) the behavior ends with.
      std::string arg_object;
      for (const std::string& o : objects) {
        if (b.size() > o.size() && b.compare(b.size() - o.size(), o.size(), o) == 0 &&
            b[b.size() - o.size() - 1] == ' ' && o.size() > arg_object.size()) {
          arg_object = o;
        }
      }
      if (!arg_object.empty()) {
        auto it = std::find(t.slots.begin(), t.slots.end(), arg_object);
        if (it != t.slots.end()) {
          s.slot = static_cast<int>(it - t.slots.begin());
          s.prefix = b.substr(0, b.size() - arg_object.size());
        } else {
          t.constants.insert(arg_object);
        }
      } else if (t.has_dir && b.size() > dir.size() && b.compare(b.size() - dir.size(), dir.size(), dir) == 0 &&
                 b[b.size() - dir.size() - 1] == ' ') {
        s.dir = true;
        s.prefix = b.substr(0, b.size() - dir.size());
      }
      t.steps.push_back(s);
    }
    raw.push_back(Features(a));
    templates_.push_back(std::move(t));
  }
  // IDF over templates, then weighted, L2-normalised template vectors.
  std::map<std::string, int> df;
  for (const auto& f : raw) {
    for (const auto& [k, v] : f) ++df[k];
  }
  const double n = static_cast<double>(raw.size());
  for (const auto& [k, c] : df) idf_[k] = std::log(1.0 + n / c);
  for (size_t i = 0; i < templates_.size(); ++i) {
    double norm = 0;
    for (auto& [k, v] : raw[i]) {
      v *= idf_.count(k) ? idf_[k] : std::log(1.0 + n);
      norm += v * v;
    }
    norm = std::sqrt(std::max(norm, 1e-12));
    for (auto& [k, v] : raw[i]) v /= norm;
    templates_[i].features = raw[i];
  }
}

std::map<std::string, double> EmbeddedPlanner::Features(const Analysis& a) const {
  std::map<std::string, double> f;
  for (const std::string& c : a.actions) f["act:" + c] = 1.0;
  for (const std::string& c : a.relations) {
    if (c != "and" && c != "with") f["rel:" + c] = kRelationWeight;
  }
  const std::vector<Mention> ordered = RoleOrdered(a.mentions);
  std::string roles;
  for (const Mention& m : ordered) roles += m.role == "goal" ? "G" : "T";
  f["roles:" + roles] = kStructureWeight;
  if (!a.directions.empty()) {
    f["dir"] = kStructureWeight;
    f["dir:" + a.directions.front()] = kDirectionWeight;
  }
  if (std::find(a.relations.begin(), a.relations.end(), "and") != a.relations.end() && a.actions.size() > 1) {
    f["compound"] = kStructureWeight;
  }
  return f;
}

StatusOr<PlanOutput> EmbeddedPlanner::Plan(const PlanInput& input) const { return PlanText(input.command, 0); }

StatusOr<PlanOutput> EmbeddedPlanner::PlanText(const std::string& command, int depth) const {
  const Analysis a = analyzer_.Analyze(command, /*correct_typos=*/true);
  std::string notes;
  if (!a.corrections.empty()) notes = "; corrected " + Join(a.corrections, ", ");
  if (a.negated) return Infeasible("the command is negated; there is nothing to do");
  if (!a.goal_commands.empty() && depth == 0) {
    auto out = PlanText(a.goal_commands.front(), depth + 1);
    if (out.ok() && out->outcome == PlanOutcome::kPlanned) {
      out->rationale = "goal of an object: '" + a.goal_commands.front() + "'; " + out->rationale;
    }
    return out;
  }
  if (a.actions.empty()) {
    if (!a.unknown.empty()) {
      return Infeasible("no behavior of the library does what '" + a.unknown.front() + "' asks");
    }
    return Infeasible("the command asks for no action the library knows");
  }
  if (a.first_content_unknown) {
    return Infeasible("unknown action '" + a.first_content_word + "'; the library cannot express it");
  }

  // Weighted command vector.
  std::map<std::string, double> q = Features(a);
  double norm = 0;
  for (auto& [k, v] : q) {
    auto it = idf_.find(k);
    v *= it != idf_.end() ? it->second : 0.0;
    norm += v * v;
  }
  norm = std::sqrt(std::max(norm, 1e-12));
  // A template is a candidate when it shares an action concept, or a placement relation
  // ("put X on Y" is stacking even though "put" is not "stack").
  std::set<std::string> actions;
  for (const std::string& c : a.actions) actions.insert("act:" + c);
  actions.insert("rel:in");
  actions.insert("rel:on");

  std::vector<std::pair<double, size_t>> ranked;
  for (size_t i = 0; i < templates_.size(); ++i) {
    const Template& t = templates_[i];
    bool shares_action = false;
    double dot = 0;
    for (const auto& [k, v] : q) {
      auto it = t.features.find(k);
      if (it == t.features.end()) continue;
      dot += v * it->second;
      shares_action |= actions.count(k) > 0;
    }
    if (shares_action) ranked.push_back({dot / norm, i});
  }
  std::stable_sort(ranked.begin(), ranked.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  if (ranked.empty()) return Infeasible("no example of the knowledge base matches the command");

  const std::vector<Mention> ordered = RoleOrdered(a.mentions);
  double first_score = -1;
  std::string missing_reason, shape_reason;
  std::set<std::string> tried_plans;
  for (const auto& [score, idx] : ranked) {
    const Template& t = templates_[idx];
    if (first_score >= 0 && score < kAlternativeRatio * first_score) break;
    std::vector<std::string> objects;
    for (const Mention& m : ordered) objects.push_back(m.object);
    // Objects the template uses anyway ("cover the oil with the bowl") are not slots.
    if (objects.size() > t.slots.size()) {
      std::vector<std::string> kept;
      size_t extra = objects.size() - t.slots.size();
      for (const std::string& o : objects) {
        if (extra > 0 && t.constants.count(o)) {
          --extra;
          continue;
        }
        kept.push_back(o);
      }
      objects = kept;
    }
    if (objects.size() != t.slots.size()) {
      if (shape_reason.empty()) {
        shape_reason = "the command names " + std::to_string(objects.size()) + " object(s) but the closest example '" +
                       t.command + "' needs " + std::to_string(t.slots.size());
      }
      continue;
    }
    if (t.has_dir && a.directions.empty()) {
      if (shape_reason.empty()) shape_reason = "the closest example '" + t.command + "' needs a direction";
      continue;
    }
    if (!t.has_dir && !a.directions.empty()) {
      if (shape_reason.empty()) {
        shape_reason = "the direction '" + a.directions.front() + "' has no place in the closest example '" + t.command + "'";
      }
      continue;
    }
    if (first_score < 0) first_score = score;
    std::vector<std::string> plan;
    std::string missing;
    for (const Step& s : t.steps) {
      std::string b = s.constant;
      if (s.slot >= 0) b = s.prefix + objects[s.slot];
      if (s.dir) b = s.prefix + a.directions.front();
      if (!kb_.HasBehavior(b) && missing.empty()) missing = b;
      plan.push_back(std::move(b));
    }
    if (missing.empty()) {
      PlanOutput out;
      out.behaviors = std::move(plan);
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.3f", score);
      out.rationale = "aligned with " + t.example_id + " '" + t.command + "' (score " + buf + ")" + notes;
      return out;
    }
    if (missing_reason.empty()) {
      missing_reason = "the library has no " + Quote(missing) + ", which the command needs (aligned with '" +
                       t.command + "')";
    }
  }
  if (!missing_reason.empty()) return Infeasible(missing_reason);
  if (!a.unknown.empty()) {
    std::string words;
    for (const std::string& u : a.unknown) words += (words.empty() ? "" : ", ") + Quote(u);
    return Infeasible("unknown word(s) " + words + ": not an object of this cell, and " + shape_reason);
  }
  return Infeasible(shape_reason.empty() ? "no example of the knowledge base matches the command" : shape_reason);
}

}  // namespace behact::brain
