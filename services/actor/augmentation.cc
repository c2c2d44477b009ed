#include "services/actor/augmentation.h"

#include <cmath>

namespace behact::actor {

Eigen::Isometry3d SampleAugmentation(const SceneBounds& bounds, const Eigen::Vector3d& target_m,
                                     const AugmentationOptions& o, std::mt19937_64& rng) {
  const Eigen::Vector3d centre = 0.5 * (bounds.min_m + bounds.max_m);
  const Eigen::Vector3d extent = bounds.extent_m();
  const int yaw_steps =
      o.rotation_resolution_deg > 0 ? int(std::floor(o.max_yaw_deg / o.rotation_resolution_deg + 1e-9)) : 0;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> yaw(-yaw_steps, yaw_steps);
  for (int tries = 0; tries < o.max_tries; ++tries) {
    Eigen::Vector3d t;
    for (int a = 0; a < 3; ++a) t[a] = u(rng) * o.translation_fraction * extent[a];
    const double yaw_rad = yaw(rng) * o.rotation_resolution_deg * M_PI / 180.0;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translate(centre + t);
    T.rotate(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()));
    T.translate(-centre);
    if (bounds.Contains(T * target_m)) return T;
  }
  return Eigen::Isometry3d::Identity();
}

}  // namespace behact::actor
