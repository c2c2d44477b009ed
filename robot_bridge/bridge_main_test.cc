// The behact-bridge binary: flags, the LISTENING line, serving, and graceful SIGTERM.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "behact/v1/robot_bridge.grpc.pb.h"

namespace {

std::string BridgeBinary() {
  const char* bin = std::getenv("BEHACT_BIN");
  return std::string(bin ? bin : "build/bin") + "/behact-bridge";
}

struct Child {
  pid_t pid = -1;
  int out = -1;  // child's stdout
  int err = -1;  // child's stderr
};

Child Spawn(const std::vector<std::string>& args) {
  int out[2], err[2];
  EXPECT_EQ(pipe(out), 0);
  EXPECT_EQ(pipe(err), 0);
  Child c;
  c.pid = fork();
  if (c.pid == 0) {
    dup2(out[1], STDOUT_FILENO);
    dup2(err[1], STDERR_FILENO);
    close(out[0]);
    close(err[0]);
    std::vector<char*> argv;
    const std::string bin = BridgeBinary();
    argv.push_back(const_cast<char*>(bin.c_str()));
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(out[1]);
  close(err[1]);
  c.out = out[0];
  c.err = err[0];
  return c;
}

std::string ReadLine(int fd) {
  std::string line;
  char ch;
  while (read(fd, &ch, 1) == 1 && ch != '\n') line += ch;
  return line;
}

int Wait(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST(BridgeMainTest, BadFlagsExitTwoWithOneLine) {
  Child c = Spawn({"--no-such-flag"});
  EXPECT_EQ(Wait(c.pid), 2);
  const std::string line = ReadLine(c.err);
  EXPECT_NE(line.find("unknown flag '--no-such-flag'"), std::string::npos) << line;
  EXPECT_EQ(ReadLine(c.err), "");
  Child d = Spawn({"--planner", "Nope"});
  EXPECT_EQ(Wait(d.pid), 2);
  Child e = Spawn({"--dds-domain", "999"});
  EXPECT_EQ(Wait(e.pid), 2);
}

TEST(BridgeMainTest, MissingCellFileIsOneClearError) {
  Child c = Spawn({"--cell", "configs/no_such_cell.json", "--listen", "127.0.0.1:0"});
  EXPECT_EQ(Wait(c.pid), 1);
  const std::string line = ReadLine(c.err);
  EXPECT_NE(line.find("no_such_cell.json"), std::string::npos) << line;
}

TEST(BridgeMainTest, ServesAndShutsDownOnSigterm) {
  const std::string domain = std::to_string(150 + (getpid() % 80));
  Child c = Spawn({"--listen", "127.0.0.1:0", "--dds-domain", domain, "--log-level", "warn"});
  const std::string line = ReadLine(c.out);
  ASSERT_EQ(line.rfind("LISTENING 127.0.0.1:", 0), 0u) << line;
  const std::string addr = line.substr(std::string("LISTENING ").size());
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
  EXPECT_TRUE(s.error_code() == grpc::StatusCode::UNAVAILABLE ||
              s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED)
      << s.error_message();
  stub.reset();
  const auto t0 = std::chrono::steady_clock::now();
  kill(c.pid, SIGTERM);
  EXPECT_EQ(Wait(c.pid), 0);
  std::printf("shutdown took %.0f ms\n",
              std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
}

}  // namespace
