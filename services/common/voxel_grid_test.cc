#include "services/common/voxel_grid.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

namespace behact {
namespace {

SceneBounds Bounds() {
  SceneBounds b;
  b.min_m = {-0.35, -0.75, 0.005};
  b.max_m = {0.35, -0.25, 0.305};
  return b;
}

TEST(VoxelGridTest, MinBoundIsFirstVoxelAndMaxBoundIsLast) {
  VoxelGrid grid(Bounds(), 100);
  EXPECT_EQ(*grid.PointToIndex(Bounds().min_m), Eigen::Vector3i(0, 0, 0));
  EXPECT_EQ(*grid.PointToIndex(Bounds().max_m), Eigen::Vector3i(99, 99, 99));
}

TEST(VoxelGridTest, OutsideBoundsIsOutOfRange) {
  VoxelGrid grid(Bounds(), 100);
  const Eigen::Vector3d eps(1e-9, 0, 0);
  auto below = grid.PointToIndex(Bounds().min_m - eps);
  ASSERT_FALSE(below.ok());
  EXPECT_EQ(below.status().code(), StatusCode::kOutOfRange);
  EXPECT_FALSE(grid.PointToIndex(Bounds().max_m + eps).ok());
  EXPECT_FALSE(grid.PointToIndex(Eigen::Vector3d(0, 0, 10)).ok());
}

TEST(VoxelGridTest, NanAndInfAreInvalidArguments) {
  VoxelGrid grid(Bounds(), 100);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(grid.PointToIndex({nan, -0.5, 0.1}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(grid.PointToIndex({0, inf, 0.1}).status().code(), StatusCode::kInvalidArgument);
  Eigen::Vector3i idx;
  EXPECT_FALSE(grid.TryPointToIndex({0, -0.5, nan}, &idx));
}

TEST(VoxelGridTest, CentreRoundTripsAndStaysInsideItsVoxel) {
  VoxelGrid grid(Bounds(), Eigen::Vector3i(100, 50, 30));
  for (int x : {0, 17, 99}) {
    for (int y : {0, 25, 49}) {
      for (int z : {0, 29}) {
        const Eigen::Vector3i idx(x, y, z);
        const Eigen::Vector3d c = *grid.IndexToCenter(idx);
        EXPECT_EQ(*grid.PointToIndex(c), idx);
        // Half a voxel either way stays in the same voxel.
        EXPECT_EQ(*grid.PointToIndex(c + 0.49 * grid.voxel_size_m()), idx);
        EXPECT_EQ(*grid.PointToIndex(c - 0.49 * grid.voxel_size_m()), idx);
      }
    }
  }
}

TEST(VoxelGridTest, IndexOutsideGridIsRejected) {
  VoxelGrid grid(Bounds(), 100);
  EXPECT_FALSE(grid.IndexToCenter({100, 0, 0}).ok());
  EXPECT_FALSE(grid.IndexToCenter({0, -1, 0}).ok());
  EXPECT_TRUE(grid.IndexToCenter({99, 99, 99}).ok());
}

TEST(VoxelGridTest, FlatIndexRoundTrips) {
  VoxelGrid grid(Bounds(), Eigen::Vector3i(7, 5, 3));
  for (int64_t f = 0; f < grid.num_voxels(); ++f) {
    EXPECT_EQ(grid.FlatIndex(grid.UnflattenIndex(f)), f);
  }
  EXPECT_EQ(grid.FlatIndex({6, 4, 2}), grid.num_voxels() - 1);
}

TEST(VoxelGridTest, InvalidBoundsAndDimsAreRejected) {
  SceneBounds flat = Bounds();
  flat.max_m.z() = flat.min_m.z();
  EXPECT_FALSE(VoxelGrid::Create(flat, Eigen::Vector3i::Constant(10)).ok());
  SceneBounds nan = Bounds();
  nan.min_m.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(VoxelGrid::Create(nan, Eigen::Vector3i::Constant(10)).ok());
  EXPECT_FALSE(VoxelGrid::Create(Bounds(), Eigen::Vector3i(0, 10, 10)).ok());
  EXPECT_TRUE(VoxelGrid::Create(Bounds(), Eigen::Vector3i(1, 1, 1)).ok());
}

}  // namespace
}  // namespace behact
