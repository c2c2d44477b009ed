#include "services/common/child_process.h"

#include <signal.h>

#include <gtest/gtest.h>

namespace behact::process {
namespace {

TEST(ChildProcessTest, CatchesTheListeningLineAndKeepsTheRest) {
  ChildProcess c;
  ChildOptions o;
  o.forward_output = false;
  o.keep_output = true;
  ASSERT_TRUE(c.Start({"/bin/sh", "-c", "echo hello; echo LISTENING 127.0.0.1:4242; exec sleep 30"}, o).ok());
  auto address = c.WaitForListening(std::chrono::seconds(10));
  ASSERT_TRUE(address.ok()) << address.status().ToString();
  EXPECT_EQ(*address, "127.0.0.1:4242");
  EXPECT_EQ(c.address(), "127.0.0.1:4242");
  auto hello = c.WaitForLine([](const std::string& l) { return l == "hello"; }, std::chrono::seconds(5));
  EXPECT_TRUE(hello.ok()) << hello.status().ToString();
  EXPECT_TRUE(c.Running());
  c.Stop(std::chrono::seconds(5));
  EXPECT_FALSE(c.Running());
}

TEST(ChildProcessTest, ExitBeforeListeningIsNamed) {
  ChildProcess c;
  ChildOptions o;
  o.name = "quitter";
  o.forward_output = false;
  ASSERT_TRUE(c.Start({"/bin/sh", "-c", "exit 3"}, o).ok());
  auto address = c.WaitForListening(std::chrono::seconds(10));
  ASSERT_FALSE(address.ok());
  EXPECT_EQ(address.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(address.status().message().find("quitter exited before listening (exit code 3)"), std::string::npos)
      << address.status().message();
  EXPECT_EQ(c.Wait(), 3);
}

TEST(ChildProcessTest, StopEscalatesToSigkill) {
  ChildProcess c;
  ChildOptions o;
  o.forward_output = false;
  o.keep_output = true;
  ASSERT_TRUE(c.Start({"/bin/sh", "-c", "trap '' TERM; echo ignoring; while true; do sleep 0.05; done"}, o).ok());
  ASSERT_TRUE(c.WaitForLine([](const std::string& l) { return l == "ignoring"; }, std::chrono::seconds(10)).ok());
  c.Stop(std::chrono::milliseconds(200));
  EXPECT_FALSE(c.Running());
  EXPECT_EQ(c.Wait(), 128 + SIGKILL);
}

TEST(ChildProcessTest, StdinPipeEndsTheChild) {
  ChildProcess c;
  ChildOptions o;
  o.forward_output = false;
  o.stdin_pipe = true;
  ASSERT_TRUE(c.Start({"/bin/cat"}, o).ok());
  c.CloseStdin();
  EXPECT_EQ(c.Wait(), 0);
}

TEST(ChildProcessTest, MissingBinaryIsNotFound) {
  ChildProcess c;
  EXPECT_EQ(c.Start({"/no/such/binary"}).code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace behact::process
