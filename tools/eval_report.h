#pragma once
/// The pure parts of `behact eval`: which variations run with which seeds, how an episode's
/// job record becomes a success and a reason, the coarse failure categories, and the
/// Table I-shaped outputs (markdown table, CSV, summary JSON, the final contract line).
/// No I/O; plain values; thread-compatible.

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/common/status.h"

namespace behact::tools {

/// One entry of configs/tasks.json `variations`.
struct EvalVariation {
  int index = 0;            ///< position in tasks.json; episode seeds derive from it
  std::string id;           ///< "put_in/poker_box"
  std::string task_family;  ///< "Put in"
  std::string command;      ///< "put the poker in the box"
  bool seen = false;
  bool expressible = true;
  std::vector<std::string> behaviors;  ///< the expert breakdown; empty when not expressible
};

/// The variations of a parsed tasks.json; INVALID_ARGUMENT naming the entry for a malformed one.
StatusOr<std::vector<EvalVariation>> ParseEvalVariations(const nlohmann::json& tasks);

/// `which`: "seen", "unseen", "all" or a comma-separated list of ids; `families`: empty (all)
/// or a comma-separated list of task families ("Put in,Stack", case-insensitive). Keeps the
/// file's order. INVALID_ARGUMENT naming an unknown id or family, or an empty selection.
StatusOr<std::vector<EvalVariation>> SelectEvalVariations(const std::vector<EvalVariation>& all,
                                                          const std::string& which, const std::string& families);

/// Steps of a command-conditioned (baseline) episode: the variation's number of behaviors; for
/// one the library cannot express, the most behaviors of any expressible variation of the
/// same family (4 when there is none).
int CommandSteps(const EvalVariation& v, const std::vector<EvalVariation>& all);

/// seed_base + 1000 * v.index + episode.
uint64_t EpisodeSeed(uint64_t seed_base, const EvalVariation& v, int episode);

/// Which scene objects moved during an episode (from SimControl scene states).
struct SceneChange {
  bool known = false;                ///< false when the states could not be read
  std::vector<std::string> objects;  ///< every object in the scene
  std::vector<std::string> moved;    ///< displaced more than 2 cm, or held at the end
};

/// Success and reason from a terminal job (GET /v1/commands/{id}): success only when the job
/// `succeeded` and the sim's check says so (a job that ran every step, `executed` or `failed`
/// with code verification_failed, takes the check's reason); the reason is the check's reason, or the job's
/// error message ("actor: Predict failed ...") when it failed.
bool JobSuccess(const nlohmann::json& job, std::string* reason);

/// Coarse failure categories, in report order.
inline const std::vector<std::string>& FailureCategories() {
  static const std::vector<std::string> k = {
      "wrong object",  "not lifted", "unreachable pose", "planner refusal", "instruction rejected",
      "service error", "other"};
  return k;
}

/// The category of a failed episode: "planner refusal" (the brain answered infeasible),
/// "instruction rejected" (the actor could not encode the instruction), "unreachable pose"
/// (the bridge refused the predicted target), "service error" (any other failed call,
/// cancel or timeout), and for an episode that ran to the end without success: "wrong object"
/// (an object the command does not involve moved), "not lifted" (the check says so, or no
/// object moved in a task that picks one up), else "other".
std::string FailureCategory(const nlohmann::json& job, const SceneChange& change, const EvalVariation& v,
                            const std::vector<EvalVariation>& all);

/// One evaluated episode (one CSV row).
struct EpisodeResult {
  std::string variation, task_family;
  bool seen = false, expressible = true;
  uint64_t seed = 0;
  bool success = false;
  std::string reason;
  std::string category;  ///< empty on success
  int steps = 0;         ///< steps executed to the end
  double seconds = 0;    ///< reset to terminal state
  int corrected_steps = 0;  ///< `behact eval --supervise`: steps the expert replaced
};

struct EvalRun {
  std::string policy;  ///< behact, peract or c2farm
  std::string model;   ///< the checkpoint path
  int episodes_per_variation = 0;
  uint64_t seed_base = 0;
  std::string started_utc;  ///< ISO 8601
  std::string machine;      ///< host description
  double total_seconds = 0;
  std::vector<std::string> family_order;  ///< task families in tasks.json order
  std::vector<EpisodeResult> episodes;
};

/// Success fractions; NaN when no episode counts.
struct EvalRates {
  double seen = 0, unseen = 0, not_expressible = 0;
  int seen_n = 0, unseen_n = 0, not_expressible_n = 0;
};
/// seen: expressible seen episodes; unseen: expressible unseen episodes; not_expressible:
/// the others (reported apart, like the paper's Cover row).
EvalRates ComputeRates(const std::vector<EpisodeResult>& episodes);

/// Markdown: rows = task families (seen / unseen success %, with counts), a "Not expressible"
/// row and an "Average" row (over episodes).
std::string RenderTable(const EvalRun& run);
/// Header plus one row per episode: policy,variation,task_family,seen,expressible,seed,success,
/// reason,steps,seconds (RFC 4180 quoting).
std::string RenderCsv(const EvalRun& run);
nlohmann::json RenderSummary(const EvalRun& run);
/// Count of failures per category, every category present.
std::map<std::string, int> FailureCounts(const std::vector<EpisodeResult>& episodes);
/// "failures: K of N episodes" then one line per category with its count and commonest reason.
std::string RenderFailures(const std::vector<EpisodeResult>& episodes);
/// `seen_success=<fraction> unseen_success=<fraction> episodes=<count>` (fractions with 4
/// decimals, "nan" when none counted), no newline.
std::string ContractLine(const std::vector<EpisodeResult>& episodes);

}  // namespace behact::tools
