#pragma once
/// PerAct's SE(3) training augmentation: a random translation (up to +-fraction of the bounds'
/// extent per axis) and yaw (a whole number of rotation-resolution steps within +-max_yaw_deg)
/// about the bounds' centre. The same transform is applied to the point cloud and to the target
/// pose, so the label stays on the object it was on.

#include <random>

#include <Eigen/Geometry>

#include "services/common/voxel_grid.h"

namespace behact::actor {

struct AugmentationOptions {
  double translation_fraction = 0.125;
  double max_yaw_deg = 45.0;
  double rotation_resolution_deg = 5.0;
  int max_tries = 20;
};

/// A transform (base frame -> base frame) that keeps `target_m` inside `bounds`; resampled up to
/// max_tries times, then the identity. Deterministic for a given RNG state.
Eigen::Isometry3d SampleAugmentation(const SceneBounds& bounds, const Eigen::Vector3d& target_m,
                                     const AugmentationOptions& options, std::mt19937_64& rng);

}  // namespace behact::actor
