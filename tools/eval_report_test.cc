// `behact eval`'s pure parts: selection, seeds, steps, success, failure categories, outputs.
#include "tools/eval_report.h"

#include <gtest/gtest.h>

#include <cmath>

namespace behact::tools {
namespace {

using nlohmann::json;

json Tasks() {
  return json::parse(R"({"variations": [
    {"id": "put_in/poker_box", "task_family": "Put in", "command": "put the poker in the box", "seen": true,
     "expressible": true, "behaviors": ["get poker", "pull up", "drop box"]},
    {"id": "cover/oil", "task_family": "Cover", "command": "cover the oil", "seen": true, "expressible": true,
     "behaviors": ["get bowl", "pull up", "above oil", "drop oil"]},
    {"id": "put_in/oil_box", "task_family": "Put in", "command": "put the oil in the box", "seen": false,
     "expressible": true, "behaviors": ["get oil", "pull up", "drop box"]},
    {"id": "cover/poker", "task_family": "Cover", "command": "cover the poker", "seen": false,
     "expressible": false, "behaviors": []}
  ]})");
}

TEST(EvalReport, SelectsVariationsAndDerivesSeedsAndSteps) {
  auto all = ParseEvalVariations(Tasks());
  ASSERT_TRUE(all.ok()) << all.status().ToString();
  ASSERT_EQ(all->size(), 4u);
  EXPECT_EQ(SelectEvalVariations(*all, "all", "")->size(), 4u);
  EXPECT_EQ(SelectEvalVariations(*all, "seen", "")->size(), 2u);
  auto unseen_cover = SelectEvalVariations(*all, "unseen", "cover");
  ASSERT_TRUE(unseen_cover.ok());
  ASSERT_EQ(unseen_cover->size(), 1u);
  EXPECT_EQ((*unseen_cover)[0].id, "cover/poker");
  auto ids = SelectEvalVariations(*all, "cover/oil, put_in/poker_box", "");
  ASSERT_TRUE(ids.ok());
  ASSERT_EQ(ids->size(), 2u);
  EXPECT_EQ((*ids)[0].id, "put_in/poker_box") << "the file's order is kept";
  EXPECT_FALSE(SelectEvalVariations(*all, "put_in/nope", "").ok());
  EXPECT_FALSE(SelectEvalVariations(*all, "all", "Juggle").ok());
  EXPECT_FALSE(SelectEvalVariations(*all, "seen", "Put in,Stack").ok()) << "Stack is unknown here";

  EXPECT_EQ(EpisodeSeed(100000, (*all)[2], 3), 102003u);
  EXPECT_EQ(CommandSteps((*all)[0], *all), 3);
  EXPECT_EQ(CommandSteps((*all)[3], *all), 4) << "the longest expressible breakdown of its family";
  EXPECT_FALSE(ParseEvalVariations(json::parse(R"({"variations": [{"id": 1}]})")).ok());
}

