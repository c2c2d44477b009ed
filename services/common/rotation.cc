#include "services/common/rotation.h"

#include <cmath>
#include <string>

namespace behact {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr double kDegToRad = M_PI / 180.0;
// |sin(pitch)| above this counts as gimbal lock (pitch within ~0.01 degrees of +-90).
constexpr double kGimbalLockSin = 1.0 - 1e-10;

}  // namespace

RotationBinner::RotationBinner(double resolution_deg)
    : resolution_deg_(resolution_deg), bins_per_axis_(static_cast<int>(std::lround(360.0 / resolution_deg))) {}

StatusOr<RotationBinner> RotationBinner::Create(double resolution_deg) {
  if (!std::isfinite(resolution_deg) || resolution_deg <= 0.0 || resolution_deg > 180.0) {
    return InvalidArgumentError("rotation resolution must be in (0, 180] degrees, got " +
                                std::to_string(resolution_deg));
  }
  const double bins = 360.0 / resolution_deg;
  if (std::abs(bins - std::round(bins)) > 1e-9) {
    return InvalidArgumentError("rotation resolution must divide 360 degrees, got " + std::to_string(resolution_deg));
  }
  return RotationBinner(resolution_deg);
}

Eigen::Vector3d RotationBinner::QuaternionToEulerXyzDeg(const Eigen::Quaterniond& q) {
  const Eigen::Matrix3d r = q.normalized().toRotationMatrix();
  const double sin_b = std::clamp(-r(2, 0), -1.0, 1.0);
  double a, b, c;
  if (sin_b > kGimbalLockSin) {  // b = +90: only a - c is determined
    b = M_PI / 2;
    c = 0.0;
    a = std::atan2(r(0, 1), r(1, 1));
  } else if (sin_b < -kGimbalLockSin) {  // b = -90: only a + c is determined
    b = -M_PI / 2;
    c = 0.0;
    a = std::atan2(-r(0, 1), r(1, 1));
  } else {
    b = std::asin(sin_b);
    a = std::atan2(r(2, 1), r(2, 2));
    c = std::atan2(r(1, 0), r(0, 0));
  }
  return Eigen::Vector3d(a, b, c) * kRadToDeg;
}

Eigen::Quaterniond RotationBinner::EulerXyzDegToQuaternion(const Eigen::Vector3d& e) {
  const Eigen::Vector3d r = e * kDegToRad;
  return Eigen::Quaterniond(Eigen::AngleAxisd(r.z(), Eigen::Vector3d::UnitZ()) *
                            Eigen::AngleAxisd(r.y(), Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(r.x(), Eigen::Vector3d::UnitX()));
}

StatusOr<Eigen::Vector3i> RotationBinner::QuaternionToBins(const Eigen::Quaterniond& q) const {
  if (!q.coeffs().allFinite()) return InvalidArgumentError("quaternion is not finite");
  if (q.norm() < 1e-9) return InvalidArgumentError("quaternion has zero norm");
  const Eigen::Vector3d shifted = QuaternionToEulerXyzDeg(q).array() + 180.0;  // [0, 360]
  Eigen::Vector3i bins;
  for (int a = 0; a < 3; ++a) {
    int bin = static_cast<int>(std::lround(shifted[a] / resolution_deg_));
    bins[a] = bin >= bins_per_axis_ ? bin - bins_per_axis_ : bin;  // 360 degrees wraps to 0
  }
  return bins;
}

bool RotationBinner::AreValidBins(const Eigen::Vector3i& bins) const {
  return (bins.array() >= 0).all() && (bins.array() < bins_per_axis_).all();
}

StatusOr<Eigen::Quaterniond> RotationBinner::BinsToQuaternion(const Eigen::Vector3i& bins) const {
  if (!AreValidBins(bins)) {
    return InvalidArgumentError("rotation bins (" + std::to_string(bins.x()) + ", " + std::to_string(bins.y()) + ", " +
                                std::to_string(bins.z()) + ") must be in [0, " + std::to_string(bins_per_axis_) + ")");
  }
  const Eigen::Vector3d euler = bins.cast<double>() * resolution_deg_ - Eigen::Vector3d::Constant(180.0);
  return EulerXyzDegToQuaternion(euler);
}

double RotationDistanceRad(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const double d = std::abs(a.normalized().dot(b.normalized()));
  return 2.0 * std::acos(std::min(1.0, d));
}

}  // namespace behact
