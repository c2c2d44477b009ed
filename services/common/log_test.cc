#include "services/common/log.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace behact::log {
namespace {

TEST(LogTest, TextLinesCarryServiceEventAndFields) {
  ASSERT_TRUE(Init("brain", "info", "text").ok());
  testing::internal::CaptureStderr();
  Info("plan_done", {{"command", "put the poker in the box"}, {"behaviors", 3}, {"ok", true}});
  Debug("hidden");
  const std::string out = testing::internal::GetCapturedStderr();
  EXPECT_NE(out.find(" info brain plan_done command=\"put the poker in the box\" behaviors=3 ok=true"),
            std::string::npos)
      << out;
  EXPECT_EQ(out.find("hidden"), std::string::npos);
}

TEST(LogTest, JsonLinesParse) {
  ASSERT_TRUE(Init("actor", "debug", "json").ok());
  testing::internal::CaptureStderr();
  Warn("queue_full", {{"depth", int64_t{64}}, {"latency_ms", 1.5}});
  const std::string out = testing::internal::GetCapturedStderr();
  auto j = nlohmann::json::parse(out.substr(0, out.find('\n')));
  EXPECT_EQ(j["service"], "actor");
  EXPECT_EQ(j["event"], "queue_full");
  EXPECT_EQ(j["level"], "warn");
  EXPECT_EQ(j["depth"], 64);
  EXPECT_DOUBLE_EQ(j["latency_ms"].get<double>(), 1.5);
  ASSERT_TRUE(Init("test", "info", "text").ok());
}

TEST(LogTest, BadSettingsAreRejected) {
  EXPECT_FALSE(Init("x", "verbose", "text").ok());
  EXPECT_FALSE(Init("x", "info", "xml").ok());
}

}  // namespace
}  // namespace behact::log
