#include "services/actor/voxelizer.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "services/actor/augmentation.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/config.h"
#include "services/demos/demo_format.h"

namespace behact::actor {
using demos::Episode;
using demos::Keyframe;
namespace {

SceneBounds UnitBounds() {
  SceneBounds b;
  b.min_m = Eigen::Vector3d(0, 0, 0);
  b.max_m = Eigen::Vector3d(1, 1, 1);
  return b;
}

// A 2x1 camera at the origin looking down +z of the base frame.
RgbdFrame TinyFrame(std::vector<float> depth) {
  RgbdFrame f;
  f.camera_name = "t";
  f.intrinsics = {int(depth.size()), 1, 1.0, 1.0, 0.0, 0.0};
  f.depth_m = std::move(depth);
  f.rgb.assign(f.depth_m.size() * 3, 255);
  return f;
}

TEST(VoxelizerTest, FeaturesAtTheGridEdges) {
  const VoxelGrid grid(UnitBounds(), 4);
  Voxelizer v(grid);
  PointCloud c;
  // On the min corner, exactly on the max corner (closed box: last voxel), and two points sharing
  // one voxel (means), plus one outside and one NaN that must be dropped.
  const float nan = std::numeric_limits<float>::quiet_NaN();
  c.xyz = {0, 0, 0, 1, 1, 1, 0.30f, 0.30f, 0.30f, 0.40f, 0.40f, 0.40f, 1.01f, 0.5f, 0.5f, nan, 0.5f, 0.5f};
  c.rgb = {0, 0, 0, 255, 255, 255, 255, 0, 0, 255, 0, 255, 9, 9, 9, 9, 9, 9};
  SparseVoxels s;
  EXPECT_EQ(v.Voxelize(ViewOf(c), &s), 4u);
  ASSERT_EQ(s.size(), 3u);
  std::vector<float> dense(size_t(grid.num_voxels()) * kVoxelFeatures);
  v.ToDense(s, dense.data());
  auto at = [&](int i, int j, int k) { return &dense[size_t(grid.FlatIndex({i, j, k})) * kVoxelFeatures]; };
  const float* lo = at(0, 0, 0);
  EXPECT_FLOAT_EQ(lo[0], 0.f);
  EXPECT_FLOAT_EQ(lo[3], -1.f);  // rgb 0 -> -1
  EXPECT_FLOAT_EQ(lo[9], 1.f);
  const float* hi = at(3, 3, 3);
  EXPECT_FLOAT_EQ(hi[0], 1.f);
  EXPECT_FLOAT_EQ(hi[5], 1.f);    // rgb 255 -> +1
  EXPECT_FLOAT_EQ(hi[6], 0.75f);  // index / size
  EXPECT_FLOAT_EQ(hi[9], 1.f);
  const float* mid = at(1, 1, 1);
  EXPECT_NEAR(mid[0], 0.35f, 1e-6);
  EXPECT_NEAR(mid[3], 1.f, 1e-6);  // red in both
  EXPECT_NEAR(mid[4], -1.f, 1e-6);
  EXPECT_NEAR(mid[5], 0.f, 1e-6);  // blue 0 and 255 -> mean 127.5 -> 0
  // An empty voxel: zeros except its index features.
  const float* empty = at(2, 1, 3);
  EXPECT_FLOAT_EQ(empty[0], 0.f);
  EXPECT_FLOAT_EQ(empty[9], 0.f);
  EXPECT_FLOAT_EQ(empty[6], 0.5f);
  EXPECT_FLOAT_EQ(empty[7], 0.25f);
  EXPECT_FLOAT_EQ(empty[8], 0.75f);
  // A second call on the same voxelizer starts clean.
  c.xyz = {0.9f, 0.1f, 0.1f};
  c.rgb = {1, 2, 3};
  v.Voxelize(ViewOf(c), &s);
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s.flat_index[0], grid.FlatIndex({3, 0, 0}));
}

// A reused voxelizer (slot table and output buffers kept across calls) gives exactly what a
// fresh one gives, call after call: no stale voxels, sums or counts from the previous cloud.
TEST(VoxelizerTest, ConsecutiveCallsMatchFreshCalls) {
  const VoxelGrid grid(UnitBounds(), 8);
  Voxelizer reused(grid);
  SparseVoxels reused_sparse;  // reused as well
  std::vector<float> reused_dense(size_t(grid.num_voxels()) * kVoxelFeatures, 7.f);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<float> u(-0.1f, 1.1f);  // some points outside the bounds
  for (int call = 0; call < 6; ++call) {
    PointCloud c;
    const int n = call % 2 == 0 ? 400 : 25;  // a big cloud, then a small one in other voxels
    for (int p = 0; p < n; ++p) {
      const float off = call % 2 == 0 ? 0.f : 0.5f;
      c.xyz.insert(c.xyz.end(), {u(rng), u(rng), off + 0.5f * std::abs(u(rng))});
      c.rgb.insert(c.rgb.end(), {uint8_t(rng()), uint8_t(rng()), uint8_t(rng())});
    }
    // The pcl::PointXYZRGB-like layout (strided, adjacent xyz) must agree with the SoA layout.
    struct P {
      float x, y, z, w;
      uint8_t b, g, r, a;
      float pad[3];
    };
    std::vector<P> strided(c.size());
    for (size_t i = 0; i < c.size(); ++i) {
      strided[i] = {c.xyz[3 * i],
                    c.xyz[3 * i + 1],
                    c.xyz[3 * i + 2],
                    1.f,
                    c.rgb[3 * i + 2],
                    c.rgb[3 * i + 1],
                    c.rgb[3 * i],
                    255,
                    {}};
    }
    PointView sv;
    sv.x = &strided[0].x, sv.y = &strided[0].y, sv.z = &strided[0].z;
    sv.r = &strided[0].r, sv.g = &strided[0].g, sv.b = &strided[0].b;
    sv.stride_bytes = sizeof(P), sv.count = strided.size();
    // Colour bytes that are not adjacent take the voxelizer's general colour path.
    struct Q {
      float x, y, z, w;
      uint8_t r, pad0, g, pad1, b, pad2[3];
      float pad3[2];
    };
    std::vector<Q> spread(c.size());
    for (size_t i = 0; i < c.size(); ++i) {
      spread[i] = {c.xyz[3 * i],
                   c.xyz[3 * i + 1],
                   c.xyz[3 * i + 2],
                   1.f,
                   c.rgb[3 * i],
                   0,
                   c.rgb[3 * i + 1],
                   0,
                   c.rgb[3 * i + 2],
                   {},
                   {}};
    }
    PointView qv;
    qv.x = &spread[0].x, qv.y = &spread[0].y, qv.z = &spread[0].z;
    qv.r = &spread[0].r, qv.g = &spread[0].g, qv.b = &spread[0].b;
    qv.stride_bytes = sizeof(Q), qv.count = spread.size();

    Voxelizer fresh(grid);
    SparseVoxels fresh_sparse;
    const size_t fresh_landed = fresh.Voxelize(ViewOf(c), &fresh_sparse);
    std::vector<float> fresh_dense(size_t(grid.num_voxels()) * kVoxelFeatures);
    fresh.ToDense(fresh_sparse, fresh_dense.data());

    const PointView views[3] = {ViewOf(c), sv, qv};
    for (const PointView& view : views) {
      EXPECT_EQ(reused.Voxelize(view, &reused_sparse), fresh_landed) << "call " << call;
      ASSERT_EQ(reused_sparse.size(), fresh_sparse.size()) << "call " << call;
      for (size_t s = 0; s < fresh_sparse.size(); ++s) {
        ASSERT_EQ(reused_sparse.flat_index[s], fresh_sparse.flat_index[s]) << "call " << call;
        for (int k = 0; k < kVoxelFeatures; ++k) {
          ASSERT_EQ(reused_sparse.features[s * kVoxelFeatures + k], fresh_sparse.features[s * kVoxelFeatures + k])
              << "call " << call << " slot " << s << " feature " << k;
        }
      }
      reused.ToDense(reused_sparse, reused_dense.data());
      ASSERT_EQ(reused_dense, fresh_dense) << "call " << call;
    }
  }
  // The frames path as well: a full frame, then a frame with one point, on the same voxelizer.
  SceneBounds b = UnitBounds();
  b.min_m = Eigen::Vector3d(-1, -1, 0);
  const VoxelGrid g2(b, 4);
  Voxelizer v(g2);
  std::vector<float> dense(size_t(g2.num_voxels()) * kVoxelFeatures), fresh(dense.size());
  ASSERT_TRUE(v.VoxelizeFrames({TinyFrame({0.5f, 0.6f, 0.7f, 0.8f})}, dense.data()).ok());
  ASSERT_TRUE(v.VoxelizeFrames({TinyFrame({0.f, 0.f, 0.3f})}, dense.data()).ok());
  Voxelizer v2(g2);
  ASSERT_TRUE(v2.VoxelizeFrames({TinyFrame({0.f, 0.f, 0.3f})}, fresh.data()).ok());
  EXPECT_EQ(dense, fresh);
  int occupied = 0;
  for (size_t i = 0; i < dense.size(); i += kVoxelFeatures) occupied += dense[i + 9] > 0;
  EXPECT_EQ(occupied, 1);
}

TEST(VoxelizerTest, InvalidDepthIsDropped) {
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  RgbdFrame f = TinyFrame({0.5f, 0.f, nan, inf, -1.f});
  PointCloud c;
  auto n = BackProject(f, nullptr, &c);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, 1u);
  EXPECT_FLOAT_EQ(c.xyz[2], 0.5f);

