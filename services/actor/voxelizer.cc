#include "services/actor/voxelizer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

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
  slot_.assign(size_t(n), 0);
}

namespace {

struct BinState {
  uint64_t* slot;
  int32_t* flat_out;
  float* feat;  // the output rows, which hold the sums until the final pass
  uint64_t gen;  // this call's generation, shifted into the upper 32 bits
  int32_t m;
};

// Bins one in-bounds point, with no branch on whether its voxel is new: a new voxel's slot is
// m, and its sums start from zero through a mask.
[[gnu::always_inline]] inline void Bin(BinState& st, int32_t flat, float x, float y, float z, float r, float g,
                                      float b, float fi, float fj, float fk) {
  const uint64_t e = st.slot[flat];
  const bool fresh = (e & ~uint64_t(0xffffffff)) != st.gen;
  const int32_t s = fresh ? st.m : int32_t(uint32_t(e));
  st.slot[flat] = st.gen | uint32_t(s);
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
// The same as Bin with the point already in vectors: xyz1 = (x, y, z, 1), rgb0 = (r, g, b, 0),
// ijk1 = (i/dx, j/dy, k/dz, 1).
[[gnu::always_inline]] inline void BinVec(BinState& st, int32_t flat, __m128 xyz1, __m128 rgb0, __m128 ijk1) {
  const uint64_t e = st.slot[flat];
  const bool fresh = (e & ~uint64_t(0xffffffff)) != st.gen;
  const int32_t s = fresh ? st.m : int32_t(uint32_t(e));
  st.slot[flat] = st.gen | uint32_t(s);
  st.flat_out[s] = flat;
  st.m += fresh;
  // Sums accumulate in the output row itself (10 floats: x y z r | g b i j | k n), so that the
  // working set is the output plus the slot table.
  float* f = st.feat + size_t(s) * kVoxelFeatures;
  const __m128 keep = _mm_castsi128_ps(_mm_set1_epi32(fresh ? 0 : -1));
  // (x, y, z, r)
  const __m128 zzrr = _mm_shuffle_ps(xyz1, rgb0, _MM_SHUFFLE(0, 0, 2, 2));
  const __m128 xyzr = _mm_shuffle_ps(xyz1, zzrr, _MM_SHUFFLE(2, 0, 1, 0));
  _mm_storeu_ps(f, _mm_add_ps(_mm_and_ps(_mm_loadu_ps(f), keep), xyzr));
  // (g, b, i, j): the index lanes are replaced, not summed.
  const __m128 keep_gb = _mm_and_ps(keep, _mm_castsi128_ps(_mm_set_epi32(0, 0, -1, -1)));
  const __m128 gbij = _mm_shuffle_ps(rgb0, ijk1, _MM_SHUFFLE(1, 0, 2, 1));
  _mm_storeu_ps(f + 4, _mm_add_ps(_mm_and_ps(_mm_loadu_ps(f + 4), keep_gb), gbij));
  f[8] = _mm_cvtss_f32(_mm_shuffle_ps(ijk1, ijk1, _MM_SHUFFLE(2, 2, 2, 2)));
  f[9] = (fresh ? 0.f : f[9]) + 1.f;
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
  if (++generation_ == 0) {  // wrapped: entries from 2^32 calls ago would look current
    std::fill(slot_.begin(), slot_.end(), 0);
    generation_ = 1;
  }
  BinState st{slot_.data(), out->flat_index.data(), out->features.data(), uint64_t(generation_) << 32, 0};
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
    const __m128 vf = _mm_set_ps(0.f, fz, fy, fx);  // lane 3: (0 * 0) | 1 = 1
    const __m128 xyz_mask = _mm_castsi128_ps(_mm_set_epi32(0, -1, -1, -1));
    const __m128 w_one = _mm_set_ps(1.f, 0.f, 0.f, 0.f);
    const int32_t sdx = dy * dz;
    for (; i < vec_end; ++i) {
      const __m128 p = _mm_loadu_ps(reinterpret_cast<const float*>(px + i * fs));
      // NaN fails every comparison, so it is rejected here too.
      const int in = _mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(p, vmin), _mm_cmple_ps(p, vmax)));
      if ((in & 7) != 7) continue;
      // min(., dims - 1) in float before truncating = clamping the truncated index (q >= 0 here).
      const __m128i q = _mm_cvttps_epi32(_mm_min_ps(_mm_mul_ps(_mm_sub_ps(p, vmin), vinv), vlast));
      const int32_t flat = _mm_cvtsi128_si32(q) * sdx + _mm_cvtsi128_si32(_mm_shuffle_epi32(q, 0x55)) * dz +
                           _mm_cvtsi128_si32(_mm_shuffle_epi32(q, 0xAA));
      const __m128 xyz1 = _mm_or_ps(_mm_and_ps(p, xyz_mask), w_one);
      const __m128 ijk1 = _mm_or_ps(_mm_mul_ps(_mm_cvtepi32_ps(q), vf), w_one);
      const __m128i c8 = _mm_cvtsi32_si128(int(pr[i * cs]) | int(pg[i * cs]) << 8 | int(pb[i * cs]) << 16);
      const __m128i zero = _mm_setzero_si128();
      const __m128 rgb0 = _mm_cvtepi32_ps(_mm_unpacklo_epi16(_mm_unpacklo_epi8(c8, zero), zero));
      BinVec(st, flat, xyz1, rgb0, ijk1);
      ++landed;
    }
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

  // Means, rgb to [-1, 1]; index features as stored; occupancy.
  constexpr float kRgb = 2.f / 255.f;
  float* feat = out->features.data();
  for (int32_t s = 0; s < m; ++s) {
    float* f = feat + size_t(s) * kVoxelFeatures;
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
