// The behact-bridge binary: flags, the LISTENING line, serving, and graceful SIGTERM.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "services/common/child_process.h"

namespace {

std::string BridgeBinary() {
  const char* bin = std::getenv("BEHACT_BIN");
  return std::string(bin ? bin : "build/bin") + "/behact-bridge";
}

// The bridge with `args`, its stdout and stderr kept together.
std::unique_ptr<behact::process::ChildProcess> Spawn(const std::vector<std::string>& args) {
  auto c = std::make_unique<behact::process::ChildProcess>();
  std::vector<std::string> argv = {BridgeBinary()};
  argv.insert(argv.end(), args.begin(), args.end());
  behact::process::ChildOptions o;
  o.forward_output = false;
  o.keep_output = true;
  o.merge_stderr = true;
  EXPECT_TRUE(c->Start(argv, o).ok());
  return c;
}

TEST(BridgeMainTest, BadFlagsExitTwoWithOneLine) {
  auto c = Spawn({"--no-such-flag"});
  EXPECT_EQ(c->Wait(), 2);
  const std::string out = c->Output();
  EXPECT_NE(out.find("unknown flag '--no-such-flag'"), std::string::npos) << out;
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  EXPECT_EQ(Spawn({"--planner", "Nope"})->Wait(), 2);
  EXPECT_EQ(Spawn({"--dds-domain", "999"})->Wait(), 2);
}

TEST(BridgeMainTest, MissingCellFileIsOneClearError) {
  auto c = Spawn({"--cell", "configs/no_such_cell.json", "--listen", "127.0.0.1:0"});
  EXPECT_EQ(c->Wait(), 1);
  EXPECT_NE(c->Output().find("no_such_cell.json"), std::string::npos) << c->Output();
}

TEST(BridgeMainTest, ServesAndShutsDownOnSigterm) {
  const std::string domain = std::to_string(150 + (getpid() % 80));
  auto c = Spawn({"--listen", "127.0.0.1:0", "--dds-domain", domain, "--log-level", "warn"});
  auto listening = c->WaitForListening(std::chrono::seconds(30));
  ASSERT_TRUE(listening.ok()) << listening.status().ToString() << c->Output();
  const std::string addr = *listening;
  EXPECT_EQ(addr.rfind("127.0.0.1:", 0), 0u) << addr;
  auto stub = behact::v1::RobotBridge::NewStub(grpc::CreateChannel(addr, grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  behact::v1::CellInfo info;
  ASSERT_TRUE(stub->GetCellInfo(&ctx, behact::v1::GetCellInfoRequest(), &info).ok());
  EXPECT_EQ(info.joint_names_size(), 6);
  // No arm on this domain: Observe says UNAVAILABLE within its deadline.
  grpc::ClientContext octx;
  octx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  behact::v1::ObserveResponse obs;
  const grpc::Status s = stub->Observe(&octx, behact::v1::ObserveRequest(), &obs);
  EXPECT_TRUE(s.error_code() == grpc::StatusCode::UNAVAILABLE || s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED)
      << s.error_message();
  stub.reset();
  const auto t0 = std::chrono::steady_clock::now();
  c->Signal(SIGTERM);
  EXPECT_EQ(c->Wait(), 0);
  std::printf("shutdown took %.0f ms\n",
              std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
}

}  // namespace
