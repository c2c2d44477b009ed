#include "services/actor/voxelizer.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>
#include <type_traits>

#include <sys/mman.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace behact::actor {

PointView ViewOf(const PointCloud& cloud) {
  PointView v;
  v.x = cloud.xyz.data();
  v.y = cloud.xyz.data() + 1;
  v.z = cloud.xyz.data() + 2;
  v.r = cloud.rgb.data();
  v.g = cloud.rgb.data() + 1;
  v.b = cloud.rgb.data() + 2;
  v.count = cloud.size();
  v.stride_bytes = 0;  // marks the SoA layout: xyz stride 12 bytes, rgb stride 3 bytes
  return v;
}

Status ValidateFrame(const RgbdFrame& f) {
  const auto& in = f.intrinsics;
  const std::string name = "frame '" + f.camera_name + "': ";
  if (in.width <= 0 || in.height <= 0) return InvalidArgumentError(name + "missing or invalid image size");
  if (!(in.fx > 0) || !(in.fy > 0) || !std::isfinite(in.cx) || !std::isfinite(in.cy) || !std::isfinite(in.fx) ||
      !std::isfinite(in.fy)) {
    return InvalidArgumentError(name + "missing or invalid intrinsics");
  }
  const size_t n = size_t(in.width) * size_t(in.height);
  if (f.depth_m.size() != n) {
    return InvalidArgumentError(name + "depth has " + std::to_string(f.depth_m.size()) + " values, expected " +
                                std::to_string(n));
  }
  if (f.rgb.size() != 3 * n) {
    return InvalidArgumentError(name + "rgb has " + std::to_string(f.rgb.size()) + " bytes, expected " +
                                std::to_string(3 * n));
  }
  if (!f.T_base_camera.matrix().allFinite()) return InvalidArgumentError(name + "camera pose is not finite");
  return Status::Ok();
}

StatusOr<size_t> BackProject(const RgbdFrame& f, const SceneBounds* crop, PointCloud* cloud) {
  BEHACT_RETURN_IF_ERROR(ValidateFrame(f));
  const auto& in = f.intrinsics;
  const Eigen::Matrix3f R = f.T_base_camera.linear().cast<float>();
  const Eigen::Vector3f t = f.T_base_camera.translation().cast<float>();
  const float fx_inv = float(1.0 / in.fx), fy_inv = float(1.0 / in.fy);
  const float cx = float(in.cx), cy = float(in.cy);
  float lo[3] = {-INFINITY, -INFINITY, -INFINITY}, hi[3] = {INFINITY, INFINITY, INFINITY};
  if (crop) {
    for (int a = 0; a < 3; ++a) lo[a] = float(crop->min_m[a]), hi[a] = float(crop->max_m[a]);
  }
  const size_t before = cloud->size();
  cloud->xyz.reserve(cloud->xyz.size() + f.depth_m.size() * 3);
  cloud->rgb.reserve(cloud->rgb.size() + f.depth_m.size() * 3);
  const float* depth = f.depth_m.data();
  const uint8_t* rgb = f.rgb.data();
  for (int v = 0; v < in.height; ++v) {
    const float yc = (float(v) - cy) * fy_inv;
    for (int u = 0; u < in.width; ++u) {
      const size_t p = size_t(v) * in.width + u;
      const float d = depth[p];
      if (!(d > 0.f) || !std::isfinite(d)) continue;
      const float xc = (float(u) - cx) * fx_inv * d, ycd = yc * d;
      const float bx = R(0, 0) * xc + R(0, 1) * ycd + R(0, 2) * d + t[0];
      const float by = R(1, 0) * xc + R(1, 1) * ycd + R(1, 2) * d + t[1];
      const float bz = R(2, 0) * xc + R(2, 1) * ycd + R(2, 2) * d + t[2];
      if (bx < lo[0] || bx > hi[0] || by < lo[1] || by > hi[1] || bz < lo[2] || bz > hi[2]) continue;
      cloud->xyz.insert(cloud->xyz.end(), {bx, by, bz});
      cloud->rgb.insert(cloud->rgb.end(), {rgb[3 * p], rgb[3 * p + 1], rgb[3 * p + 2]});
    }
  }
  return cloud->size() - before;
}