TEST(EvalReport, JudgesJobsAndCategorisesFailures) {
  auto all = *ParseEvalVariations(Tasks());
  const EvalVariation& put = all[0];
  std::string reason;
  json ok = {{"status", "succeeded"}, {"check", {{"success", true}, {"reason", "the poker is in the box"}}}};
  EXPECT_TRUE(JobSuccess(ok, &reason));
  EXPECT_EQ(reason, "the poker is in the box");

  json refused = {{"status", "failed"},
                  {"error", {{"code", "infeasible"}, {"message", "infeasible: no 'above poker'"}}}};
  EXPECT_FALSE(JobSuccess(refused, &reason));
  EXPECT_EQ(reason, "infeasible: no 'above poker'");
  EXPECT_EQ(FailureCategory(refused, {}, all[3], all), "planner refusal");
  // The category comes from the error's code, not from its text.
  json worded = {{"status", "failed"}, {"error", {{"code", "unavailable"}, {"message", "infeasible: brain down"}}}};
  EXPECT_EQ(FailureCategory(worded, {}, all[3], all), "service error");
  json vocab = {
      {"status", "failed"},
      {"error", {{"code", "internal"}, {"message", "actor: Predict failed (invalid_argument): unknown word 'put'"}}}};
  EXPECT_EQ(FailureCategory(vocab, {}, put, all), "instruction rejected");
  json unreachable = {{"status", "failed"},
                      {"error", {{"message", "bridge: Execute failed (failed_precondition): target is unreachable"}}}};
  EXPECT_EQ(FailureCategory(unreachable, {}, put, all), "unreachable pose");
  json down = {{"status", "failed"}, {"error", {{"message", "actor: Predict failed (unavailable: ...)"}}}};
  EXPECT_EQ(FailureCategory(down, {}, put, all), "service error");
  EXPECT_EQ(FailureCategory(nullptr, {}, put, all), "service error");

  json missed = {{"status", "failed"},
                 {"error", {{"code", "verification_failed"}, {"message", "sim: the task is not done: ..."}}},
                 {"check", {{"success", false}, {"reason", "poker is not inside the box"}}}};
  EXPECT_FALSE(JobSuccess(missed, &reason));
  EXPECT_EQ(reason, "poker is not inside the box") << "the check's reason, not the job's error";
  json unverified = {{"status", "executed"}, {"check", {{"error", "sim: CheckSuccess failed"}}}};
  EXPECT_FALSE(JobSuccess(unverified, &reason));
  EXPECT_EQ(reason, "sim: CheckSuccess failed");
  EXPECT_EQ(FailureCategory(unverified, {}, put, all), "service error");
  SceneChange wrong{true, {"poker", "box", "nuts", "bowl"}, {"nuts"}};
  EXPECT_EQ(FailureCategory(missed, wrong, put, all), "wrong object");
  SceneChange nothing{true, {"poker", "box", "nuts"}, {}};
  EXPECT_EQ(FailureCategory(missed, nothing, put, all), "not lifted");
  SceneChange right{true, {"poker", "box", "nuts"}, {"poker"}};
  EXPECT_EQ(FailureCategory(missed, right, put, all), "other");
  // The bowl is Cover's instrument: moving it is not the wrong object.
  json not_covered = {{"status", "failed"},
                      {"error", {{"code", "verification_failed"}}},
                      {"check", {{"success", false}, {"reason", "the bowl does not cover"}}}};
  SceneChange bowl{true, {"bowl", "oil", "poker"}, {"bowl"}};
  EXPECT_EQ(FailureCategory(not_covered, bowl, all[1], all), "other");
  // The verb of "cover the oil" does not name the cover (the lid object).
  SceneChange cover{true, {"bowl", "oil", "cover"}, {"cover"}};
  EXPECT_EQ(FailureCategory(not_covered, cover, all[1], all), "wrong object");
}

TEST(EvalReport, RendersTableCsvSummaryAndTheContractLine) {
  EvalRun run;
  run.policy = "behact";
  run.model = "models/behact_cpu.pt";
  run.episodes_per_variation = 2;
  run.family_order = {"Put in", "Cover"};
  run.episodes = {
      {"put_in/poker_box", "Put in", true, true, 100000, true, "the poker is in the box", "", 3, 1.5},
      {"put_in/poker_box", "Put in", true, true, 100001, false, "poker is not inside the box, \"really\"", "other", 3,
       1.5},
      {"put_in/oil_box", "Put in", false, true, 102000, true, "ok", "", 3, 1.0},
      {"cover/poker", "Cover", false, false, 103000, false, "infeasible: no 'above poker'", "planner refusal", 0, 0.1},
  };
  EXPECT_EQ(ContractLine(run.episodes), "seen_success=0.5000 unseen_success=1.0000 episodes=4");
  const std::string table = RenderTable(run);
  EXPECT_NE(table.find("| Put in | 50.0% (1/2) | 100.0% (1/1) |"), std::string::npos) << table;
  EXPECT_NE(table.find("| Not expressible | - | 0.0% (0/1) |"), std::string::npos) << table;
  EXPECT_NE(table.find("| **Average** | 50.0% (1/2) | 100.0% (1/1) |"), std::string::npos) << table;
  EXPECT_EQ(table.find("| Cover |"), std::string::npos) << "no expressible Cover episode in this run";
  const std::string csv = RenderCsv(run);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "policy,variation,task_family,seen,expressible,seed,success,reason,steps,seconds");
  EXPECT_NE(csv.find("behact,put_in/poker_box,Put in,true,true,100001,false,\"poker is not inside the box, "
                     "\"\"really\"\"\",3,1.500"),
            std::string::npos)
      << csv;
  json summary = RenderSummary(run);
  EXPECT_EQ(summary["seen_success"], 0.5);
  EXPECT_EQ(summary["not_expressible_episodes"], 1);
  EXPECT_EQ(summary["failures"]["planner refusal"], 1);
  EXPECT_EQ(summary["failures"]["wrong object"], 0);
  const std::string failures = RenderFailures(run.episodes);
  EXPECT_NE(failures.find("failures: 2 of 4 episodes"), std::string::npos) << failures;

  std::vector<EpisodeResult> only_unseen = {run.episodes[2]};
  EXPECT_EQ(ContractLine(only_unseen), "seen_success=nan unseen_success=1.0000 episodes=1");
  EXPECT_TRUE(std::isnan(ComputeRates(only_unseen).seen));
}

}  // namespace
}  // namespace behact::tools
