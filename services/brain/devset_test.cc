// Exact-sequence accuracy of the embedded planner on the dev set, per category, against the
// dev set's bars. Prints every miss so that a regression is easy to read.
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

}  // namespace
}  // namespace behact::brain
