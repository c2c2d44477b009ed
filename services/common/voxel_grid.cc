#include "services/common/voxel_grid.h"

#include <cmath>
#include <sstream>

namespace behact {
namespace {

std::string Vec3ToString(const Eigen::Vector3d& v) {
  std::ostringstream s;
  s << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return s.str();
}

std::string Vec3iToString(const Eigen::Vector3i& v) {
  std::ostringstream s;
  s << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return s.str();
}

}  // namespace

Status SceneBounds::Validate() const {
  if (!min_m.allFinite() || !max_m.allFinite()) {
    return InvalidArgumentError("scene bounds must be finite, got min " + Vec3ToString(min_m) + " max " +
                                Vec3ToString(max_m));
  }
  if ((min_m.array() >= max_m.array()).any()) {
    return InvalidArgumentError("scene bounds need min < max on every axis, got min " + Vec3ToString(min_m) + " max " +
                                Vec3ToString(max_m));
  }
  return Status::Ok();
}

bool SceneBounds::Contains(const Eigen::Vector3d& p) const {
  // Written so that NaN compares false.
  return (p.array() >= min_m.array()).all() && (p.array() <= max_m.array()).all();
}

VoxelGrid::VoxelGrid(const SceneBounds& bounds, const Eigen::Vector3i& dims) : bounds_(bounds), dims_(dims) {
  voxel_size_m_ = bounds_.extent_m().cwiseQuotient(dims_.cast<double>());
}

StatusOr<VoxelGrid> VoxelGrid::Create(const SceneBounds& bounds, const Eigen::Vector3i& dims) {
  VoxelGrid grid(bounds, dims);
  BEHACT_RETURN_IF_ERROR(grid.Validate());
  return grid;
}

Status VoxelGrid::Validate() const {
  BEHACT_RETURN_IF_ERROR(bounds_.Validate());
  if ((dims_.array() < 1).any() || (dims_.array() > 1024).any()) {
    return InvalidArgumentError("voxel grid dims must be in [1, 1024], got " + Vec3iToString(dims_));
  }
  return Status::Ok();
}

bool VoxelGrid::TryPointToIndex(const Eigen::Vector3d& p, Eigen::Vector3i* index) const {
  if (!bounds_.Contains(p)) return false;
  for (int a = 0; a < 3; ++a) {
    int i = static_cast<int>(std::floor((p[a] - bounds_.min_m[a]) / voxel_size_m_[a]));
    (*index)[a] = i >= dims_[a] ? dims_[a] - 1 : i;  // the max bound is inside the last voxel
  }
  return true;
}

StatusOr<Eigen::Vector3i> VoxelGrid::PointToIndex(const Eigen::Vector3d& p) const {
  if (!p.allFinite()) return InvalidArgumentError("point is not finite: " + Vec3ToString(p));
  Eigen::Vector3i index;
  if (!TryPointToIndex(p, &index)) {
    return OutOfRangeError("point " + Vec3ToString(p) + " is outside the scene bounds min " +
                           Vec3ToString(bounds_.min_m) + " max " + Vec3ToString(bounds_.max_m));
  }
  return index;
}

bool VoxelGrid::IsValidIndex(const Eigen::Vector3i& index) const {
  return (index.array() >= 0).all() && (index.array() < dims_.array()).all();
}

StatusOr<Eigen::Vector3d> VoxelGrid::IndexToCenter(const Eigen::Vector3i& index) const {
  if (!IsValidIndex(index)) {
    return InvalidArgumentError("voxel index " + Vec3iToString(index) + " is outside the grid of " +
                                Vec3iToString(dims_));
  }
  return Eigen::Vector3d(bounds_.min_m.array() + (index.cast<double>().array() + 0.5) * voxel_size_m_.array());
}

int64_t VoxelGrid::FlatIndex(const Eigen::Vector3i& index) const {
  return (int64_t{index.x()} * dims_.y() + index.y()) * dims_.z() + index.z();
}

Eigen::Vector3i VoxelGrid::UnflattenIndex(int64_t flat) const {
  const int z = static_cast<int>(flat % dims_.z());
  flat /= dims_.z();
  const int y = static_cast<int>(flat % dims_.y());
  const int x = static_cast<int>(flat / dims_.y());
  return {x, y, z};
}

}  // namespace behact
