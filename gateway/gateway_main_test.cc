// The behact-gateway binary's network defaults: a non-loopback --listen without a token is
// refused with one line saying how to set one; --insecure-no-token starts it with a loud
// warning; a token from --token-file is enforced, and a world-readable token file refused.
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include <gtest/gtest.h>
#include <httplib.h>

#include "services/common/child_process.h"

namespace {

std::string GatewayBinary() {
  const char* bin = std::getenv("BEHACT_BIN");
  return std::string(bin ? bin : "build/bin") + "/behact-gateway";
}

std::string TempDir() {
  const std::string dir = ::testing::TempDir() + "/behact_gateway_main_" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  return dir;
}

// The gateway with `args` (and its own database), stdout and stderr kept together.
std::unique_ptr<behact::process::ChildProcess> Spawn(std::vector<std::string> args) {
  auto c = std::make_unique<behact::process::ChildProcess>();
  std::vector<std::string> argv = {GatewayBinary(), "--db", TempDir() + "/jobs.db", "--log-level", "warn"};
  argv.insert(argv.end(), args.begin(), args.end());
  behact::process::ChildOptions o;
  o.forward_output = false;
  o.keep_output = true;
  o.merge_stderr = true;
  EXPECT_TRUE(c->Start(argv, o).ok());
  return c;
}

int PortOf(const std::string& address) { return std::atoi(address.c_str() + address.rfind(':') + 1); }

TEST(GatewayMainTest, ANonLoopbackAddressWithoutATokenIsRefused) {
  auto c = Spawn({"--listen", "0.0.0.0:0"});
  EXPECT_EQ(c->Wait(), 2);
  const std::string out = c->Output();
  EXPECT_EQ(out,
            "behact-gateway: refusing to serve 0.0.0.0:0 without a token: set one with --token-file PATH (or "
            "--token, BEHACT_API_TOKEN), or pass --insecure-no-token\n");
}

TEST(GatewayMainTest, InsecureNoTokenStartsWithAWarning) {
  auto c = Spawn({"--listen", "0.0.0.0:0", "--insecure-no-token"});
  auto listening = c->WaitForListening(std::chrono::seconds(30));
  ASSERT_TRUE(listening.ok()) << listening.status().ToString() << c->Output();
  EXPECT_NE(c->Output().find("insecure_no_token"), std::string::npos) << c->Output();
  EXPECT_NE(c->Output().find("INSECURE: serving a non-loopback address without a token"), std::string::npos)
      << c->Output();
  httplib::Client http("127.0.0.1", PortOf(*listening));
  auto r = http.Get("/healthz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  c->Signal(SIGTERM);
  EXPECT_EQ(c->Wait(), 0);
}

TEST(GatewayMainTest, TheTokenFromAFileIsEnforcedAndAWorldReadableOneRefused) {
  const std::string token_file = TempDir() + "/api-token";
  std::ofstream(token_file, std::ios::trunc) << "t0ken-from-file\n";
  ::chmod(token_file.c_str(), 0644);
  auto refused = Spawn({"--listen", "0.0.0.0:0", "--token-file", token_file});
  EXPECT_EQ(refused->Wait(), 2);
  EXPECT_NE(refused->Output().find("may be read or written by other users (chmod 600 " + token_file + ")"),
            std::string::npos)
      << refused->Output();

  ::chmod(token_file.c_str(), 0600);
  auto c = Spawn({"--listen", "0.0.0.0:0", "--token-file", token_file});
  auto listening = c->WaitForListening(std::chrono::seconds(30));
  ASSERT_TRUE(listening.ok()) << listening.status().ToString() << c->Output();
  EXPECT_EQ(c->Output().find("insecure_no_token"), std::string::npos) << c->Output();
  httplib::Client http("127.0.0.1", PortOf(*listening));
  auto r = http.Get("/v1/commands");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401) << r->body;
  http.set_bearer_token_auth("t0ken-from-file");
  r = http.Get("/v1/commands");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << "the file's token, trimmed: " << r->body;
  c->Signal(SIGTERM);
  EXPECT_EQ(c->Wait(), 0);
}

}  // namespace
