#include "tools/eval_report.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <set>
#include <sstream>

namespace behact::tools {
namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string Trim(const std::string& s) {
  size_t b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  size_t e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> SplitComma(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    item = Trim(item);
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

/// Whether `text` names `object` as whole words ("uncover" does not name "cover").
bool Mentions(const std::string& text, const std::string& object) {
  if (object.empty()) return false;
  auto is_word = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; };
  for (size_t p = text.find(object); p != std::string::npos; p = text.find(object, p + 1)) {
    bool left = p == 0 || !is_word(text[p - 1]);
    size_t end = p + object.size();
    bool right = end >= text.size() || !is_word(text[end]);
    if (left && right) return true;
  }
  return false;
}

/// A command without its verb ("cover the oil" -> "the oil": the verb is no object).
std::string Arguments(const std::string& command) {
  size_t sp = command.find(' ');
  return sp == std::string::npos ? "" : command.substr(sp + 1);
}

std::set<std::string> Named(const std::vector<std::string>& texts, const std::vector<std::string>& objects) {
  std::set<std::string> out;
  for (const std::string& t : texts) {
    for (const std::string& o : objects) {
      if (Mentions(t, o)) out.insert(o);
    }
  }
  return out;
}

std::string Percent(int ok, int n) {
  if (n == 0) return "-";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.1f%% (%d/%d)", 100.0 * ok / n, ok, n);
  return buf;
}

std::string Fraction(double x) {
  if (std::isnan(x)) return "nan";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.4f", x);
  return buf;
}

nlohmann::json FractionJson(double x) { return std::isnan(x) ? nlohmann::json(nullptr) : nlohmann::json(x); }

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

struct Count {
  int ok = 0, n = 0;
  void Add(bool success) {
    ++n;
    ok += success ? 1 : 0;
  }
};

double Rate(const Count& c) { return c.n ? static_cast<double>(c.ok) / c.n : std::nan(""); }

}  // namespace

StatusOr<std::vector<EvalVariation>> ParseEvalVariations(const nlohmann::json& tasks) {
  if (!tasks.is_object() || !tasks.contains("variations") || !tasks["variations"].is_array()) {
    return InvalidArgumentError("tasks file: expected an object with a 'variations' array");
  }
  std::vector<EvalVariation> out;
  int index = 0;
  for (const nlohmann::json& v : tasks["variations"]) {
    EvalVariation e;
    e.index = index++;
    const std::string where = "tasks file: variation #" + std::to_string(e.index);
    if (!v.is_object()) return InvalidArgumentError(where + ": expected an object");
    for (const char* key : {"id", "task_family", "command"}) {
      if (!v.contains(key) || !v[key].is_string())
        return InvalidArgumentError(where + ": '" + key + "' must be a string");
    }
    e.id = v["id"];
    e.task_family = v["task_family"];
    e.command = v["command"];
    if (!v.contains("seen") || !v["seen"].is_boolean())
      return InvalidArgumentError(where + " (" + e.id + "): 'seen' must be a boolean");
    e.seen = v["seen"];
    e.expressible = v.value("expressible", true);
    if (v.contains("behaviors")) {
      if (!v["behaviors"].is_array())
        return InvalidArgumentError(where + " (" + e.id + "): 'behaviors' must be an array");
      for (const auto& b : v["behaviors"]) {
        if (!b.is_string()) return InvalidArgumentError(where + " (" + e.id + "): behaviors must be strings");
        e.behaviors.push_back(b);
      }
    }
    out.push_back(std::move(e));
  }
  if (out.empty()) return InvalidArgumentError("tasks file: no variations");
  return out;
}

StatusOr<std::vector<EvalVariation>> SelectEvalVariations(const std::vector<EvalVariation>& all,
                                                          const std::string& which, const std::string& families) {
  std::vector<EvalVariation> out;
  if (which == "seen" || which == "unseen" || which == "all" || which.empty()) {
    for (const EvalVariation& v : all) {
      if (which == "seen" && !v.seen) continue;
      if (which == "unseen" && v.seen) continue;
      out.push_back(v);
    }
  } else {
    std::set<std::string> wanted;
    for (const std::string& id : SplitComma(which)) {
      bool known = std::any_of(all.begin(), all.end(), [&](const EvalVariation& v) { return v.id == id; });
      if (!known) return InvalidArgumentError("unknown variation '" + id + "' (see configs/tasks.json)");
      wanted.insert(id);
    }
    for (const EvalVariation& v : all) {
      if (wanted.count(v.id)) out.push_back(v);
    }
  }
  if (!Trim(families).empty()) {
    std::set<std::string> wanted;
    for (const std::string& f : SplitComma(families)) {
      bool known =
          std::any_of(all.begin(), all.end(), [&](const EvalVariation& v) { return Lower(v.task_family) == Lower(f); });
      if (!known) return InvalidArgumentError("unknown task family '" + f + "'");
      wanted.insert(Lower(f));
    }
    std::erase_if(out, [&](const EvalVariation& v) { return !wanted.count(Lower(v.task_family)); });
  }
  if (out.empty()) return InvalidArgumentError("the selection has no variations");
  return out;
}

int CommandSteps(const EvalVariation& v, const std::vector<EvalVariation>& all) {
  if (!v.behaviors.empty()) return static_cast<int>(v.behaviors.size());
  int most = 0;
  for (const EvalVariation& o : all) {
    if (o.task_family == v.task_family && o.expressible) most = std::max(most, static_cast<int>(o.behaviors.size()));
  }
  return most > 0 ? most : 4;
}

uint64_t EpisodeSeed(uint64_t seed_base, const EvalVariation& v, int episode) {
  return seed_base + 1000ull * static_cast<uint64_t>(v.index) + static_cast<uint64_t>(episode);
}

bool JobSuccess(const nlohmann::json& job, std::string* reason) {
  reason->clear();
  if (!job.is_object()) {
    *reason = "no job record";
    return false;
  }
  const std::string status = job.value("status", "");
  const nlohmann::json& err = job.contains("error") ? job["error"] : nlohmann::json();
  std::string message = err.is_object() ? err.value("message", "") : "";
  if (message.empty() && err.is_object()) message = err.value("code", "");
  // "succeeded" is verified by the check; "executed" had none; "failed" with verification_failed
  // ran every step and the check said no. The check decides all three.
  const std::string code = err.is_object() ? err.value("code", "") : "";
  if (status == "succeeded" || status == "executed" || (status == "failed" && code == "verification_failed")) {
    const nlohmann::json& check = job.contains("check") ? job["check"] : nlohmann::json();
    if (!check.is_object()) {
      *reason = "no success check (the gateway has no sim)";
      return false;
    }
    if (check.contains("error")) {
      *reason = check["error"].is_string() ? check["error"].get<std::string>() : check["error"].dump();
      return false;
    }
    *reason = check.value("reason", "");
    return check.value("success", false);
  }
  if (status == "failed") {
    *reason = message.empty() ? "the job failed" : message;
  } else if (status == "cancelled") {
    *reason = "cancelled: " + message;
  } else {
    *reason = "the job ended in state '" + status + "'";
  }
  return false;
}

std::string FailureCategory(const nlohmann::json& job, const SceneChange& change, const EvalVariation& v,
                            const std::vector<EvalVariation>& all) {
  if (!job.is_object()) return "service error";
  const std::string status = job.value("status", "");
  const nlohmann::json& err = job.contains("error") ? job["error"] : nlohmann::json();
  const std::string code = err.is_object() ? err.value("code", "") : "";
  const std::string message = err.is_object() ? err.value("message", "") : "";
  if (status != "succeeded" && status != "executed" && code != "verification_failed") {
    if (code == "infeasible") return "planner refusal";
    if (message.rfind("actor: Predict failed (invalid_argument", 0) == 0) return "instruction rejected";
    if (message.rfind("bridge: Execute failed (failed_precondition", 0) == 0) return "unreachable pose";
    return "service error";
  }
  const nlohmann::json& check = job.contains("check") ? job["check"] : nlohmann::json();
  if (!check.is_object() || check.contains("error")) return "service error";
  const std::string reason = check.value("reason", "");
  if (reason.find("not lifted") != std::string::npos || reason.find("is not held") != std::string::npos) {
    return "not lifted";
  }
  if (!change.known) return "other";
  // The objects the command involves: those it names, those its behaviors name, and the
  // family's instruments (named by every seen breakdown of the family but not its command:
  // the bowl of Cover, the tool of Hit, the cover of Close).
  std::set<std::string> expected = Named({Arguments(v.command)}, change.objects);
  for (const std::string& o : Named(v.behaviors, change.objects)) expected.insert(o);
  bool first = true;
  std::set<std::string> instruments;
  bool family_picks = false;
  for (const EvalVariation& o : all) {
    if (o.task_family != v.task_family || !o.expressible) continue;
    for (const std::string& b : o.behaviors) family_picks |= b.rfind("get ", 0) == 0;
    if (!o.seen) continue;
    std::set<std::string> extra = Named(o.behaviors, change.objects);
    for (const std::string& n : Named({Arguments(o.command)}, change.objects)) extra.erase(n);
    if (first) {
      instruments = extra;
      first = false;
    } else {
      std::set<std::string> both;
      std::set_intersection(instruments.begin(), instruments.end(), extra.begin(), extra.end(),
                            std::inserter(both, both.begin()));
      instruments = both;
    }
  }
  expected.insert(instruments.begin(), instruments.end());
  for (const std::string& m : change.moved) {
    if (!expected.count(m)) return "wrong object";
  }
  if (change.moved.empty() && family_picks) return "not lifted";
  return "other";
}

EvalRates ComputeRates(const std::vector<EpisodeResult>& episodes) {
  Count seen, unseen, nonexp;
  for (const EpisodeResult& e : episodes) {
    if (!e.expressible) {
      nonexp.Add(e.success);
    } else if (e.seen) {
      seen.Add(e.success);
    } else {
      unseen.Add(e.success);
    }
  }
  return {Rate(seen), Rate(unseen), Rate(nonexp), seen.n, unseen.n, nonexp.n};
}

std::string RenderTable(const EvalRun& run) {
  std::map<std::string, Count> seen, unseen;
  Count nonexp_seen, nonexp_unseen, all_seen, all_unseen;
  std::vector<std::string> nonexp_ids;
  for (const EpisodeResult& e : run.episodes) {
    if (!e.expressible) {
      (e.seen ? nonexp_seen : nonexp_unseen).Add(e.success);
      if (std::find(nonexp_ids.begin(), nonexp_ids.end(), e.variation) == nonexp_ids.end()) {
        nonexp_ids.push_back(e.variation);
      }
      continue;
    }
    (e.seen ? seen : unseen)[e.task_family].Add(e.success);
    (e.seen ? all_seen : all_unseen).Add(e.success);
  }
  std::vector<std::string> order = run.family_order;
  for (const EpisodeResult& e : run.episodes) {
    if (std::find(order.begin(), order.end(), e.task_family) == order.end()) order.push_back(e.task_family);
  }
  std::ostringstream out;
  out << "| Task (" << run.policy << ") | Seen | Unseen |\n|---|---|---|\n";
  for (const std::string& f : order) {
    if (!seen.count(f) && !unseen.count(f)) continue;
    out << "| " << f << " | " << Percent(seen[f].ok, seen[f].n) << " | " << Percent(unseen[f].ok, unseen[f].n)
        << " |\n";
  }
  if (nonexp_seen.n + nonexp_unseen.n > 0) {
    out << "| Not expressible | " << Percent(nonexp_seen.ok, nonexp_seen.n) << " | "
        << Percent(nonexp_unseen.ok, nonexp_unseen.n) << " |\n";
  }
  out << "| **Average** | " << Percent(all_seen.ok, all_seen.n) << " | " << Percent(all_unseen.ok, all_unseen.n)
      << " |\n";
  out << "\nAverage = over episodes; \"Not expressible\" (excluded from the averages)";
  if (nonexp_ids.empty()) {
    out << ": none in this run.\n";
  } else {
    out << ": ";
    for (size_t i = 0; i < nonexp_ids.size(); ++i) out << (i ? ", " : "") << nonexp_ids[i];
    out << ".\n";
  }
  return out.str();
}

std::string RenderCsv(const EvalRun& run) {
  std::ostringstream out;
  out << "policy,variation,task_family,seen,expressible,seed,success,reason,steps,seconds\n";
  for (const EpisodeResult& e : run.episodes) {
    char secs[32];
    std::snprintf(secs, sizeof(secs), "%.3f", e.seconds);
    out << CsvField(run.policy) << ',' << CsvField(e.variation) << ',' << CsvField(e.task_family) << ','
        << (e.seen ? "true" : "false") << ',' << (e.expressible ? "true" : "false") << ',' << e.seed << ','
        << (e.success ? "true" : "false") << ',' << CsvField(e.reason) << ',' << e.steps << ',' << secs << '\n';
  }
  return out.str();
}

std::map<std::string, int> FailureCounts(const std::vector<EpisodeResult>& episodes) {
  std::map<std::string, int> counts;
  for (const std::string& c : FailureCategories()) counts[c] = 0;
  for (const EpisodeResult& e : episodes) {
    if (!e.success) ++counts[e.category.empty() ? "other" : e.category];
  }
  return counts;
}

std::string RenderFailures(const std::vector<EpisodeResult>& episodes) {
  std::map<std::string, std::map<std::string, int>> reasons;
  int failed = 0;
  for (const EpisodeResult& e : episodes) {
    if (e.success) continue;
    ++failed;
    ++reasons[e.category.empty() ? "other" : e.category][e.reason];
  }
  std::ostringstream out;
  out << "failures: " << failed << " of " << episodes.size() << " episodes\n";
  auto counts = FailureCounts(episodes);
  for (const std::string& c : FailureCategories()) {
    char line[64];
    std::snprintf(line, sizeof(line), "  %-21s %4d", c.c_str(), counts[c]);
    out << line;
    if (counts[c] > 0) {
      const auto& r = reasons[c];
      auto top = std::max_element(r.begin(), r.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
      std::string text = top->first;
      if (text.size() > 120) text = text.substr(0, 117) + "...";
      out << "  e.g. " << text << " (x" << top->second << ")";
    }
    out << '\n';
  }
  return out.str();
}

nlohmann::json RenderSummary(const EvalRun& run) {
  const EvalRates r = ComputeRates(run.episodes);
  std::map<std::string, std::pair<Count, Count>> families;
  std::map<std::string, Count> variations;
  std::vector<std::string> variation_order;
  std::map<std::string, const EpisodeResult*> first;
  for (const EpisodeResult& e : run.episodes) {
    if (e.expressible) (e.seen ? families[e.task_family].first : families[e.task_family].second).Add(e.success);
    if (!variations.count(e.variation)) {
      variation_order.push_back(e.variation);
      first[e.variation] = &e;
    }
    variations[e.variation].Add(e.success);
  }
  nlohmann::json fam = nlohmann::json::array();
  for (const std::string& f : run.family_order) {
    if (!families.count(f)) continue;
    const auto& [s, u] = families[f];
    fam.push_back({{"task_family", f},
                   {"seen", {{"success", FractionJson(Rate(s))}, {"episodes", s.n}}},
                   {"unseen", {{"success", FractionJson(Rate(u))}, {"episodes", u.n}}}});
  }
  nlohmann::json vars = nlohmann::json::array();
  for (const std::string& id : variation_order) {
    const EpisodeResult* e = first[id];
    vars.push_back({{"variation", id},
                    {"task_family", e->task_family},
                    {"seen", e->seen},
                    {"expressible", e->expressible},
                    {"success", FractionJson(Rate(variations[id]))},
                    {"episodes", variations[id].n}});
  }
  const size_t n = run.episodes.size();
  return {{"policy", run.policy},
          {"model", run.model},
          {"episodes_per_variation", run.episodes_per_variation},
          {"seed_base", run.seed_base},
          {"started_utc", run.started_utc},
          {"machine", run.machine},
          {"total_seconds", run.total_seconds},
          {"seconds_per_episode", n ? run.total_seconds / static_cast<double>(n) : 0.0},
          {"episodes", n},
          {"seen_success", FractionJson(r.seen)},
          {"seen_episodes", r.seen_n},
          {"unseen_success", FractionJson(r.unseen)},
          {"unseen_episodes", r.unseen_n},
          {"not_expressible_success", FractionJson(r.not_expressible)},
          {"not_expressible_episodes", r.not_expressible_n},
          {"families", fam},
          {"variations", vars},
          {"failures", FailureCounts(run.episodes)}};
}

std::string ContractLine(const std::vector<EpisodeResult>& episodes) {
  const EvalRates r = ComputeRates(episodes);
  return "seen_success=" + Fraction(r.seen) + " unseen_success=" + Fraction(r.unseen) +
         " episodes=" + std::to_string(episodes.size());
}

}  // namespace behact::tools