void TransformCloud(const Eigen::Isometry3d& T, PointCloud* cloud) {
  const Eigen::Matrix3f R = T.linear().cast<float>();
  const Eigen::Vector3f t = T.translation().cast<float>();
  float* p = cloud->xyz.data();
  const size_t n = cloud->size();
  for (size_t i = 0; i < n; ++i, p += 3) {
    const Eigen::Vector3f q = R * Eigen::Vector3f(p[0], p[1], p[2]) + t;
    p[0] = q[0], p[1] = q[1], p[2] = q[2];
  }
}

Voxelizer::Voxelizer(const VoxelGrid& grid) : grid_(grid) {
  const int64_t n = grid_.num_voxels();
  // Tables under one huge page (small grids) are cache-line aligned only.
  constexpr size_t kHuge = size_t(2) << 20;
  const size_t need = size_t(n) * sizeof(uint32_t);
  const size_t align = need >= kHuge ? kHuge : 64;
  const size_t bytes = (need + align - 1) / align * align;
  void* table = std::aligned_alloc(align, bytes);
  if (table == nullptr) throw std::bad_alloc();
#if defined(MADV_HUGEPAGE)
  // Advice only: without huge pages the table works the same, more slowly.
  if (align == kHuge) madvise(table, bytes, MADV_HUGEPAGE);
#endif
  slot_.reset(static_cast<uint32_t*>(table));
  std::fill_n(slot_.get(), size_t(n), kNoSlot);
}

void Voxelizer::FreeDeleter::operator()(uint32_t* p) const { std::free(p); }

namespace {

struct BinState {
  uint32_t* slot;
  int32_t* flat_out;
  float* feat;  // the output rows, which hold the sums until the final pass
  int32_t m;
};

constexpr uint32_t kEmpty = 0xffffffffu;  // Voxelizer::kNoSlot

// Bins one in-bounds point, with no branch on whether its voxel is new: a new voxel's slot is
// m, and its sums start from zero through a mask.
[[gnu::always_inline]] inline void Bin(BinState& st, int32_t flat, float x, float y, float z, float r, float g, float b,
                                       float fi, float fj, float fk) {
  const uint32_t e = st.slot[flat];
  const bool fresh = e == kEmpty;
  const int32_t s = fresh ? st.m : int32_t(e);
  st.slot[flat] = uint32_t(s);
  st.flat_out[s] = flat;
  st.m += fresh;
  float* f = st.feat + size_t(s) * kVoxelFeatures;  // sums: x y z r g b, then i j k, count
  if (fresh) {
    f[0] = x, f[1] = y, f[2] = z, f[3] = r, f[4] = g, f[5] = b, f[9] = 1.f;
  } else {
    f[0] += x, f[1] += y, f[2] += z, f[3] += r, f[4] += g, f[5] += b, f[9] += 1.f;
  }
  f[6] = fi, f[7] = fj, f[8] = fk;
}

#if defined(__SSE2__)
// The same as Bin with the point already in output order: xyzr = (x, y, z, r), gbij = (g, b,
// i/dx, j/dy), k = k/dz. The row (x y z r | g b i j | k n) holds the sums until the final pass;
// a new voxel's row is written outright, an occupied one's is added to (its index lanes kept).
[[gnu::always_inline]] inline void BinVec(BinState& st, int32_t flat, __m128 xyzr, __m128 gbij, float k,
                                          __m128 gb_mask) {
  const uint32_t e = st.slot[flat];
  if (e == kEmpty) {
    const int32_t s = st.m++;
    st.slot[flat] = uint32_t(s);
    st.flat_out[s] = flat;
    float* f = st.feat + size_t(s) * kVoxelFeatures;
    _mm_storeu_ps(f, xyzr);
    _mm_storeu_ps(f + 4, gbij);
    f[8] = k, f[9] = 1.f;
  } else {
    float* f = st.feat + size_t(e) * kVoxelFeatures;
    _mm_storeu_ps(f, _mm_add_ps(_mm_loadu_ps(f), xyzr));
    _mm_storeu_ps(f + 4, _mm_add_ps(_mm_loadu_ps(f + 4), _mm_and_ps(gbij, gb_mask)));
    f[9] += 1.f;
  }
}
#endif

}  // namespace

