#pragma once
/// The scene bounds and the voxel grid laid over them (PerAct's conventions).
///
/// All positions are in metres in the robot base frame. Voxel (i, j, k) covers
/// [min + i*size, min + (i+1)*size) along each axis; a point exactly on the max
/// bound belongs to the last voxel, so the bounds are a closed box.

#include <array>

#include <Eigen/Core>

#include "services/common/status.h"

namespace behact {

/// An axis-aligned box in the robot base frame, metres.
struct SceneBounds {
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d max_m = Eigen::Vector3d::Ones();

  /// OK when every min < max and all values are finite.
  Status Validate() const;
  /// True when `p` lies in the closed box (false for NaN).
  bool Contains(const Eigen::Vector3d& p) const;
  Eigen::Vector3d extent_m() const { return max_m - min_m; }
};

class VoxelGrid {
 public:
  /// `dims` voxels per axis over `bounds`; call Validate() (or use Create) before use.
  VoxelGrid(const SceneBounds& bounds, const Eigen::Vector3i& dims);
  /// A cubic count per axis, e.g. 100 for the paper's 100^3.
  VoxelGrid(const SceneBounds& bounds, int dims) : VoxelGrid(bounds, Eigen::Vector3i::Constant(dims)) {}

  static StatusOr<VoxelGrid> Create(const SceneBounds& bounds, const Eigen::Vector3i& dims);

  Status Validate() const;

  const SceneBounds& bounds() const { return bounds_; }
  const Eigen::Vector3i& dims() const { return dims_; }
  /// Edge length of one voxel per axis, metres.
  const Eigen::Vector3d& voxel_size_m() const { return voxel_size_m_; }
  int64_t num_voxels() const { return int64_t{dims_.x()} * dims_.y() * dims_.z(); }

  /// The voxel holding `p`; INVALID_ARGUMENT for NaN/inf, OUT_OF_RANGE outside the bounds.
  StatusOr<Eigen::Vector3i> PointToIndex(const Eigen::Vector3d& p) const;
  /// Same as PointToIndex without a Status: false when `p` is outside or not finite.
  /// Used in per-point loops where building an error message would cost too much.
  bool TryPointToIndex(const Eigen::Vector3d& p, Eigen::Vector3i* index) const;
  /// True when every component of `index` is in [0, dims).
  bool IsValidIndex(const Eigen::Vector3i& index) const;
  /// Centre of voxel `index` in metres; INVALID_ARGUMENT for an index outside the grid.
  StatusOr<Eigen::Vector3d> IndexToCenter(const Eigen::Vector3i& index) const;
  /// Row-major flat index (x slowest, z fastest), as the translation Q map is laid out.
  int64_t FlatIndex(const Eigen::Vector3i& index) const;
  Eigen::Vector3i UnflattenIndex(int64_t flat) const;

 private:
  SceneBounds bounds_;
  Eigen::Vector3i dims_;
  Eigen::Vector3d voxel_size_m_;
};

}  // namespace behact
