#include "services/demos/demo_format.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

namespace behact::demos {
namespace {
namespace fs = std::filesystem;

RgbdFrame Frame(int w, int h) {
  RgbdFrame f;
  f.camera_name = "front";
  f.intrinsics.width = w;
  f.intrinsics.height = h;
  f.intrinsics.fx = f.intrinsics.fy = 100;
  f.intrinsics.cx = w / 2.0;
  f.intrinsics.cy = h / 2.0;
  f.T_base_camera.translation() = Eigen::Vector3d(0.5, 0.0, 0.8);
  f.rgb.resize(size_t(w) * h * 3);
  for (size_t i = 0; i < f.rgb.size(); ++i) f.rgb[i] = uint8_t(i * 7);
  f.depth_m.resize(size_t(w) * h);
  for (size_t i = 0; i < f.depth_m.size(); ++i) f.depth_m[i] = 0.5f + 0.001f * float(i % 100);
  return f;
}

Episode OneKeyframeEpisode(const std::string& name) {
  Episode e;
  e.name = name;
  e.variation = "put_in/poker_box";
  e.task_family = "Put in";
  e.command = "put the poker in the box";
  e.seed = 42;
  e.seen = true;
  e.source = "recorder";
  Keyframe k;
  k.behavior = "get poker";
  k.observation.frames.push_back(Frame(8, 6));
  k.observation.joint_positions_rad = {0.1, -1.2, 1.3, -1.6, -1.57, 0.0};
  k.action.voxel = Eigen::Vector3i(10, 20, 30);
  k.action.rotation_bins = Eigen::Vector3i(36, 0, 1);
  k.target.T_base_tool.translation() = Eigen::Vector3d(0.4, -0.1, 0.05);
  k.target.T_base_tool.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  k.target.suction_on = true;
  e.keyframes.push_back(k);
  return e;
}

TEST(DemoFormatTest, WrittenEpisodeReadsBackTheSame) {
  const std::string dir = ::testing::TempDir() + "/demos_roundtrip";
  fs::remove_all(dir);
  const Episode e = OneKeyframeEpisode(EpisodeName("put_in/poker_box", 42));
  EXPECT_EQ(e.name, "put_in-poker_box_s0042");
  ASSERT_TRUE(WriteEpisode(dir, e).ok());
  ASSERT_TRUE(AddToIndex(dir, e.name).ok());
  ASSERT_TRUE(AddToIndex(dir, e.name).ok());  // kept once
  auto loaded = LoadDataset(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  ASSERT_EQ(loaded->size(), 1u);
  const Episode& r = loaded->front();
  EXPECT_EQ(r.command, e.command);
  EXPECT_EQ(r.seen, std::optional<bool>(true));
  EXPECT_EQ(r.source, "recorder");
  ASSERT_EQ(r.keyframes.size(), 1u);
  const Keyframe& k = r.keyframes[0];
  EXPECT_EQ(k.behavior, "get poker");
  EXPECT_EQ(k.action.voxel, Eigen::Vector3i(10, 20, 30));
  EXPECT_TRUE(k.target.suction_on);
  EXPECT_TRUE(k.target.T_base_tool.isApprox(e.keyframes[0].target.T_base_tool, 1e-9));
  ASSERT_EQ(k.observation.frames.size(), 1u);
  const RgbdFrame& f = k.observation.frames[0];
  EXPECT_EQ(f.rgb, e.keyframes[0].observation.frames[0].rgb);
  for (size_t i = 0; i < f.depth_m.size(); ++i) {
    EXPECT_NEAR(f.depth_m[i], e.keyframes[0].observation.frames[0].depth_m[i], 0.0005) << i;
  }
  EXPECT_FALSE(fs::exists(dir + "/.tmp-" + e.name));
}

TEST(DemoFormatTest, UnknownSplitIsNull) {
  const std::string dir = ::testing::TempDir() + "/demos_null_split";
  fs::remove_all(dir);
  Episode e = OneKeyframeEpisode("corr-1");
  e.seen.reset();
  ASSERT_TRUE(WriteEpisode(dir, e).ok());
  auto r = LoadEpisode(dir + "/corr-1");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->seen.has_value());
}

TEST(DemoFormatTest, BadInputIsRefusedNamingTheFile) {
  const std::string dir = ::testing::TempDir() + "/demos_bad";
  fs::remove_all(dir);
  EXPECT_EQ(LoadDataset(dir).status().code(), StatusCode::kNotFound);
  fs::create_directories(dir);
  std::ofstream(dir + "/index.json") << R"({"format": "other/2", "episodes": []})";
  auto s = LoadDataset(dir);
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("index.json"), std::string::npos);
  // A foreign index is never overwritten.
  EXPECT_FALSE(AddToIndex(dir, "x").ok());
  Episode e = OneKeyframeEpisode("broken");
  e.keyframes[0].observation.frames[0].rgb.pop_back();
  EXPECT_EQ(WriteEpisode(dir, e).code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(dir + "/broken"));
}

}  // namespace
}  // namespace behact::demos