size_t Voxelizer::Voxelize(const PointView& pts, SparseVoxels* out) {
  const Eigen::Vector3i d = grid_.dims();
  const Eigen::Vector3d mn = grid_.bounds().min_m, mx = grid_.bounds().max_m;
  const float min0 = float(mn.x()), min1 = float(mn.y()), min2 = float(mn.z());
  const float max0 = float(mx.x()), max1 = float(mx.y()), max2 = float(mx.z());
  const float inv0 = float(d.x() / (mx.x() - mn.x())), inv1 = float(d.y() / (mx.y() - mn.y())),
              inv2 = float(d.z() / (mx.z() - mn.z()));
  const int dx = d.x(), dy = d.y(), dz = d.z();
  const float fx = 1.f / float(dx), fy = 1.f / float(dy), fz = 1.f / float(dz);
  const bool soa = pts.stride_bytes == 0;
  const size_t fs = soa ? 12 : pts.stride_bytes, cs = soa ? 3 : pts.stride_bytes;
  // Grow-only scratch: no allocation and no clearing once warmed up. At most one slot per point
  // and per voxel.
  const size_t max_slots = std::min(pts.count, size_t(grid_.num_voxels()));
  if (out->flat_index.size() < max_slots) out->flat_index.resize(max_slots);
  if (out->features.size() < max_slots * kVoxelFeatures) out->features.resize(max_slots * kVoxelFeatures);
  BinState st{slot_.get(), out->flat_index.data(), out->features.data(), 0};
  const char* px = reinterpret_cast<const char*>(pts.x);
  const char* py = reinterpret_cast<const char*>(pts.y);
  const char* pz = reinterpret_cast<const char*>(pts.z);
  const uint8_t* pr = pts.r;
  const uint8_t* pg = pts.g;
  const uint8_t* pb = pts.b;
  size_t landed = 0;

  size_t i = 0;
#if defined(__SSE2__)
  // x, y, z adjacent in memory (PointCloud, pcl::PointXYZ*): one 16-byte load per point. The
  // load reads one float past z, so the last point of a 12-byte-stride cloud goes the scalar way.
  const bool adjacent = py == px + 4 && pz == px + 8;
  if (adjacent) {
    const size_t vec_end = fs >= 16 ? pts.count : (pts.count > 0 ? pts.count - 1 : 0);
    const __m128 vmin = _mm_set_ps(0.f, min2, min1, min0), vmax = _mm_set_ps(0.f, max2, max1, max0);
    const __m128 vinv = _mm_set_ps(0.f, inv2, inv1, inv0);
    const __m128 vlast = _mm_set_ps(0.f, float(dz - 1), float(dy - 1), float(dx - 1));
    const __m128 vf = _mm_set_ps(0.f, fz, fy, fx);
    const __m128 xyz_mask = _mm_castsi128_ps(_mm_set_epi32(0, -1, -1, -1));
    const int32_t sdx = dy * dz;
    // Chunks of points in two passes: (1) crop and quantise, keeping the landed points' output
    // rows in a small L1-resident buffer; (2) bin them, prefetching the slot-table entries 32
    // points ahead, for the cold table of a fresh frame (on bench_voxelizer's warm cache the
    // prefetch is neutral).
    constexpr size_t kChunk = 256, kAhead = 32;
    alignas(16) int32_t flat_buf[kChunk];
    alignas(16) float k_buf[kChunk];
    alignas(16) __m128 xyzr_buf[kChunk], gbij_buf[kChunk];
    const __m128i zero = _mm_setzero_si128();
    const __m128 gb_mask = _mm_castsi128_ps(_mm_set_epi32(0, 0, -1, -1));
    const __m128 r_lane = _mm_castsi128_ps(_mm_set_epi32(-1, 0, 0, 0));
    // Colour bytes: kAnywhere (three byte loads), kRgb (r g b adjacent: PointCloud) or kBgr (b g r
    // adjacent: pcl::PointXYZRGB's BGRA); the adjacent layouts take one 4-byte load, which reads
    // one byte past the colour, so their last point goes the scalar way.
    enum ColourLayout { kAnywhere, kRgb, kBgr };
    const uint8_t* c0 = std::min(pr, pb);
    const ColourLayout layout = pg != c0 + 1               ? kAnywhere
                                : pr == c0 && pb == c0 + 2 ? kRgb
                                : pb == c0 && pr == c0 + 2 ? kBgr
                                                           : kAnywhere;
    size_t vec_end_here = vec_end;
    if (layout != kAnywhere && vec_end_here == pts.count && vec_end_here > 0) --vec_end_here;
    auto bin_chunks = [&](auto layout_tag) {
      constexpr ColourLayout kLayout = decltype(layout_tag)::value;
      while (i < vec_end_here) {
        const size_t end = std::min(vec_end_here, i + kChunk);
        size_t n = 0;
        for (; i < end; ++i) {
          const __m128 p = _mm_loadu_ps(reinterpret_cast<const float*>(px + i * fs));
          // NaN fails every comparison, so it is rejected here too.
          const int in = _mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(p, vmin), _mm_cmple_ps(p, vmax)));
          if ((in & 7) != 7) continue;
          // min(., dims - 1) in float before truncating = clamping the truncated index (q >= 0 here).
          const __m128i q = _mm_cvttps_epi32(_mm_min_ps(_mm_mul_ps(_mm_sub_ps(p, vmin), vinv), vlast));
          flat_buf[n] = _mm_cvtsi128_si32(q) * sdx + _mm_cvtsi128_si32(_mm_shuffle_epi32(q, 0x55)) * dz +
                        _mm_cvtsi128_si32(_mm_shuffle_epi32(q, 0xAA));
          const __m128 ijk = _mm_mul_ps(_mm_cvtepi32_ps(q), vf);
          int32_t word;
          if constexpr (kLayout == kAnywhere) {
            word = int(pr[i * cs]) | int(pg[i * cs]) << 8 | int(pb[i * cs]) << 16;
          } else {
            std::memcpy(&word, c0 + i * cs, 4);
          }
          // Lanes: (r, g, b, .) or, for kBgr, (b, g, r, .).
          const __m128 c = _mm_cvtepi32_ps(_mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(word), zero), zero));
          if constexpr (kLayout == kBgr) {
            xyzr_buf[n] =
                _mm_or_ps(_mm_and_ps(p, xyz_mask), _mm_and_ps(_mm_shuffle_ps(c, c, _MM_SHUFFLE(2, 3, 3, 3)), r_lane));
            gbij_buf[n] = _mm_shuffle_ps(c, ijk, _MM_SHUFFLE(1, 0, 0, 1));
          } else {
            xyzr_buf[n] =
                _mm_or_ps(_mm_and_ps(p, xyz_mask), _mm_and_ps(_mm_shuffle_ps(c, c, _MM_SHUFFLE(0, 3, 3, 3)), r_lane));
            gbij_buf[n] = _mm_shuffle_ps(c, ijk, _MM_SHUFFLE(1, 0, 2, 1));
          }
          k_buf[n] = _mm_cvtss_f32(_mm_shuffle_ps(ijk, ijk, _MM_SHUFFLE(2, 2, 2, 2)));
          ++n;
        }
        for (size_t k = 0; k < std::min(n, kAhead); ++k) {
          _mm_prefetch(reinterpret_cast<const char*>(st.slot + flat_buf[k]), _MM_HINT_T0);
        }
        for (size_t k = 0; k < n; ++k) {
          if (k + kAhead < n) _mm_prefetch(reinterpret_cast<const char*>(st.slot + flat_buf[k + kAhead]), _MM_HINT_T0);
          BinVec(st, flat_buf[k], xyzr_buf[k], gbij_buf[k], k_buf[k], gb_mask);
        }
        landed += n;
      }
    };
    if (layout == kRgb)
      bin_chunks(std::integral_constant<ColourLayout, kRgb>{});
    else if (layout == kBgr)
      bin_chunks(std::integral_constant<ColourLayout, kBgr>{});
    else
      bin_chunks(std::integral_constant<ColourLayout, kAnywhere>{});
  }
