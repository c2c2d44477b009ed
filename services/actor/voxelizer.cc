#include "services/actor/voxelizer.h"

#include <cmath>
#include <cstring>
#include <string>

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
  index_features_.resize(size_t(n) * 3);
  slot_.assign(size_t(n), 0);
  occupied_.assign(size_t(n + 63) / 64, 0);
  const Eigen::Vector3i d = grid_.dims();
  size_t o = 0;
  for (int i = 0; i < d.x(); ++i)
    for (int j = 0; j < d.y(); ++j)
      for (int k = 0; k < d.z(); ++k) {
        index_features_[o++] = float(i) / d.x();
        index_features_[o++] = float(j) / d.y();
        index_features_[o++] = float(k) / d.z();
      }
}

size_t Voxelizer::Voxelize(const PointView& pts, SparseVoxels* out) {
  const Eigen::Vector3i d = grid_.dims();
  const Eigen::Vector3d mn = grid_.bounds().min_m, mx = grid_.bounds().max_m;
  const float min0 = float(mn.x()), min1 = float(mn.y()), min2 = float(mn.z());
  const float max0 = float(mx.x()), max1 = float(mx.y()), max2 = float(mx.z());
  const float inv0 = float(d.x() / (mx.x() - mn.x())), inv1 = float(d.y() / (mx.y() - mn.y())),
              inv2 = float(d.z() / (mx.z() - mn.z()));
  const int dx = d.x(), dy = d.y(), dz = d.z();
  const bool soa = pts.stride_bytes == 0;
  const size_t fs = soa ? 12 : pts.stride_bytes, cs = soa ? 3 : pts.stride_bytes;
  // Grow-only scratch: no allocation and no clearing once warmed up.
  if (out->flat_index.size() < pts.count) out->flat_index.resize(pts.count);
  if (out->features.size() < pts.count * kVoxelFeatures) out->features.resize(pts.count * kVoxelFeatures);
  float* feat = out->features.data();
  const float fx = 1.f / float(dx), fy = 1.f / float(dy), fz = 1.f / float(dz);
  int32_t* flat_out = out->flat_index.data();
  int32_t* slot = slot_.data();
  uint64_t* occ = occupied_.data();
  const char* px = reinterpret_cast<const char*>(pts.x);
  const char* py = reinterpret_cast<const char*>(pts.y);
  const char* pz = reinterpret_cast<const char*>(pts.z);
  int32_t m = 0;
  size_t landed = 0;
  for (size_t i = 0; i < pts.count; ++i) {
    const float x = *reinterpret_cast<const float*>(px + i * fs);
    const float y = *reinterpret_cast<const float*>(py + i * fs);
    const float z = *reinterpret_cast<const float*>(pz + i * fs);
    // NaN fails every comparison, so it is rejected here too.
    if (!(x >= min0 && x <= max0 && y >= min1 && y <= max1 && z >= min2 && z <= max2)) continue;
    int ix = int((x - min0) * inv0), iy = int((y - min1) * inv1), iz = int((z - min2) * inv2);
    ix = ix >= dx ? dx - 1 : ix;
    iy = iy >= dy ? dy - 1 : iy;
    iz = iz >= dz ? dz - 1 : iz;
    const int32_t flat = (ix * dy + iy) * dz + iz;
    const float r = pts.r[i * cs], g = pts.g[i * cs], b = pts.b[i * cs];
    uint64_t& word = occ[flat >> 6];
    const uint64_t bit = uint64_t(1) << (flat & 63);
    if (!(word & bit)) {
      word |= bit;
      const int32_t s = m++;
      slot[flat] = s;
      flat_out[s] = flat;
      // Sums accumulate in the output row itself (f[9] counts points until the final pass); the
      // index features are written now, while ix/iy/iz are at hand.
      float* f = feat + size_t(s) * kVoxelFeatures;
      f[0] = x, f[1] = y, f[2] = z, f[3] = r, f[4] = g, f[5] = b;
      f[6] = float(ix) * fx, f[7] = float(iy) * fy, f[8] = float(iz) * fz, f[9] = 1.f;
    } else {
      float* f = feat + size_t(slot[flat]) * kVoxelFeatures;
      f[0] += x, f[1] += y, f[2] += z, f[3] += r, f[4] += g, f[5] += b, f[9] += 1.f;
    }
    ++landed;
  }
  out->count = size_t(m);
  constexpr float kRgb = 2.f / 255.f;
  for (int32_t s = 0; s < m; ++s) {
    const int32_t flat = flat_out[s];
    occ[flat >> 6] &= ~(uint64_t(1) << (flat & 63));
    float* f = feat + size_t(s) * kVoxelFeatures;
    const float inv = 1.f / f[9];
    f[0] *= inv, f[1] *= inv, f[2] *= inv;
    f[3] = f[3] * inv * kRgb - 1.f, f[4] = f[4] * inv * kRgb - 1.f, f[5] = f[5] * inv * kRgb - 1.f;
    f[9] = 1.f;
  }
  return landed;
}

void Voxelizer::ToDense(const SparseVoxels& sparse, float* dense) const {
  const size_t n = size_t(grid_.num_voxels());
  std::memset(dense, 0, n * kVoxelFeatures * sizeof(float));
  const float* idx = index_features_.data();
  for (size_t v = 0; v < n; ++v) {
    float* f = dense + v * kVoxelFeatures;
    f[6] = idx[3 * v], f[7] = idx[3 * v + 1], f[8] = idx[3 * v + 2];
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
