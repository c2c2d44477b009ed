#include "services/actor/conv_kernels.h"

#include <vector>

#if defined(__x86_64__)
#include <immintrin.h>
#define BEHACT_AVX2 __attribute__((target("avx2,fma")))
#endif

namespace behact::actor {

#if defined(__x86_64__)
namespace {

// The input rows a (b, x, y) output row reads: up to 3 x 3 of them (fewer at the grid's faces),
// each with the taps of its (dx, dy) in the transposed weight.
struct Rows {
  const float* row[9];
  const float* taps[9];  // the weights of (dx, dy, dz = -1), then dz = 0 and +1, C floats each
  int n = 0;
};

// Eight sums: lane k of the result is the sum of acc[k]'s eight lanes.
BEHACT_AVX2 inline __m256 SumEach(const __m256 acc[8]) {
  const __m256 s01 = _mm256_hadd_ps(acc[0], acc[1]), s23 = _mm256_hadd_ps(acc[2], acc[3]);
  const __m256 s45 = _mm256_hadd_ps(acc[4], acc[5]), s67 = _mm256_hadd_ps(acc[6], acc[7]);
  const __m256 s0123 = _mm256_hadd_ps(s01, s23), s4567 = _mm256_hadd_ps(s45, s67);
  return _mm256_add_ps(_mm256_permute2f128_ps(s0123, s4567, 0x20), _mm256_permute2f128_ps(s0123, s4567, 0x31));
}

BEHACT_AVX2 inline float SumLanes(__m256 v) {
  __m128 s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  s = _mm_add_ps(s, _mm_movehl_ps(s, s));
  s = _mm_add_ss(s, _mm_movehdup_ps(s));
  return _mm_cvtss_f32(s);
}

// Eight output voxels z0 .. z0 + 7, all with both z neighbours inside the grid: every tap's
// input is there, and the eight sums stay in registers.
template <int kC>
BEHACT_AVX2 inline void Block8(const Rows& r, int z0, int runtime_c, float bias, float* out) {
  const int C = kC > 0 ? kC : runtime_c;
  __m256 acc[8];
#pragma GCC unroll 8
  for (auto& a : acc) a = _mm256_setzero_ps();
  for (int i = 0; i < r.n; ++i) {
    for (int dz = -1; dz <= 1; ++dz) {
      const float* w = r.taps[i] + (dz + 1) * C;
      const float* src = r.row[i] + int64_t(z0 + dz) * C;
      for (int c = 0; c < C; c += 8) {
        const __m256 wv = _mm256_loadu_ps(w + c);
#pragma GCC unroll 8
        for (int k = 0; k < 8; ++k) acc[k] = _mm256_fmadd_ps(_mm256_loadu_ps(src + k * C + c), wv, acc[k]);
      }
    }
  }
  _mm256_storeu_ps(out + z0, _mm256_add_ps(SumEach(acc), _mm256_set1_ps(bias)));
}

// One output voxel, any z: taps beyond the grid's z faces are skipped (zero padding). One sum
// per dz, so that three FMA chains run side by side.
template <int kC>
BEHACT_AVX2 inline void Voxel(const Rows& r, int z, int Z, int runtime_c, float bias, float* out) {
  const int C = kC > 0 ? kC : runtime_c;
  __m256 acc[3] = {_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps()};
  for (int i = 0; i < r.n; ++i) {
    for (int dz = -1; dz <= 1; ++dz) {
      const int zz = z + dz;
      if (zz < 0 || zz >= Z) continue;
      const float* w = r.taps[i] + (dz + 1) * C;
      const float* src = r.row[i] + int64_t(zz) * C;
      for (int c = 0; c < C; c += 8) {
        acc[dz + 1] = _mm256_fmadd_ps(_mm256_loadu_ps(src + c), _mm256_loadu_ps(w + c), acc[dz + 1]);
      }
    }
  }
  out[z] = SumLanes(_mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), acc[2])) + bias;
}

template <int kC>
BEHACT_AVX2 void Run(const float* in, int X, int Y, int Z, int C, const float* wt, float bias, int64_t s0, int64_t s1,
                     float* out) {
  for (int64_t s = s0; s < s1; ++s) {
    const int64_t b = s / X;
    const int x = int(s % X);
    for (int y = 0; y < Y; ++y) {
      Rows r;
      for (int dx = -1; dx <= 1; ++dx) {
        if (x + dx < 0 || x + dx >= X) continue;
        for (int dy = -1; dy <= 1; ++dy) {
          if (y + dy < 0 || y + dy >= Y) continue;
          r.row[r.n] = in + ((b * X + (x + dx)) * Y + (y + dy)) * int64_t(Z) * C;
          r.taps[r.n] = wt + ((dx + 1) * 9 + (dy + 1) * 3) * C;
          ++r.n;
        }
      }
      float* o = out + (s * Y + y) * Z;
      // Voxel 0 and Z - 1 have a neighbour outside the grid; blocks of eight cover 1 .. Z - 2,
      // the last one overlapping the one before where Z - 2 is not a multiple of 8 (its voxels
      // are computed twice, to the same values).
      if (Z - 2 >= 8) {
        for (int z = 1; z + 8 <= Z - 1; z += 8) Block8<kC>(r, z, C, bias, o);
        if ((Z - 2) % 8 != 0) Block8<kC>(r, Z - 9, C, bias, o);
      } else {
        for (int z = 1; z < Z - 1; ++z) Voxel<kC>(r, z, Z, C, bias, o);
      }
      Voxel<kC>(r, 0, Z, C, bias, o);
      if (Z > 1) Voxel<kC>(r, Z - 1, Z, C, bias, o);
    }
  }
}

}  // namespace

bool Conv3x3x3ToOneSupported(int channels) {
  static const bool cpu = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return cpu && channels > 0 && channels % 8 == 0;
}

void Conv3x3x3ToOne(const float* in, int64_t batch, int X, int Y, int Z, int channels, const float* weight, float bias,
                    int64_t slice_begin, int64_t slice_end, float* out) {
  if (slice_end > batch * X) slice_end = batch * X;
  // [C, 27] -> [27, C]: each tap's weights over the channels, as the input stores them.
  std::vector<float> wt(size_t(27) * size_t(channels));
  for (int c = 0; c < channels; ++c) {
    for (int t = 0; t < 27; ++t) wt[size_t(t) * size_t(channels) + size_t(c)] = weight[size_t(c) * 27 + size_t(t)];
  }
  // 8 channels (the presets' refinement width) with the channel loop unrolled by the compiler.
  if (channels == 8) {
    Run<8>(in, X, Y, Z, channels, wt.data(), bias, slice_begin, slice_end, out);
  } else {
    Run<0>(in, X, Y, Z, channels, wt.data(), bias, slice_begin, slice_end, out);
  }
}

#else

bool Conv3x3x3ToOneSupported(int) { return false; }

void Conv3x3x3ToOne(const float*, int64_t, int, int, int, int, const float*, float, int64_t, int64_t, float*) {}

#endif

}  // namespace behact::actor
