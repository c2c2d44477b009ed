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
// Confidence: each typo fix and each word of a descriptive clause the plan does not use
// lowers it; so does a different plan scoring close to the chosen one.
constexpr double kCorrectionFactor = 0.9;
constexpr double kSceneWordFactor = 0.85;
// Most clauses one example may cover ("uncover the bowl and pick up the oil" is two).
constexpr size_t kMaxClausesPerExample = 3;
constexpr size_t kMaxCandidates = 3;
constexpr size_t kMaxPlanSteps = 10;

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

// Quotes words for a reason; a word of 4 KB of junk is shown by its start.
std::string QuoteList(const std::vector<std::string>& words) {
  constexpr size_t kMaxShown = 40;
  std::string out;
  for (const std::string& w : words) {
    out += (out.empty() ? "" : ", ") + Quote(w.size() > kMaxShown ? w.substr(0, kMaxShown) + "..." : w);
  }
  return out;
}

std::string Fixed3(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", v);
  return buf;
}

// True when `text` contains `word` as whole space-separated words.
bool HasWords(const std::string& text, const std::string& word) {
  const std::string padded = " " + text + " ";
  return padded.find(" " + word + " ") != std::string::npos;
}

// Replaces the first whole-word occurrence of `word` in `text`; false when there is none.
bool ReplaceWords(std::string* text, const std::string& word, const std::string& with) {
  std::string padded = " " + *text + " ";
  const size_t at = padded.find(" " + word + " ");
  if (at == std::string::npos) return false;
  padded.replace(at + 1, word.size(), with);
  *text = padded.substr(1, padded.size() - 2);
  return true;
}

void AddUnique(std::vector<std::string>* list, const std::string& s, size_t max) {
  if (s.empty() || list->size() >= max) return;
  if (std::find(list->begin(), list->end(), s) == list->end()) list->push_back(s);
}

}  // namespace