#endif
  for (; i < pts.count; ++i) {
    const float x = *reinterpret_cast<const float*>(px + i * fs);
    const float y = *reinterpret_cast<const float*>(py + i * fs);
    const float z = *reinterpret_cast<const float*>(pz + i * fs);
    // NaN fails every comparison, so it is rejected here too.
    if (!(x >= min0 && x <= max0 && y >= min1 && y <= max1 && z >= min2 && z <= max2)) continue;
    int ix = int((x - min0) * inv0), iy = int((y - min1) * inv1), iz = int((z - min2) * inv2);
    ix = ix >= dx ? dx - 1 : ix;
    iy = iy >= dy ? dy - 1 : iy;
    iz = iz >= dz ? dz - 1 : iz;
    Bin(st, (ix * dy + iy) * dz + iz, x, y, z, pr[i * cs], pg[i * cs], pb[i * cs], float(ix) * fx, float(iy) * fy,
        float(iz) * fz);
    ++landed;
  }
  const int32_t m = st.m;
  out->count = size_t(m);
  // The slot entries set by this call are reset in the final pass, while still cached.
  const int32_t* flat_out = out->flat_index.data();
  uint32_t* slot = slot_.get();

  // Means, rgb to [-1, 1]; index features as stored; occupancy.
  constexpr float kRgb = 2.f / 255.f;
  float* feat = out->features.data();
  int32_t s = 0;
