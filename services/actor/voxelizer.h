#pragma once
/// RGB-D frames -> points in the robot base frame -> PerAct's voxel features.
///
/// The 10 features of a voxel, in order: mean x, y, z of its points (metres, base frame),
/// mean r, g, b scaled to [-1, 1], the voxel index divided by the grid size per axis
/// (i/dims.x, j/dims.y, k/dims.z), and occupancy (1 when any point fell in it). Empty voxels
/// have zeros except for the three index features. Voxels are laid out in VoxelGrid's flat
/// order (x slowest, z fastest), 10 floats each ("channels last").
///
/// Thread safety: a Voxelizer holds scratch buffers; use one per thread.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "services/common/status.h"
#include "services/common/types.h"
#include "services/common/voxel_grid.h"

namespace behact::actor {

inline constexpr int kVoxelFeatures = 10;

/// Points in the base frame, structure of arrays (no per-point allocation once reserved).
struct PointCloud {
  std::vector<float> xyz;    ///< 3 per point, metres
  std::vector<uint8_t> rgb;  ///< 3 per point
  size_t size() const { return xyz.size() / 3; }
  void clear() {
    xyz.clear();
    rgb.clear();
  }
};

/// A strided view of points, so that foreign layouts (e.g. pcl::PointXYZRGB) go through the
/// same hot path without a copy. `stride_bytes` applies to every pointer.
struct PointView {
  const float* x = nullptr;
  const float* y = nullptr;
  const float* z = nullptr;
  const uint8_t* r = nullptr;
  const uint8_t* g = nullptr;
  const uint8_t* b = nullptr;
  size_t stride_bytes = 0;
  size_t count = 0;
};
PointView ViewOf(const PointCloud& cloud);

/// The occupied voxels only: flat indices and their 10 features. The buffers only grow (so that
/// a reused SparseVoxels never allocates or clears); `count` entries of them are valid.
struct SparseVoxels {
  std::vector<int32_t> flat_index;  ///< first `count` valid
  std::vector<float> features;      ///< first kVoxelFeatures * `count` valid
  size_t count = 0;
  size_t size() const { return count; }
};

/// INVALID_ARGUMENT when the frame's sizes, intrinsics or extrinsics are malformed.
Status ValidateFrame(const RgbdFrame& frame);

/// Appends the frame's valid-depth points (0, NaN, inf and negative dropped) transformed to
/// the base frame to `cloud`. When `crop` is given, points outside it are dropped as well.
/// Returns the number of points appended; INVALID_ARGUMENT for a malformed frame.
StatusOr<size_t> BackProject(const RgbdFrame& frame, const SceneBounds* crop, PointCloud* cloud);

/// Applies `T` (base frame -> base frame) to every point in place.
void TransformCloud(const Eigen::Isometry3d& T, PointCloud* cloud);

class Voxelizer {
 public:
  explicit Voxelizer(const VoxelGrid& grid);

  const VoxelGrid& grid() const { return grid_; }

  /// One pass over the points: points outside the grid's bounds or not finite are skipped.
  /// Reuses `out`'s capacity. Returns the number of points that landed in the grid.
  size_t Voxelize(const PointView& points, SparseVoxels* out);

  /// Writes the dense grid (num_voxels * 10 floats) to `dense`, including the index features
  /// of empty voxels.
  void ToDense(const SparseVoxels& sparse, float* dense) const;

  /// Frames -> dense features in one call. INVALID_ARGUMENT when a frame is malformed or
  /// when no valid point lands inside the bounds (empty or all-invalid depth).
  Status VoxelizeFrames(const std::vector<RgbdFrame>& frames, float* dense);

 private:
  VoxelGrid grid_;
  // Flat index -> accumulator slot, or kNoSlot for an empty voxel: 4 bytes per voxel, so that the
  // table of a 100^3 grid (4 MB) stays in the last-level cache. One load per point answers
  // "occupied? which slot?". Each call resets only the entries it set (they are still cached),
  // so the table is never swept. A table of a huge page or more is 2 MB-aligned and asks for
  // transparent huge pages (points land all over it); where the kernel gives none, as on the
  // development VM, that advice has no effect.
  static constexpr uint32_t kNoSlot = 0xffffffffu;
  struct FreeDeleter {
    void operator()(uint32_t* p) const;
  };
  std::unique_ptr<uint32_t[], FreeDeleter> slot_;
  PointCloud scratch_cloud_;
  SparseVoxels scratch_sparse_;
};

}  // namespace behact::actor