  SceneBounds b = UnitBounds();
  b.min_m = Eigen::Vector3d(-1, -1, 0);
  Voxelizer v(VoxelGrid(b, 4));
  std::vector<float> dense(64 * kVoxelFeatures);
  EXPECT_TRUE(v.VoxelizeFrames({f}, dense.data()).ok());
  Status all_invalid = v.VoxelizeFrames({TinyFrame({0.f, nan, inf})}, dense.data());
  EXPECT_EQ(all_invalid.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(all_invalid.message().find("invalid depth"), std::string::npos) << all_invalid.message();
  EXPECT_EQ(v.VoxelizeFrames({}, dense.data()).code(), StatusCode::kInvalidArgument);
}

TEST(VoxelizerTest, MalformedFramesAreInvalidArgument) {
  RgbdFrame f = TinyFrame({0.5f, 0.5f});
  f.rgb.resize(5);
  EXPECT_EQ(ValidateFrame(f).code(), StatusCode::kInvalidArgument);
  f = TinyFrame({0.5f, 0.5f});
  f.intrinsics.fx = 0;
  EXPECT_EQ(ValidateFrame(f).code(), StatusCode::kInvalidArgument);
  f = TinyFrame({0.5f, 0.5f});
  f.intrinsics.width = 3;
  EXPECT_EQ(ValidateFrame(f).code(), StatusCode::kInvalidArgument);
}

class SceneTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto c = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    cell_ = *c;
  }
  CellConfig cell_;
};

