#pragma once
/// Rotation discretisation into three Euler-angle bins, with PerAct's conventions.
///
/// A unit quaternion is turned into extrinsic x-y-z Euler angles (R = Rz(c) Ry(b) Rx(a),
/// scipy's 'xyz'), each shifted by +180 degrees and rounded to the nearest multiple
/// of the resolution; the bin equal to 360/res wraps to 0. Decoding maps bin k to
/// k*res - 180 degrees. At gimbal lock (b = +-90 degrees) the yaw angle c is set to 0.
/// q and -q give the same bins.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "services/common/status.h"

namespace behact {

class RotationBinner {
 public:
  /// `resolution_deg` must divide 360 (5 by default, the paper's and PerAct's value).
  explicit RotationBinner(double resolution_deg = 5.0);
  static StatusOr<RotationBinner> Create(double resolution_deg);

  double resolution_deg() const { return resolution_deg_; }
  /// Bins per axis: 360 / resolution (72 at 5 degrees).
  int bins_per_axis() const { return bins_per_axis_; }

  /// Bins (roll, pitch, yaw) of `q`; INVALID_ARGUMENT for a non-finite or zero quaternion.
  StatusOr<Eigen::Vector3i> QuaternionToBins(const Eigen::Quaterniond& q) const;
  /// Orientation at the bins' centre; INVALID_ARGUMENT when a bin is outside [0, bins_per_axis).
  StatusOr<Eigen::Quaterniond> BinsToQuaternion(const Eigen::Vector3i& bins) const;
  bool AreValidBins(const Eigen::Vector3i& bins) const;

  /// Extrinsic xyz Euler angles in degrees, each in [-180, 180], b in [-90, 90].
  static Eigen::Vector3d QuaternionToEulerXyzDeg(const Eigen::Quaterniond& q);
  static Eigen::Quaterniond EulerXyzDegToQuaternion(const Eigen::Vector3d& euler_deg);

 private:
  double resolution_deg_;
  int bins_per_axis_;
};

/// Geodesic angle between two orientations, radians in [0, pi].
double RotationDistanceRad(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

}  // namespace behact