#if defined(__SSE2__)
  // Row = (x y z r | g b i j | k n): two 4-lane multiply-adds and two scalars per voxel.
  const __m128 scale_a = _mm_set_ps(kRgb, 1.f, 1.f, 1.f), offset_a = _mm_set_ps(-1.f, 0.f, 0.f, 0.f);
  const __m128 scale_b = _mm_set_ps(0.f, 0.f, kRgb, kRgb), offset_b = _mm_set_ps(0.f, 0.f, -1.f, -1.f);
  const __m128 keep_ij = _mm_castsi128_ps(_mm_set_epi32(-1, -1, 0, 0));
  for (; s < m; ++s) {
    float* f = feat + size_t(s) * kVoxelFeatures;
    slot[flat_out[s]] = kNoSlot;
    const __m128 inv = _mm_set1_ps(1.f / f[9]);  // f[9]: the point count
    _mm_storeu_ps(f, _mm_add_ps(_mm_mul_ps(_mm_loadu_ps(f), _mm_mul_ps(inv, scale_a)), offset_a));
    const __m128 b = _mm_loadu_ps(f + 4);
    const __m128 gb = _mm_add_ps(_mm_mul_ps(b, _mm_mul_ps(inv, scale_b)), offset_b);
    _mm_storeu_ps(f + 4, _mm_or_ps(_mm_andnot_ps(keep_ij, gb), _mm_and_ps(keep_ij, b)));
    f[9] = 1.f;
  }
#endif
  for (; s < m; ++s) {
    float* f = feat + size_t(s) * kVoxelFeatures;
    slot[flat_out[s]] = kNoSlot;
    const float inv = 1.f / f[9];  // f[9]: the point count
    f[0] *= inv, f[1] *= inv, f[2] *= inv;
    f[3] = f[3] * inv * kRgb - 1.f, f[4] = f[4] * inv * kRgb - 1.f, f[5] = f[5] * inv * kRgb - 1.f;
    f[9] = 1.f;
  }
  return landed;
}

void Voxelizer::ToDense(const SparseVoxels& sparse, float* dense) const {
  // One streaming write pass for the empty grid (zeros plus the index features), then the
  // occupied rows on top.
  const Eigen::Vector3i d = grid_.dims();
  std::vector<float> vk(size_t(d.z()));
  for (int k = 0; k < d.z(); ++k) vk[size_t(k)] = float(k) / d.z();
  float* f = dense;
  for (int i = 0; i < d.x(); ++i) {
    const float vi = float(i) / d.x();
    for (int j = 0; j < d.y(); ++j) {
      const float vj = float(j) / d.y();
      for (int k = 0; k < d.z(); ++k, f += kVoxelFeatures) {
        f[0] = 0.f, f[1] = 0.f, f[2] = 0.f, f[3] = 0.f, f[4] = 0.f, f[5] = 0.f;
        f[6] = vi, f[7] = vj, f[8] = vk[size_t(k)], f[9] = 0.f;
      }
    }
  }
  for (size_t s = 0; s < sparse.size(); ++s) {
    std::memcpy(dense + size_t(sparse.flat_index[s]) * kVoxelFeatures, &sparse.features[s * kVoxelFeatures],
                kVoxelFeatures * sizeof(float));
  }
}

Status Voxelizer::VoxelizeFrames(const std::vector<RgbdFrame>& frames, float* dense) {
  if (frames.empty()) return InvalidArgumentError("observation has no camera frames");
  scratch_cloud_.clear();
  for (const RgbdFrame& f : frames) {
    auto n = BackProject(f, &grid_.bounds(), &scratch_cloud_);
    if (!n.ok()) return n.status();
  }
  if (scratch_cloud_.size() == 0) {
    return InvalidArgumentError("no valid depth inside the workspace bounds (empty or all-invalid depth)");
  }
  Voxelize(ViewOf(scratch_cloud_), &scratch_sparse_);
  ToDense(scratch_sparse_, dense);
  return Status::Ok();
}

}  // namespace behact::actor
