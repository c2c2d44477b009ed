#include "services/actor/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace behact::actor {
using demos::Episode;
using demos::Keyframe;
namespace {

struct Box {
  Eigen::Vector3d lo, hi;
  Eigen::Vector3d rgb;
};

bool RayBox(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Box& b, double* t_hit, int* axis) {
  double t0 = 0, t1 = std::numeric_limits<double>::infinity();
  int ax = -1;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12) {
      if (o[a] < b.lo[a] || o[a] > b.hi[a]) return false;
      continue;
    }
    double ta = (b.lo[a] - o[a]) / d[a], tb = (b.hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    if (ta > t0) t0 = ta, ax = a;
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  *t_hit = t0;
  *axis = ax;
  return true;
}

Eigen::Vector3d ColourOf(const std::string& behavior) {
  if (behavior.find("red") != std::string::npos) return {220, 40, 40};
  if (behavior.find("green") != std::string::npos) return {40, 200, 60};
  if (behavior.find("blue") != std::string::npos) return {40, 70, 220};
  if (behavior.find("yellow") != std::string::npos) return {230, 220, 40};
  return {200, 120, 200};
}

}  // namespace

Observation RenderSyntheticScene(const CellConfig& cell, const SyntheticOptions& opt, uint64_t scene_seed,
                                 std::vector<Eigen::Vector3d>* box_tops) {
  std::mt19937_64 rng(scene_seed);
  std::uniform_real_distribution<double> ux(-0.22, 0.22), uy(-0.66, -0.36), uh(0.04, 0.10), us(0.05, 0.08);
  std::vector<Box> boxes;
  box_tops->clear();
  for (const std::string& b : opt.behaviors) {
    Box box;
    for (int tries = 0; tries < 100; ++tries) {
      const double cx = ux(rng), cy = uy(rng), half = 0.5 * us(rng), h = uh(rng);
      box.lo = {cx - half, cy - half, std::isnan(opt.floor_height_m) ? cell.table_height_m : opt.floor_height_m};
      box.hi = {cx + half, cy + half, box.lo.z() + h};
      bool overlap = false;
      for (const Box& o : boxes) {
        if (box.lo.x() < o.hi.x() + 0.03 && box.hi.x() > o.lo.x() - 0.03 && box.lo.y() < o.hi.y() + 0.03 &&
            box.hi.y() > o.lo.y() - 0.03) {
          overlap = true;
        }
      }
      if (!overlap) break;
    }
    box.rgb = ColourOf(b);
    boxes.push_back(box);
    box_tops->push_back({0.5 * (box.lo.x() + box.hi.x()), 0.5 * (box.lo.y() + box.hi.y()), box.hi.z()});
  }
  const CameraConfig& cam = cell.cameras.at(0);
  RgbdFrame f;
  f.camera_name = cam.name;
  f.intrinsics = cam.intrinsics;
  if (opt.width > 0 && opt.height > 0) {
    const double s = double(opt.height) / cam.intrinsics.height;
    f.intrinsics.width = opt.width;
    f.intrinsics.height = opt.height;
    f.intrinsics.fx = cam.intrinsics.fx * s;
    f.intrinsics.fy = cam.intrinsics.fy * s;
    f.intrinsics.cx = 0.5 * opt.width - 0.5;
    f.intrinsics.cy = 0.5 * opt.height - 0.5;
  }
  f.T_base_camera = cam.T_base_camera;
  const int w = f.intrinsics.width, h = f.intrinsics.height;
  f.rgb.assign(size_t(w) * h * 3, 0);
  f.depth_m.assign(size_t(w) * h, 0.f);
  const Eigen::Matrix3d R = f.T_base_camera.linear();
  const Eigen::Vector3d o = f.T_base_camera.translation();
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3d dc((u - f.intrinsics.cx) / f.intrinsics.fx, (v - f.intrinsics.cy) / f.intrinsics.fy, 1.0);
      const Eigen::Vector3d d = R * dc;  // t along d is the depth along the optical axis
      double best = std::numeric_limits<double>::infinity();
      Eigen::Vector3d colour(0, 0, 0);
      for (const Box& b : boxes) {
        double t;
        int axis;
        if (RayBox(o, d, b, &t, &axis) && t < best) {
          best = t;
          colour = b.rgb * (axis == 2 ? 1.0 : 0.75);
        }
      }
      if (d.z() < -1e-9) {
        const double floor_z = std::isnan(opt.floor_height_m) ? cell.table_height_m : opt.floor_height_m;
        const double t = (floor_z - o.z()) / d.z();
        const Eigen::Vector3d p = o + t * d;
        if (t < best && std::abs(p.x()) < 0.6 && p.y() > -1.0 && p.y() < 0.1) {
          best = t;
          const bool checker = (int(std::floor(p.x() / 0.05)) + int(std::floor(p.y() / 0.05))) & 1;
          colour = checker ? Eigen::Vector3d(150, 140, 120) : Eigen::Vector3d(170, 160, 140);
        }
      }
      if (std::isfinite(best) && best < cam.max_range_m) {
        const size_t p = size_t(v) * w + u;
        f.depth_m[p] = float(best);
        for (int c = 0; c < 3; ++c) f.rgb[3 * p + c] = uint8_t(std::clamp(colour[c], 0.0, 255.0));
      }
    }
  Observation obs;
  obs.frames.push_back(std::move(f));
  // The arm parked at one fixed configuration (elbow up, tool down; it is not drawn), for
  // presets that read the tool pose from the joint positions.
  obs.joint_positions_rad = {0.0, -1.9, 1.9, -1.57, -1.57, 0.0};
  return obs;
}

Status WriteSyntheticDataset(const std::string& dir, const CellConfig& cell, const SyntheticOptions& opt) {
  if (cell.cameras.empty()) return InvalidArgumentError("the cell has no camera");
  const VoxelGrid grid = cell.grid();
  const RotationBinner binner = cell.rotation_binner();
  std::vector<std::string> names;
  for (int e = 0; e < opt.episodes; ++e) {
    Episode ep;
    ep.source = "synthetic";
    char name[16];
    std::snprintf(name, sizeof(name), "ep%03d", e);
    ep.name = name;
    ep.variation = "synthetic";
    ep.task_family = "Synthetic";
    ep.command = "touch the boxes";
    ep.seed = int64_t(opt.seed * 1000 + e);
    std::vector<Eigen::Vector3d> tops;
    const Observation obs = RenderSyntheticScene(cell, opt, opt.seed * 7919 + e, &tops);
    for (size_t b = 0; b < opt.behaviors.size(); ++b) {
      Keyframe k;
      k.index = int(b);
      k.behavior = opt.behaviors[b];
      k.observation = obs;
      k.observation.suction_on = false;
      k.target.T_base_tool = Eigen::Isometry3d::Identity();
      k.target.T_base_tool.translation() = tops[b];
      // Tool z axis (out of the cup) pointing down onto the box.
      k.target.T_base_tool.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
      k.target.suction_on = true;
      k.action.suction_on = true;
      auto idx = grid.PointToIndex(tops[b]);
      if (idx.ok()) k.action.voxel = *idx;
      auto bins = binner.QuaternionToBins(Eigen::Quaterniond(k.target.T_base_tool.linear()));
      if (bins.ok()) k.action.rotation_bins = *bins;
      ep.keyframes.push_back(std::move(k));
    }
    BEHACT_RETURN_IF_ERROR(demos::WriteEpisode(dir, ep));
    names.push_back(ep.name);
  }
  return demos::WriteIndex(dir, names);
}

}  // namespace behact::actor