// The augmentation moves cloud and target together: after it, the target's voxel (on a 40^3
// actor grid) is still on the box it was on, with the box's colour.
TEST_F(SceneTest, AugmentationKeepsTheTargetOnItsObject) {
  SyntheticOptions so;
  const VoxelGrid grid(cell_.bounds, 40);
  Voxelizer v(grid);
  std::mt19937_64 rng(7);
  AugmentationOptions ao;
  int moved = 0;
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Eigen::Vector3d> tops;
    const Observation obs = RenderSyntheticScene(cell_, so, 100 + trial, &tops);
    PointCloud cloud;
    SceneBounds crop = cell_.bounds;
    crop.min_m -= 0.35 * cell_.bounds.extent_m();
    crop.max_m += 0.35 * cell_.bounds.extent_m();
    ASSERT_TRUE(BackProject(obs.frames[0], &crop, &cloud).ok());
    const Eigen::Vector3d target = tops[0] - Eigen::Vector3d(0, 0, 0.002);  // just inside the red box's top
    const Eigen::Isometry3d T = SampleAugmentation(cell_.bounds, target, ao, rng);
    moved += !T.isApprox(Eigen::Isometry3d::Identity());
    const double yaw_deg = std::atan2(T.linear()(1, 0), T.linear()(0, 0)) * 180 / M_PI;
    EXPECT_NEAR(yaw_deg / 5.0, std::round(yaw_deg / 5.0), 1e-6);
    EXPECT_LE(std::abs(yaw_deg), 45.0 + 1e-9);
    TransformCloud(T, &cloud);
    const Eigen::Vector3d t2 = T * target;
    ASSERT_TRUE(cell_.bounds.Contains(t2));
    SparseVoxels s;
    v.Voxelize(ViewOf(cloud), &s);
    std::vector<float> dense(size_t(grid.num_voxels()) * kVoxelFeatures);
    v.ToDense(s, dense.data());
    Eigen::Vector3i idx;
    ASSERT_TRUE(grid.TryPointToIndex(t2, &idx));
    // The target voxel or one of its neighbours holds red points.
    bool red = false;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const Eigen::Vector3i n = idx + Eigen::Vector3i(dx, dy, dz);
          if (!grid.IsValidIndex(n)) continue;
          const float* f = &dense[size_t(grid.FlatIndex(n)) * kVoxelFeatures];
          if (f[9] > 0 && f[3] > 0.5f && f[4] < 0 && f[5] < 0) red = true;
        }
    EXPECT_TRUE(red) << "trial " << trial;
  }
  EXPECT_GT(moved, 15);
}