EmbeddedPlanner::EmbeddedPlanner(const KnowledgeBase& kb, EmbeddedPlannerOptions options)
    : kb_(kb), options_(options), analyzer_(kb) {
  std::set<std::string> directions;
  for (const auto& [dir, phrases] : kb.lexicon().directions) directions.insert(dir);
  directions.insert("down");
  const std::set<std::string>& objects = analyzer_.object_names();
  if (auto it = kb.lexicon().relations.find("and"); it != kb.lexicon().relations.end()) {
    for (const std::string& p : it->second) {
      const std::vector<std::string> words = Tokenize(p);
      if (words.empty()) continue;
      separators_.insert(Join(words));
      max_separator_words_ = std::max(max_separator_words_, words.size());
    }
  }
  for (const std::string& p : kb.lexicon().pronouns) pronouns_.insert(Join(Tokenize(p)));
  for (const std::string& name : kb.BehaviorNames()) {
    const std::vector<std::string> words = Tokenize(name);
    if (words.empty()) continue;
    const Analysis a = analyzer_.Analyze(words.front(), /*correct_typos=*/false);
    behavior_verbs_[words.front()].insert(a.actions.begin(), a.actions.end());
  }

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
    t.dir = dir;
    // The pattern renders "did you mean" commands; an example that names a slot by an alias
    // keeps its own words.
    t.pattern = Join(Tokenize(ex->command));
    bool renders = true;
    for (size_t s = 0; s < t.slots.size(); ++s)
      renders &= ReplaceWords(&t.pattern, t.slots[s], "{" + std::to_string(s) + "}");
    if (t.has_dir) renders &= ReplaceWords(&t.pattern, dir, "{dir}");
    if (!renders) t.pattern.clear();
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
    double outcome_norm = 0;
    for (auto& [k, v] : raw[i]) {
      v /= norm;
      if (k.rfind("act:", 0) != 0) outcome_norm += v * v;
    }
    templates_[i].features = raw[i];
    templates_[i].outcome_norm = std::sqrt(outcome_norm);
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

std::string EmbeddedPlanner::Render(const Template& t, const std::vector<std::string>& objects,
                                    const std::string& dir) const {
  if (t.pattern.empty()) return t.command;
  std::string out = t.pattern;
  for (size_t s = 0; s < objects.size(); ++s) ReplaceWords(&out, "{" + std::to_string(s) + "}", objects[s]);
  if (t.has_dir) ReplaceWords(&out, "{dir}", dir);
  return out;
}

EmbeddedPlanner::Part EmbeddedPlanner::PlanClause(const std::vector<std::string>& tokens, int depth) const {
  Part p;
  const Analysis a = analyzer_.Analyze(Join(tokens), /*correct_typos=*/true);
  p.unknown = a.unknown;
  std::string notes;
  if (!a.corrections.empty()) notes = "; corrected " + Join(a.corrections, ", ");
  if (a.negated) {
    p.reason = "the command is negated; there is nothing to do";
    return p;
  }
  if (!a.goal_commands.empty() && depth == 0) {
    Part goal = PlanClause(Tokenize(a.goal_commands.front()), depth + 1);
    if (goal.planned) goal.rationale = "goal of an object: '" + a.goal_commands.front() + "'; " + goal.rationale;
    goal.unknown = a.unknown;
    if (goal.planned && !a.unknown.empty()) {
      goal.planned = false;
      goal.reason = "not understood: " + QuoteList(a.unknown) + " (the rest reads as '" + goal.command + "')";
      goal.candidates.insert(goal.candidates.begin(), goal.command);
    }
    return goal;
  }
  // A clause without an action that relates two objects, or places one, states an outcome.
  bool states_relation = !a.directions.empty();
  for (const Mention& m : a.mentions) states_relation |= m.role == "goal" && !m.relation.empty();
  const bool outcome = a.actions.empty() && !a.mentions.empty() && states_relation && !a.corrected_to_filler;
  if (a.actions.empty() && !outcome) {
    if (!a.unknown.empty()) {
      p.reason = "no behavior of the library does what '" + a.unknown.front() + "' asks";
    } else {
      p.reason = "the command asks for no action the library knows";
    }
    return p;
  }
  if (a.first_content_unknown) {
    p.reason = "unknown action '" + a.first_content_word + "'; the library cannot express it";
    return p;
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
  // ("put X on Y" is stacking even though "put" is not "stack"); for an outcome, any
  // template may produce it.
  std::set<std::string> keys;
  for (const std::string& c : a.actions) keys.insert("act:" + c);
  for (const char* r : {"rel:in", "rel:on", "rel:to"}) keys.insert(r);

  // The objects of the stated relation: a template with a behavior naming both ("drop cover
  // on cream") produces that relation itself.
  const std::vector<Mention> ordered = RoleOrdered(a.mentions);
  std::string theme, goal, goal_relation;
  for (const Mention& m : ordered) {
    if (m.role == "goal" && goal.empty()) {
      goal = m.object;
      goal_relation = m.relation;
    }
    if (m.role != "goal" && theme.empty()) theme = m.object;
  }
  auto can_bind = [&](const Template& t) {
    if (theme.empty() || goal.empty()) return false;
    for (const Step& st : t.steps) {
      if (st.slot >= 0 && (HasWords(st.prefix, theme) || HasWords(st.prefix, goal))) return true;
    }
    return false;
  };

  std::vector<std::pair<double, size_t>> ranked;
  for (size_t i = 0; i < templates_.size(); ++i) {
    const Template& t = templates_[i];
    bool shares = outcome || can_bind(t);
    double dot = 0;
    for (const auto& [k, v] : q) {
      auto it = t.features.find(k);
      if (it == t.features.end()) continue;
      dot += v * it->second;
      shares |= keys.count(k) > 0;
    }
    // An outcome is compared with what a template produces, not with how it is worded.
    const double t_norm = outcome ? std::max(t.outcome_norm, 1e-12) : 1.0;
    if (shares) ranked.push_back({dot / (norm * t_norm), i});
  }
  std::stable_sort(ranked.begin(), ranked.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  if (ranked.empty()) {
    p.reason = "no example of the knowledge base matches the command";
    return p;
  }
  struct Candidate {
    double score = 0;
    const Template* t = nullptr;
    std::vector<std::string> plan;
    std::string missing;
    std::string command;
    bool binds = false;  // a behavior names both objects of the stated relation
  };
  std::vector<Candidate> found;
  std::string shape_reason, account_reason;
  for (const auto& [score, idx] : ranked) {
    const Template& t = templates_[idx];
    std::vector<std::string> objects, roles;
    for (const Mention& m : ordered) {
      objects.push_back(m.object);
      roles.push_back(m.role);
    }
    // Objects the template uses anyway ("cover the oil with the bowl") are not slots.
    if (objects.size() > t.slots.size()) {
      std::vector<std::string> kept, kept_roles;
      size_t extra = objects.size() - t.slots.size();
      for (size_t k = 0; k < objects.size(); ++k) {
        if (extra > 0 && t.constants.count(objects[k])) {
          --extra;
          continue;
        }
        kept.push_back(objects[k]);
        kept_roles.push_back(roles[k]);
      }
      objects = kept;
      roles = kept_roles;
    }
    if (objects.size() != t.slots.size()) {
      if (shape_reason.empty()) {
        shape_reason = "the command names " + std::to_string(objects.size()) + " object(s) but the closest example '" +
                       t.command + "' needs " + std::to_string(t.slots.size());
      }
      continue;
    }
    // With two or more slots, what goes where must match: "get the cream next to the poker"
    // puts the cream somewhere; it is not "uncover X and pick up Y".
    bool roles_fit = true;
    if (t.slots.size() >= 2) {
      for (size_t k = 0; k < roles.size(); ++k) roles_fit &= (roles[k] == "goal") == (t.slot_roles[k] == "goal");
    }
    if (!roles_fit) {
      if (shape_reason.empty())
        shape_reason = "the command's objects do not fit the roles of the closest example '" + t.command + "'";
      continue;
    }
    if (t.has_dir && a.directions.empty()) {
      if (shape_reason.empty()) shape_reason = "the closest example '" + t.command + "' needs a direction";
      continue;
    }
    if (!t.has_dir && !a.directions.empty()) {
      if (shape_reason.empty()) {
        shape_reason =
            "the direction '" + a.directions.front() + "' has no place in the closest example '" + t.command + "'";
      }
      continue;
    }
    Candidate c;
    c.t = &t;
    c.score = score;
    const std::string dir = a.directions.empty() ? "" : a.directions.front();
    for (const Step& s : t.steps) {
      std::string b = s.constant;
      if (s.slot >= 0) b = s.prefix + objects[s.slot];
      if (s.dir) b = s.prefix + dir;
      if (!kb_.HasBehavior(b) && c.missing.empty()) c.missing = b;
      c.plan.push_back(std::move(b));
    }
    // Every action word must be done by the example or by a behavior of the plan;
    // otherwise part of the command would be ignored ("rotate the oil and put it in the box").
    std::string unaccounted;
    for (const ActionWord& w : a.action_words) {
      bool done = false;
      for (const std::string& concept_name : w.concepts) {
        done |= t.features.count("act:" + concept_name) > 0;
        for (const std::string& b : c.plan) {
          auto v = behavior_verbs_.find(b.substr(0, b.find(' ')));
          done |= v != behavior_verbs_.end() && v->second.count(concept_name) > 0;
        }
      }
      if (!done && unaccounted.empty()) unaccounted = w.phrase;
    }
    if (!unaccounted.empty()) {
      if (account_reason.empty()) {
        account_reason = "the command asks to '" + unaccounted + "' as well, which the closest example '" + t.command +
                         "' does not do";
      }
      continue;
    }
    bool binds = false;
    if (!theme.empty() && !goal.empty() && c.missing.empty()) {
      for (const std::string& b : c.plan) binds |= HasWords(b, theme) && HasWords(b, goal);
    }
    // The relation the command states must be the one the example produces: "next to the
    // box" is not "in the box".
    if (!binds && !goal_relation.empty() && !t.features.count("rel:" + goal_relation)) {
      if (shape_reason.empty()) {
        shape_reason = "the command asks for '" + goal_relation + "', which the closest example '" + t.command +
                       "' does not produce";
      }
      continue;
    }
    c.binds = binds;
    // An action word done by a behavior of the plan ("get" of "get the cream next to the
    // poker") is explained by the plan: it is no evidence against the example.
    if (!outcome) {
      double explained = 0;
      for (const std::string& concept_name : a.actions) {
        const std::string key = "act:" + concept_name;
        if (t.features.count(key)) continue;
        for (const std::string& b : c.plan) {
          auto v = behavior_verbs_.find(b.substr(0, b.find(' ')));
          if (v != behavior_verbs_.end() && v->second.count(concept_name)) {
            auto w = q.find(key);
            if (w != q.end()) explained += w->second * w->second;
            break;
          }
        }
      }
      if (explained > 0) c.score *= norm / std::sqrt(std::max(norm * norm - explained, 1e-12));
    }
    c.command = Render(t, objects, dir);
    found.push_back(std::move(c));
  }
  // A plan that produces the stated relation itself comes first and is sure of it.
  for (Candidate& c : found) {
    if (c.binds) c.score = std::max(c.score, 1.0);
  }
  std::stable_sort(found.begin(), found.end(), [](const Candidate& x, const Candidate& y) {
    return x.binds != y.binds ? x.binds : x.score > y.score;
  });

  const Candidate* chosen = nullptr;
  std::string missing_reason;
  for (const Candidate& c : found) {
    if (c.score < kAlternativeRatio * found.front().score) break;
    if (c.missing.empty()) {
      chosen = &c;
      break;
    }
    if (missing_reason.empty()) {
      missing_reason =
          "the library has no " + Quote(c.missing) + ", which the command needs (aligned with '" + c.t->command + "')";
    }
  }
  for (const Candidate& c : found) {
    if (c.missing.empty() && (!chosen || c.plan != chosen->plan)) AddUnique(&p.candidates, c.command, kMaxCandidates);
  }
  if (!chosen) {
    if (!missing_reason.empty()) {
      p.reason = missing_reason;
    } else if (!a.unknown.empty()) {
      p.reason = "unknown word(s) " + QuoteList(a.unknown) + ": not an object of this cell, and " +
                 (shape_reason.empty() ? account_reason : shape_reason);
    } else if (!account_reason.empty()) {
      p.reason = account_reason;
    } else {
      p.reason = shape_reason.empty() ? "no example of the knowledge base matches the command" : shape_reason;
    }
    return p;
  }
  // A different plan scoring close to the chosen one makes the choice a guess.
  double runner_up = 0;
  for (const Candidate& c : found) {
    if (&c == chosen || !c.missing.empty() || c.plan == chosen->plan) continue;
    // An example for the other direction is a weaker reading by construction, not a rival.
    if (chosen->t->has_dir && chosen->t->dir == a.directions.front() && c.t->dir != a.directions.front()) continue;
    if (chosen->binds && !c.binds) continue;
    runner_up = c.score;
    break;
  }
  const double margin = chosen->score > 0 ? (chosen->score - runner_up) / chosen->score : 0;
  p.confidence = std::min(1.0, chosen->score) * std::min(1.0, 0.5 + 2.5 * margin) *
                 std::pow(kCorrectionFactor, static_cast<double>(a.corrections.size()));
  p.behaviors = chosen->plan;
  p.command = chosen->command;
  p.rationale = "aligned with " + chosen->t->example_id + " '" + chosen->t->command + "' (score " +
                Fixed3(chosen->score) + ")" + (outcome ? ", as the outcome it produces" : "") + notes;
  if (!a.unknown.empty()) {
    p.reason = "not understood: " + QuoteList(a.unknown) + " (the rest reads as '" + p.command + "')";
    p.candidates.insert(p.candidates.begin(), p.command);
    p.behaviors.clear();
    return p;
  }
  p.planned = true;
  return p;
}

StatusOr<PlanOutput> EmbeddedPlanner::Plan(const PlanInput& input) const {
  // Clauses: punctuation first, then the lexicon's "and" phrases between words.
  std::vector<std::vector<std::string>> clauses;
  {
    std::string piece;
    std::vector<std::string> pieces;
    for (char c : input.command) {
      if (c == ',' || c == ';' || c == '.' || c == '!' || c == '?' || c == ':' || c == '\n') {
        pieces.push_back(std::move(piece));
        piece.clear();
      } else {
        piece.push_back(c);
      }
    }
    pieces.push_back(std::move(piece));
    for (const std::string& text : pieces) {
      const std::vector<std::string> words = Tokenize(text);
      std::vector<std::string> cur;
      size_t i = 0;
      while (i < words.size()) {
        size_t len = 0;
        for (size_t n = std::min(max_separator_words_, words.size() - i); n >= 1 && len == 0; --n) {
          std::vector<std::string> span(words.begin() + i, words.begin() + i + n);
          if (separators_.count(Join(span))) len = n;
        }
        if (len > 0) {
          if (!cur.empty()) clauses.push_back(std::move(cur));
          cur.clear();
          i += len;
        } else {
          cur.push_back(words[i++]);
        }
      }
      if (!cur.empty()) clauses.push_back(std::move(cur));
      if (clauses.size() > kMaxClauses) break;
    }
  }
  if (clauses.empty()) return Infeasible("the command has no words");
  if (clauses.size() > kMaxClauses) {
    return Infeasible("the command has more than " + std::to_string(kMaxClauses) + " parts; at most " +
                      std::to_string(kMaxClauses) + " are planned");
  }
  for (size_t k = 0; k < clauses.size(); ++k) {
    if (clauses[k].size() > kMaxClauseWords) {
      return Infeasible("part " + std::to_string(k + 1) + " has " + std::to_string(clauses[k].size()) +
                        " words; a part of a command has at most " + std::to_string(kMaxClauseWords));
    }
  }

  // Clauses that are only filler ("..., please") are accounted for and dropped.
  std::vector<Analysis> plain;
  {
    std::vector<std::vector<std::string>> kept;
    for (auto& c : clauses) {
      Analysis a = analyzer_.Analyze(Join(c), /*correct_typos=*/true);
      const bool filler =
          a.mentions.empty() && a.actions.empty() && a.directions.empty() && a.unknown.empty() &&
          a.goal_commands.empty() && !a.negated &&
          std::all_of(a.relations.begin(), a.relations.end(), [](const std::string& r) { return r == "and"; });
      if (filler) continue;
      kept.push_back(std::move(c));
      plain.push_back(std::move(a));
    }
    clauses = std::move(kept);
  }
  if (clauses.empty()) return Infeasible("the command asks for no action the library knows");
  const size_t n = clauses.size();

  // Context across clauses: a pronoun stands for the object the clause before acts on, and
  // a clause without a verb takes the verb before it.
  std::vector<std::vector<std::string>> resolved(n);
  std::vector<int> referent_clause(n, -1);
  for (size_t k = 0; k < n; ++k) {
    std::string referent;
    for (int j = static_cast<int>(k) - 1; j >= 0 && referent.empty(); --j) {
      for (const Mention& m : RoleOrdered(plain[j].mentions)) {
        if (m.role != "goal") {
          referent = m.object;
          referent_clause[k] = j;
          break;
        }
      }
      if (referent.empty() && !plain[j].mentions.empty()) {
        referent = plain[j].mentions.front().object;
        referent_clause[k] = j;
      }
    }
    bool used = false;
    for (const std::string& w : clauses[k]) {
      if (!referent.empty() && pronouns_.count(w)) {
        for (const std::string& r : Tokenize(referent)) resolved[k].push_back(r);
        used = true;
      } else {
        resolved[k].push_back(w);
      }
    }
    if (!used) referent_clause[k] = -1;
    const Analysis& a = plain[k];
    if (a.actions.empty() && a.goal_commands.empty() && !a.mentions.empty()) {
      for (int j = static_cast<int>(k) - 1; j >= 0; --j) {
        if (plain[j].action_words.empty()) continue;
        std::vector<std::string> verb = Tokenize(plain[j].action_words.front().phrase);
        resolved[k].insert(resolved[k].begin(), verb.begin(), verb.end());
        break;
      }
    }
  }

  // Segmentation: consecutive clauses are planned together only when they cannot be
  // planned one by one, so every clause keeps its own steps. Among the segmentations whose
  // parts all plan: the most parts, then the highest confidence.
  struct Best {
    bool reachable = false;
    size_t parts = 0;
    double confidence = 0;
    size_t from = 0;
    Part part;
  };
  std::vector<Best> best(n + 1);
  best[0].reachable = true;
  best[0].confidence = 1;
  std::vector<Part> single(n);
  std::vector<bool> single_done(n, false);
  for (size_t i = 0; i < n; ++i) {
    if (!best[i].reachable) continue;
    for (size_t len = 1; len <= kMaxClausesPerExample && i + len <= n; ++len) {
      std::vector<std::string> tokens;
      for (size_t k = i; k < i + len; ++k) {
        if (k > i) tokens.push_back("and");
        tokens.insert(tokens.end(), resolved[k].begin(), resolved[k].end());
      }
      Part part = PlanClause(tokens, 0);
      if (len == 1) {
        single[i] = part;
        single_done[i] = true;
      }
      // A clause that only describes the scene ("the jar is open") gives the next clause its
      // object; it adds no steps, and its words not understood are named in the answer.
      const Analysis& a = plain[i];
      if (!part.planned && len == 1 && i + 1 < n && referent_clause[i + 1] == static_cast<int>(i) &&
          a.actions.empty() && a.goal_commands.empty() && !a.negated) {
        part = Part();
        part.planned = true;
        part.unknown = a.unknown;
        part.confidence = std::pow(kSceneWordFactor, static_cast<double>(a.unknown.size()));
        part.rationale = "'" + Join(clauses[i]) + "' describes the scene";
      }
      if (!part.planned) continue;
      const size_t parts = best[i].parts + 1;
      const double confidence = std::min(best[i].confidence, part.confidence);
      Best& b = best[i + len];
      if (!b.reachable || parts > b.parts || (parts == b.parts && confidence > b.confidence)) {
        b.reachable = true;
        b.parts = parts;
        b.confidence = confidence;
        b.from = i;
        b.part = std::move(part);
      }
    }
  }

  if (!best[n].reachable) {
    // Name the first clause no segmentation gets past.
    size_t k = 0;
    for (size_t i = 0; i < n; ++i) {
      if (best[i].reachable) k = i;
    }
    if (!single_done[k]) single[k] = PlanClause(resolved[k], 0);
    PlanOutput out = Infeasible(single[k].reason, single[k].candidates);
    out.not_understood = single[k].unknown;
    if (n > 1) {
      out.infeasible_reason = "part " + std::to_string(k + 1) + " of " + std::to_string(n) + ", '" + Join(clauses[k]) +
                              "', cannot be planned: " + single[k].reason;
    }
    return out;
  }

  std::vector<const Part*> parts;
  for (size_t j = n; j > 0; j = best[j].from) parts.push_back(&best[j].part);
  std::reverse(parts.begin(), parts.end());
  PlanOutput out;
  std::string reading;
  for (const Part* part : parts) {
    out.behaviors.insert(out.behaviors.end(), part->behaviors.begin(), part->behaviors.end());
    out.rationale += (out.rationale.empty() ? "" : "; then ") + part->rationale;
    out.not_understood.insert(out.not_understood.end(), part->unknown.begin(), part->unknown.end());
    if (!part->command.empty()) reading += (reading.empty() ? "" : ", then ") + part->command;
  }
  out.confidence = best[n].confidence;
  if (out.behaviors.size() > kMaxPlanSteps) {
    return Infeasible("the plan needs " + std::to_string(out.behaviors.size()) + " behaviors ('" + reading +
                      "'); at most " + std::to_string(kMaxPlanSteps) + " are allowed");
  }
  if (out.confidence < options_.min_confidence) {
    std::vector<std::string> candidates = {reading};
    for (const Part* part : parts) {
      for (const std::string& c : part->candidates) AddUnique(&candidates, c, kMaxCandidates);
    }
    PlanOutput unsure = Infeasible("not sure what is meant: the closest reading is '" + reading + "' (confidence " +
                                       Fixed3(out.confidence) + ", below " + Fixed3(options_.min_confidence) + ")",
                                   std::move(candidates));
    unsure.confidence = out.confidence;
    return unsure;
  }
  if (!out.not_understood.empty()) out.rationale += "; not used: " + QuoteList(out.not_understood);
  return out;
}

}  // namespace behact::brain
