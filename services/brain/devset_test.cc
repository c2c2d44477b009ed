// Exact-sequence accuracy of the embedded planner on the dev sets, per category, against the
// dev sets' bars. Prints every miss so that a regression is easy to read.
//
// devset.json: the paper's commands, substitutions, paraphrases, infeasible commands, typos.
// devset_free.json / devset_free_heldout.json: free-form commands (composition, outcome
// goals, indirect requests, near-misses to refuse). The planner is tuned on the first; the
// held-out part is scored and printed, with only a looser floor asserted.
#include <cstdio>
#include <map>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "services/brain/embedded_planner.h"
#include "services/brain/knowledge_base.h"
#include "services/common/config.h"

namespace behact::brain {
namespace {

TEST(DevsetTest, EmbeddedPlannerMeetsTheBars) {
  auto kb = KnowledgeBase::LoadFile(ResolveProjectPath("configs/knowledge_base.json"));
  ASSERT_TRUE(kb.ok()) << kb.status().ToString();
  auto dev = LoadJsonFile(ResolveProjectPath("services/brain/testdata/devset.json"));
  ASSERT_TRUE(dev.ok()) << dev.status().ToString();
  EmbeddedPlanner planner(*kb);

  std::map<std::string, std::pair<int, int>> tally;  // category -> (correct, total)
  for (const auto& item : (*dev)["items"]) {
    const std::string category = item["category"];
    const std::string command = item["command"];
    PlanInput in;
    in.command = command;
    auto out = planner.Plan(in);
    bool correct;
    std::string got;
    if (!out.ok()) {
      got = out.status().ToString();
      correct = false;
    } else if (out->outcome == PlanOutcome::kInfeasible) {
      got = "infeasible: " + out->infeasible_reason;
      correct = category == "infeasible";
    } else {
      for (const auto& b : out->behaviors) got += (got.empty() ? "" : ", ") + b;
      correct = category != "infeasible" && out->behaviors == item["behaviors"].get<std::vector<std::string>>();
    }
    auto& t = tally[category];
    t.second++;
    if (correct) {
      t.first++;
    } else {
      std::printf("MISS [%s] \"%s\" -> %s\n", category.c_str(), command.c_str(), got.c_str());
    }
    // Whatever the category, a plan never leaves the library.
    if (out.ok() && out->outcome == PlanOutcome::kPlanned) {
      EXPECT_TRUE(ValidatePlan(*kb, out->behaviors).ok()) << command;
    }
  }
  for (const auto& [category, t] : tally) {
    const double acc = t.second ? static_cast<double>(t.first) / t.second : 0;
    std::printf("devset %-11s %3d/%3d = %5.1f%%\n", category.c_str(), t.first, t.second, 100 * acc);
    if ((*dev)["bars"].contains(category)) {
      EXPECT_GE(acc, (*dev)["bars"][category].get<double>()) << category;
    }
  }
}

struct FreeScore {
  std::map<std::string, std::pair<int, int>> tally;  // category -> (correct, total)
  int wrong_plans = 0;                               // a plan returned that is not the expected one
  int refusals_without_reason = 0;
  int total = 0;
};

// Scores a free-form dev set: an item with behaviors must plan to exactly them; a "refuse"
// item must be answered infeasible. A plan that differs from the expected one (or any plan
// for a "refuse" item) is a wrong plan; a refusal of a plannable item is only a miss.
FreeScore ScoreFreeSet(const std::string& path, const char* label) {
  FreeScore score;
  auto kb = KnowledgeBase::LoadFile(ResolveProjectPath("configs/knowledge_base.json"));
  EXPECT_TRUE(kb.ok()) << kb.status().ToString();
  auto dev = LoadJsonFile(ResolveProjectPath(path));
  EXPECT_TRUE(dev.ok()) << dev.status().ToString();
  if (!kb.ok() || !dev.ok()) return score;
  EmbeddedPlanner planner(*kb);
  for (const auto& item : (*dev)["items"]) {
    const std::string category = item["category"];
    const std::string command = item["command"];
    const bool refuse = category == "refuse";
    PlanInput in;
    in.command = command;
    auto out = planner.Plan(in);
    EXPECT_TRUE(out.ok()) << command << ": " << out.status().ToString();
    if (!out.ok()) continue;
    ++score.total;
    auto& t = score.tally[category];
    ++t.second;
    std::string got;
    bool correct = false;
    if (out->outcome == PlanOutcome::kInfeasible) {
      got = "infeasible: " + out->infeasible_reason;
      for (const auto& c : out->candidates) got += " | did you mean '" + c + "'";
      if (out->infeasible_reason.empty()) ++score.refusals_without_reason;
      correct = refuse;
    } else {
      for (const auto& b : out->behaviors) got += (got.empty() ? "" : ", ") + b;
      correct = !refuse && out->behaviors == item["behaviors"].get<std::vector<std::string>>();
      if (!correct) ++score.wrong_plans;
      EXPECT_TRUE(ValidatePlan(*kb, out->behaviors).ok()) << command;
      EXPECT_GT(out->confidence, 0.0) << command;
    }
    if (correct) {
      ++t.first;
    } else {
      std::printf("%s MISS [%s] \"%s\" -> %s\n", label, category.c_str(), command.c_str(), got.c_str());
    }
  }
  for (const auto& [category, t] : score.tally) {
    std::printf("%s %-11s %3d/%3d = %5.1f%%\n", label, category.c_str(), t.first, t.second,
                t.second ? 100.0 * t.first / t.second : 0.0);
  }
  std::printf("%s wrong plans %d/%d = %.1f%%; refusals without a reason: %d\n", label, score.wrong_plans, score.total,
              score.total ? 100.0 * score.wrong_plans / score.total : 0.0, score.refusals_without_reason);
  return score;
}

double Accuracy(const FreeScore& s, const std::string& category) {
  auto it = s.tally.find(category);
  return it == s.tally.end() || it->second.second == 0 ? 0 : static_cast<double>(it->second.first) / it->second.second;
}

TEST(DevsetTest, FreeFormTuningPartMeetsTheBars) {
  const FreeScore s = ScoreFreeSet("services/brain/testdata/devset_free.json", "free-tuning");
  ASSERT_GT(s.total, 0);
  EXPECT_GE(Accuracy(s, "composition"), 0.90);
  EXPECT_GE(Accuracy(s, "outcome"), 0.85);
  EXPECT_GE(Accuracy(s, "indirect"), 0.85);
  EXPECT_GE(Accuracy(s, "refuse"), 0.95);
  EXPECT_LE(static_cast<double>(s.wrong_plans) / s.total, 0.02);
  EXPECT_EQ(s.refusals_without_reason, 0);
}

// The held-out part is never tuned on: its figures are printed, and only a floor well below
// the bars is asserted, so that a regression still fails.
TEST(DevsetTest, FreeFormHeldOutPartFigures) {
  const FreeScore s = ScoreFreeSet("services/brain/testdata/devset_free_heldout.json", "free-heldout");
  ASSERT_GT(s.total, 0);
  EXPECT_GE(Accuracy(s, "composition"), 0.75);
  EXPECT_GE(Accuracy(s, "outcome"), 0.65);
  EXPECT_GE(Accuracy(s, "indirect"), 0.65);
  EXPECT_LE(static_cast<double>(s.wrong_plans) / s.total, 0.05);
  EXPECT_EQ(s.refusals_without_reason, 0);
}

}  // namespace
}  // namespace behact::brain
