// Where the recorder may write (ResolveRecordingPath) and its refusals before any DDS traffic:
// recording off, a stop without a recording, a bad annotation, a URDF that does not parse.
#include "robot_bridge/recorder.h"

#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace behact::bridge {
namespace {

namespace fs = std::filesystem;

class RecordingPathTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::path(::testing::TempDir()) / ("recorder_test_" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "rec" / "sub");
    fs::create_directories(root_ / "outside");
    fs::create_directory_symlink(root_ / "outside", root_ / "rec" / "link");
    dir_ = (root_ / "rec").string();
  }
  void TearDown() override { fs::remove_all(root_); }
  fs::path root_;
  std::string dir_;
};

TEST_F(RecordingPathTest, NamesInsideTheFolderAreAccepted) {
  auto p = ResolveRecordingPath(dir_, "job.mcap");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(*p, (fs::path(dir_) / "job.mcap").string());
  p = ResolveRecordingPath(dir_, "sub/job.mcap");
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(*p, (fs::path(dir_) / "sub" / "job.mcap").string());
  p = ResolveRecordingPath(dir_, dir_ + "/job.mcap");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(*p, (fs::path(dir_) / "job.mcap").string());
}

TEST_F(RecordingPathTest, EverythingElseIsRefusedNamingThePath) {
  for (const std::string& bad :
       std::vector<std::string>{"../job.mcap", "sub/../../job.mcap", "./job.mcap", "/tmp/job.mcap", "job.txt", "job",
                                ".mcap", "", "link/job.mcap", dir_ + "/../outside/job.mcap"}) {
    auto p = ResolveRecordingPath(dir_, bad);
    ASSERT_FALSE(p.ok()) << bad << " -> " << *p;
    EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument) << bad;
    if (!bad.empty()) {
      EXPECT_NE(p.status().message().find(bad), std::string::npos) << p.status().message();
    }
  }
  auto off = ResolveRecordingPath("", "job.mcap");
  EXPECT_EQ(off.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(off.status().message().find("--record-dir"), std::string::npos);
}

TEST(RecorderTest, RefusalsBeforeRecording) {
  RecorderOptions o;
  auto r = Recorder::Create(o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE((*r)->recording());
  EXPECT_EQ((*r)->Start("job.mcap").status().code(), StatusCode::kFailedPrecondition);  // recording off
  EXPECT_EQ((*r)->Stop({}).status().code(), StatusCode::kFailedPrecondition);
  o.robot_description = "<robot name='x'><link";
  EXPECT_EQ(Recorder::Create(o).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace behact::bridge