// max_yaw_deg 0 (trainer's augment_no_yaw): translation only, the rotation stays the identity.
TEST_F(SceneTest, AugmentationWithoutYawOnlyTranslates) {
  std::mt19937_64 rng(11);
  AugmentationOptions ao;
  ao.max_yaw_deg = 0;
  int moved = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Isometry3d T =
        SampleAugmentation(cell_.bounds, cell_.bounds.min_m + 0.5 * cell_.bounds.extent_m(), ao, rng);
    EXPECT_TRUE(T.linear().isApprox(Eigen::Matrix3d::Identity()));
    moved += T.translation().norm() > 1e-9;
  }
  EXPECT_GT(moved, 40);
}

TEST_F(SceneTest, DatasetRoundTrip) {
  const std::string dir = ::testing::TempDir() + "/behact_actor_dataset_rt";
  SyntheticOptions so;
  so.episodes = 2;
  ASSERT_TRUE(WriteSyntheticDataset(dir, cell_, so).ok());
  auto eps = demos::LoadDataset(dir);
  ASSERT_TRUE(eps.ok()) << eps.status().ToString();
  ASSERT_EQ(eps->size(), 2u);
  const Keyframe& k = (*eps)[0].keyframes[1];
  EXPECT_EQ(k.behavior, "get green box");
  ASSERT_EQ(k.observation.frames.size(), 1u);
  std::vector<Eigen::Vector3d> tops;
  const Observation obs = RenderSyntheticScene(cell_, so, so.seed * 7919 + 0, &tops);
  const auto& a = k.observation.frames[0].depth_m;
  const auto& b = obs.frames[0].depth_m;
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 0.0006);
  EXPECT_NEAR((k.target.T_base_tool.translation() - tops[1]).norm(), 0, 1e-9);
  EXPECT_TRUE(k.target.suction_on);
  EXPECT_EQ(demos::LoadDataset(dir + "/missing").status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace behact::actor
