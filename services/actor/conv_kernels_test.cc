#include "services/actor/conv_kernels.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace behact::actor {
namespace {

// The definition: out[b, x, y, z] = bias + sum over c and the 27 neighbours inside the grid of
// in[b, x + dx, y + dy, z + dz, c] * weight[c, dx + 1, dy + 1, dz + 1].
std::vector<float> Reference(const std::vector<float>& in, int B, int X, int Y, int Z, int C,
                             const std::vector<float>& w, float bias) {
  std::vector<float> out(size_t(B) * X * Y * Z);
  for (int b = 0; b < B; ++b)
    for (int x = 0; x < X; ++x)
      for (int y = 0; y < Y; ++y)
        for (int z = 0; z < Z; ++z) {
          double sum = bias;
          for (int dx = -1; dx <= 1; ++dx)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dz = -1; dz <= 1; ++dz) {
                const int xx = x + dx, yy = y + dy, zz = z + dz;
                if (xx < 0 || xx >= X || yy < 0 || yy >= Y || zz < 0 || zz >= Z) continue;
                for (int c = 0; c < C; ++c) {
                  sum += double(in[((size_t(b) * X + xx) * Y + yy) * Z * C + size_t(zz) * C + c]) *
                         w[size_t(c) * 27 + size_t((dx + 1) * 9 + (dy + 1) * 3 + (dz + 1))];
                }
              }
          out[((size_t(b) * X + x) * Y + y) * Z + z] = float(sum);
        }
  return out;
}

TEST(Conv3x3x3ToOneTest, MatchesTheDefinitionOnEveryGridShape) {
  if (!Conv3x3x3ToOneSupported(8)) GTEST_SKIP() << "this CPU has no AVX2 and FMA";
  EXPECT_FALSE(Conv3x3x3ToOneSupported(4));
  EXPECT_FALSE(Conv3x3x3ToOneSupported(0));
  std::mt19937 rng(3);
  std::normal_distribution<float> n01;
  // Z from 1 (every voxel on both z faces) through 8-voxel blocks with and without a remainder.
  struct Shape {
    int B, X, Y, Z, C;
  };
  for (const Shape s : {Shape{1, 1, 1, 1, 8}, Shape{2, 3, 2, 9, 8}, Shape{1, 4, 5, 10, 16}, Shape{2, 6, 6, 18, 8},
                        Shape{1, 2, 3, 40, 24}}) {
    std::vector<float> in(size_t(s.B) * s.X * s.Y * s.Z * s.C), w(size_t(s.C) * 27);
    for (float& v : in) v = n01(rng);
    for (float& v : w) v = n01(rng);
    const float bias = 0.25f;
    const auto want = Reference(in, s.B, s.X, s.Y, s.Z, s.C, w, bias);
    std::vector<float> got(want.size(), NAN);
    // In two calls over the output slices, as two threads would split it.
    const int64_t slices = int64_t(s.B) * s.X, mid = slices / 2;
    Conv3x3x3ToOne(in.data(), s.B, s.X, s.Y, s.Z, s.C, w.data(), bias, 0, mid, got.data());
    Conv3x3x3ToOne(in.data(), s.B, s.X, s.Y, s.Z, s.C, w.data(), bias, mid, slices, got.data());
    for (size_t i = 0; i < want.size(); ++i) {
      ASSERT_NEAR(got[i], want[i], 1e-4f * (1.f + std::fabs(want[i])))
          << "voxel " << i << " of " << s.B << "x" << s.X << "x" << s.Y << "x" << s.Z << ", C " << s.C;
    }
  }
}

}  // namespace
}  // namespace behact::actor
