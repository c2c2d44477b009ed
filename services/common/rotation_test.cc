#include "services/common/rotation.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace behact {
namespace {

constexpr double kDeg = M_PI / 180.0;

Eigen::Quaterniond FromEuler(double a, double b, double c) {
  return RotationBinner::EulerXyzDegToQuaternion({a, b, c});
}

TEST(RotationBinnerTest, IdentityIsTheMiddleBin) {
  RotationBinner binner(5.0);
  EXPECT_EQ(binner.bins_per_axis(), 72);
  EXPECT_EQ(*binner.QuaternionToBins(Eigen::Quaterniond::Identity()), Eigen::Vector3i(36, 36, 36));
}

TEST(RotationBinnerTest, PlusAndMinus180WrapToBinZero) {
  RotationBinner binner(5.0);
  // Roll of +180 and -180 degrees are the same rotation and the same bin.
  const auto plus = *binner.QuaternionToBins(FromEuler(180, 0, 0));
  const auto minus = *binner.QuaternionToBins(FromEuler(-180, 0, 0));
  EXPECT_EQ(plus, minus);
  EXPECT_EQ(plus.x(), 0);
  // Yaw of 179 degrees rounds up to 180 which wraps to 0.
  EXPECT_EQ(binner.QuaternionToBins(FromEuler(0, 0, 179))->z(), 0);
  EXPECT_EQ(binner.QuaternionToBins(FromEuler(0, 0, -179))->z(), 0);
  EXPECT_EQ(binner.QuaternionToBins(FromEuler(0, 0, 177))->z(), 71);
}

TEST(RotationBinnerTest, DoubleCoverGivesTheSameBins) {
  RotationBinner binner(5.0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 1000; ++i) {
    Eigen::Quaterniond q(u(rng), u(rng), u(rng), u(rng));
    q.normalize();
    Eigen::Quaterniond neg(-q.w(), -q.x(), -q.y(), -q.z());
    EXPECT_EQ(*binner.QuaternionToBins(q), *binner.QuaternionToBins(neg));
  }
}

TEST(RotationBinnerTest, DecodeIsWithinHalfABinPerAxis) {
  RotationBinner binner(5.0);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 2000; ++i) {
    Eigen::Quaterniond q(u(rng), u(rng), u(rng), u(rng));
    q.normalize();
    const Eigen::Quaterniond decoded = *binner.BinsToQuaternion(*binner.QuaternionToBins(q));
    // Composing three rotations each off by at most half a bin: at most 3 * 2.5 degrees.
    EXPECT_LT(RotationDistanceRad(q, decoded), 3 * 2.5 * kDeg + 1e-9);
    const Eigen::Vector3d e = RotationBinner::QuaternionToEulerXyzDeg(q);
    if (std::abs(e.y()) > 85.0) continue;  // near gimbal lock the angles themselves are ill-defined
    const Eigen::Vector3d d = RotationBinner::QuaternionToEulerXyzDeg(decoded);
    for (int a = 0; a < 3; ++a) {
      const double diff = std::remainder(e[a] - d[a], 360.0);
      EXPECT_LE(std::abs(diff), 2.5 + 1e-6) << "axis " << a;
    }
  }
}

TEST(RotationBinnerTest, BinsRoundTripExactly) {
  RotationBinner binner(5.0);
  for (int a = 0; a < 72; a += 7) {
    for (int b = 19; b <= 53; b += 6) {  // pitch away from +-90 (bins 18 and 54)
      for (int c = 0; c < 72; c += 11) {
        const Eigen::Vector3i bins(a, b, c);
        EXPECT_EQ(*binner.QuaternionToBins(*binner.BinsToQuaternion(bins)), bins);
      }
    }
  }
}

TEST(RotationBinnerTest, GimbalLockPutsYawIntoRoll) {
  RotationBinner binner(5.0);
  for (double pitch : {90.0, -90.0}) {
    const Eigen::Quaterniond q = FromEuler(30, pitch, 40);
    const Eigen::Vector3i bins = *binner.QuaternionToBins(q);
    EXPECT_EQ(bins.z(), 36) << "yaw is set to 0 at gimbal lock";
    EXPECT_EQ(bins.y(), pitch > 0 ? 54 : 18);
    // The decoded rotation is still the same rotation (to the bin size).
    EXPECT_LT(RotationDistanceRad(q, *binner.BinsToQuaternion(bins)), 2.5 * kDeg + 1e-6);
    EXPECT_TRUE(binner.QuaternionToEulerXyzDeg(q).allFinite());
  }
}

TEST(RotationBinnerTest, BadInputIsRejected) {
  RotationBinner binner(5.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(binner.QuaternionToBins(Eigen::Quaterniond(nan, 0, 0, 0)).status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(binner.QuaternionToBins(Eigen::Quaterniond(0, 0, 0, 0)).ok());
  EXPECT_FALSE(binner.BinsToQuaternion({72, 0, 0}).ok());
  EXPECT_FALSE(binner.BinsToQuaternion({0, -1, 0}).ok());
  EXPECT_FALSE(RotationBinner::Create(7.0).ok());
  EXPECT_FALSE(RotationBinner::Create(0.0).ok());
  EXPECT_FALSE(RotationBinner::Create(nan).ok());
  EXPECT_TRUE(RotationBinner::Create(1.0).ok());
}

TEST(RotationBinnerTest, UnnormalisedQuaternionIsNormalised) {
  RotationBinner binner(5.0);
  Eigen::Quaterniond q = FromEuler(10, 20, 30);
  Eigen::Quaterniond scaled(q.coeffs() * 3.0);
  EXPECT_EQ(*binner.QuaternionToBins(q), *binner.QuaternionToBins(scaled));
}

}  // namespace
}  // namespace behact
