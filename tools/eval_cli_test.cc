// `behact eval` as a process: the real stack on loopback, the sim's expert acting
// (--expert-actions, the harness's own plumbing check), the contract line last on stdout,
// the output files, and the exit codes. Skips until the service binaries are built.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

namespace {

std::string BinDir() {
  const char* b = std::getenv("BEHACT_BIN");
  return b ? b : "build/bin";
}

/// Runs `behact eval ARGS` with stderr into `log`; returns the exit code, stdout in *out.
int Eval(const std::string& args, const std::string& log, std::string* out) {
  const std::string cmd = "timeout 240 " + BinDir() + "/behact eval " + args + " 2>" + log;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return -1;
  char buf[4096];
  size_t n;
  out->clear();
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out->append(buf, n);
  int status = pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string LastLine(const std::string& s) {
  std::string t = s;
  while (!t.empty() && t.back() == '\n') t.pop_back();
  size_t nl = t.rfind('\n');
  return nl == std::string::npos ? t : t.substr(nl + 1);
}

bool StackBuilt() {
  for (const char* b : {"behact", "behact-sim", "behact-bridge", "behact-actor", "behact-brain", "behact-gateway"}) {
    if (access((BinDir() + "/" + b).c_str(), X_OK) != 0) return false;
  }
  return true;
}

TEST(EvalCli, ExpertPlumbingCheckEndsWithTheContractLineAndWritesTheFiles) {
  if (!StackBuilt()) GTEST_SKIP() << "service binaries not built";
  const std::string dir = ::testing::TempDir() + "/behact_eval_cli_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  std::string out;
  int rc =
      Eval("--expert-actions --episodes 1 --variations put_in/poker_box,cover/poker --out " + dir, dir + ".log", &out);
  std::ifstream log(dir + ".log");
  std::stringstream err;
  err << log.rdbuf();
  ASSERT_EQ(rc, 0) << out << err.str();
  EXPECT_EQ(LastLine(out), "seen_success=1.0000 unseen_success=nan episodes=2") << out << err.str();
  EXPECT_NE(out.find("| Put in | 100.0% (1/1) | - |"), std::string::npos) << out;
  EXPECT_NE(out.find("| Not expressible | - | 0.0% (0/1) |"), std::string::npos) << out;
  EXPECT_NE(out.find("planner refusal          1"), std::string::npos) << out;
  EXPECT_NE(err.str().find("[1/2] put_in/poker_box seed=100000 success steps=3"), std::string::npos) << err.str();

  std::ifstream csv(dir + "/expert_check_episodes.csv");
  std::string header, row1, row2, extra;
  std::getline(csv, header);
  std::getline(csv, row1);
  std::getline(csv, row2);
  EXPECT_EQ(header, "policy,variation,task_family,seen,expressible,seed,success,reason,steps,seconds");
  EXPECT_EQ(row1.rfind("expert_check,put_in/poker_box,Put in,true,true,100000,true,", 0), 0u) << row1;
  EXPECT_EQ(row2.rfind("expert_check,cover/poker,Cover,false,false,130000,false,", 0), 0u) << row2;
  EXPECT_FALSE(std::getline(csv, extra));
  auto summary = nlohmann::json::parse(std::ifstream(dir + "/expert_check_summary.json"), nullptr, false);
  ASSERT_TRUE(summary.is_object());
  EXPECT_EQ(summary["seen_success"], 1.0);
  EXPECT_TRUE(summary["unseen_success"].is_null());
  EXPECT_TRUE(std::filesystem::exists(dir + "/expert_check_table.md"));
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// --supervise expert with a judge that finds every proposal wrong, then with the correction budget
// spent: the decisions reach the gateway, the counts add up, and the gateway records the episodes.
TEST(EvalCli, SupervisedByTheExpertReplacesTheStepsItJudgesWrongWithinTheBudget) {
  if (!StackBuilt()) GTEST_SKIP() << "service binaries not built";
  if (access("models/behact_cpu.pt", R_OK) != 0) GTEST_SKIP() << "models/behact_cpu.pt is not present";
  const std::string dir = ::testing::TempDir() + "/behact_eval_supervise_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  std::string out;
  int rc = Eval("--variations hit/poker --episodes 1 --threads 1 --supervise expert --judge-cm 0.001 "
                "--corrections-dir " + dir + "/corrections --out " + dir + "/strict",
                dir + ".log", &out);
  ASSERT_EQ(rc, 0) << out << ReadAll(dir + ".log");
  EXPECT_NE(LastLine(out).find(" corrected_steps=2 accepted_steps=0 unjudged_steps=0"), std::string::npos) << out;
  EXPECT_NE(ReadAll(dir + ".log").find("replaced by the expert: target"), std::string::npos);
  auto summary = nlohmann::json::parse(std::ifstream(dir + "/strict/behact_summary.json"), nullptr, false);
  ASSERT_TRUE(summary.is_object());
  EXPECT_EQ(summary["supervision"]["corrected_steps"], 2);
  auto index = nlohmann::json::parse(std::ifstream(dir + "/corrections/index.json"), nullptr, false);
  ASSERT_TRUE(index.is_object()) << ReadAll(dir + ".log");
  ASSERT_EQ(index["episodes"].size(), 1u);
  auto episode = nlohmann::json::parse(
      std::ifstream(dir + "/corrections/" + index["episodes"][0].get<std::string>() + "/episode.json"), nullptr,
      false);
  ASSERT_TRUE(episode.is_object());
  ASSERT_EQ(episode["keyframes"].size(), 2u);
  for (const auto& k : episode["keyframes"]) EXPECT_EQ(k.value("correction", false), true) << k.dump();

  rc = Eval("--variations hit/poker --episodes 1 --threads 1 --supervise expert --judge-cm 0.001 --max-corrections 0",
            dir + ".log", &out);
  ASSERT_EQ(rc, 0) << out << ReadAll(dir + ".log");
  EXPECT_NE(LastLine(out).find(" corrected_steps=0 accepted_steps=2 unjudged_steps=0"), std::string::npos) << out;
}

// A command that needs a behavior the library lacks is refused; --teach adds it over REST first.
TEST(EvalCli, TeachingABehaviorOverRestMakesItsCommandsPlannable) {
  if (!StackBuilt()) GTEST_SKIP() << "service binaries not built";
  const std::string log = ::testing::TempDir() + "/behact_eval_teach.log";
  const std::string common = "--expert-actions --tasks configs/tasks_taught.json --variations move/pink_left --episodes 1";
  std::string out;
  ASSERT_EQ(Eval(common, log, &out), 0) << ReadAll(log);
  EXPECT_EQ(LastLine(out), "seen_success=0.0000 unseen_success=nan episodes=1") << out;
  EXPECT_NE(ReadAll(log).find("the library has no 'get pink block'"), std::string::npos) << ReadAll(log);
  ASSERT_EQ(Eval(common + " --teach configs/teach_get_pink_block.json", log, &out), 0) << ReadAll(log);
  EXPECT_EQ(LastLine(out), "seen_success=1.0000 unseen_success=nan episodes=1") << out << ReadAll(log);
  EXPECT_NE(ReadAll(log).find("taught behaviors get pink block"), std::string::npos) << ReadAll(log);

  // A teaching file the gateway refuses (an empty description) stops the run with the field named.
  const std::string bad = ::testing::TempDir() + "/behact_eval_teach_bad.json";
  std::ofstream(bad) << R"({"behaviors": [{"name": "get purple block", "description": ""}]})";
  EXPECT_EQ(Eval(common + " --teach " + bad, log, &out), 1);
  EXPECT_NE(ReadAll(log).find("description"), std::string::npos) << ReadAll(log);
}

TEST(EvalCli, BadFlagsExit2AndAMissingModelExits1) {
  if (!StackBuilt()) GTEST_SKIP() << "service binaries not built";
  const std::string log = ::testing::TempDir() + "/behact_eval_cli_flags.log";
  std::string out;
  EXPECT_EQ(Eval("--policy nope", log, &out), 2);
  EXPECT_EQ(Eval("--episodes 0", log, &out), 2);
  EXPECT_EQ(Eval("--variations put_in/nope", log, &out), 2);
  EXPECT_EQ(Eval("--frobnicate", log, &out), 2);
  EXPECT_EQ(Eval("--corrections-dir /tmp/x", log, &out), 2);  // without --supervise
  EXPECT_EQ(Eval("--supervise expert --policy peract", log, &out), 2);
  EXPECT_EQ(Eval("--supervise person", log, &out), 2);
  EXPECT_EQ(Eval("--teach /nonexistent/teach.json", log, &out), 2);
  EXPECT_EQ(Eval("--policy c2farm --model /nonexistent/model.pt", log, &out), 1);
  EXPECT_EQ(Eval("--help", log, &out), 0);
  EXPECT_NE(out.find("--policy behact|peract|c2farm"), std::string::npos);
}

}  // namespace
