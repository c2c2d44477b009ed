#include "sim/renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace behact::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct Prepared {
  const Primitive* p;
  Eigen::Matrix3d R_inv;
  Eigen::Vector3d t_inv;
  Eigen::Vector3d center;
  double radius;
};

// Nearest hit t > 0 of the local ray o + t d with the primitive, and its local normal.
double Hit(const Primitive& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d, Eigen::Vector3d* n) {
  double best = kInf;
  if (p.kind == Primitive::Kind::kBox) {
    double t0 = -kInf, t1 = kInf;
    int axis = -1;
    double sign = 1;
    for (int i = 0; i < 3; ++i) {
      const double h = p.size[i];
      if (std::abs(d[i]) < 1e-12) {
        if (o[i] < -h || o[i] > h) return kInf;
        continue;
      }
      double a = (-h - o[i]) / d[i], b = (h - o[i]) / d[i];
      double s = -1;
      if (a > b) {
        std::swap(a, b);
        s = 1;
      }
      if (a > t0) {
        t0 = a;
        axis = i;
        sign = s;
      }
      t1 = std::min(t1, b);
      if (t0 > t1) return kInf;
    }
    if (t0 <= 1e-9 || axis < 0) return kInf;
    *n = Eigen::Vector3d::Zero();
    (*n)[axis] = sign;
    return t0;
  }
  const double r = p.size.x(), h = p.size.z();
  const double r_in = p.kind == Primitive::Kind::kTube ? p.size.y() : 0.0;
  const double a = d.x() * d.x() + d.y() * d.y();
  auto consider = [&](double t, const Eigen::Vector3d& normal) {
    if (t > 1e-9 && t < best) {
      best = t;
      *n = normal;
    }
  };
  auto side = [&](double radius, bool inner) {
    if (a < 1e-14) return;
    const double b = 2 * (o.x() * d.x() + o.y() * d.y());
    const double c = o.x() * o.x() + o.y() * o.y() - radius * radius;
    const double disc = b * b - 4 * a * c;
    if (disc < 0) return;
    const double sq = std::sqrt(disc);
    const double t = inner ? (-b + sq) / (2 * a) : (-b - sq) / (2 * a);
    const double z = o.z() + t * d.z();
    if (z < -h || z > h) return;
    const Eigen::Vector3d q = o + t * d;
    const Eigen::Vector3d normal = Eigen::Vector3d(q.x(), q.y(), 0).normalized();
    consider(t, inner ? -normal : normal);
  };
  side(r, false);
  if (r_in > 0) side(r_in, true);
  if (std::abs(d.z()) > 1e-12) {
    for (double zc : {-h, h}) {
      const double t = (zc - o.z()) / d.z();
      const Eigen::Vector3d q = o + t * d;
      const double rr = q.x() * q.x() + q.y() * q.y();
      if (rr <= r * r && rr >= r_in * r_in) consider(t, Eigen::Vector3d(0, 0, zc > 0 ? 1 : -1));
    }
  }
  return best;
}

Primitive Box(const Eigen::Isometry3d& T, const Eigen::Vector3d& half, const Eigen::Vector3f& c) {
  return {Primitive::Kind::kBox, T, half, c};
}
Primitive Cyl(const Eigen::Isometry3d& T, double r, double half_h, const Eigen::Vector3f& c) {
  return {Primitive::Kind::kCylinder, T, Eigen::Vector3d(r, r, half_h), c};
}

Eigen::Isometry3d Offset(const Eigen::Isometry3d& T, const Eigen::Vector3d& local) {
  Eigen::Isometry3d out = T;
  out.translation() = T * local;
  return out;
}

}  // namespace

std::vector<Primitive> ScenePrimitives(const World& world, const ArmModel* model,
                                       const std::vector<Eigen::Isometry3d>& link_poses) {
  std::vector<Primitive> out;
  out.push_back(Box(UprightPose(Eigen::Vector3d(0, -0.45, -0.01), 0.0), Eigen::Vector3d(0.9, 0.75, 0.01),
                    Eigen::Vector3f(0.42f, 0.36f, 0.3f)));
  for (const auto& o : world.objects()) {
    const Eigen::Isometry3d& T = o.T_world_object;
    const Eigen::Vector3d h = o.half_extents_m;
    const double w = o.wall_m;
    switch (o.shape) {
      case ShapeType::kBox:
        out.push_back(Box(T, h, o.color));
        break;
      case ShapeType::kCylinder:
        out.push_back(Cyl(T, h.x(), h.z(), o.color));
        break;
      case ShapeType::kOpenBox: {
        out.push_back(Box(Offset(T, {0, 0, -h.z() + w / 2}), {h.x(), h.y(), w / 2}, o.color));
        out.push_back(Box(Offset(T, {h.x() - w / 2, 0, 0}), {w / 2, h.y(), h.z()}, o.color));
        out.push_back(Box(Offset(T, {-h.x() + w / 2, 0, 0}), {w / 2, h.y(), h.z()}, o.color));
        out.push_back(Box(Offset(T, {0, h.y() - w / 2, 0}), {h.x(), w / 2, h.z()}, o.color));
        out.push_back(Box(Offset(T, {0, -h.y() + w / 2, 0}), {h.x(), w / 2, h.z()}, o.color));
        break;
      }
      case ShapeType::kBowl: {
        out.push_back({Primitive::Kind::kTube, T, Eigen::Vector3d(h.x(), h.x() - w, h.z()), o.color});
        const double zc = o.inverted ? h.z() - w / 2 : -h.z() + w / 2;
        out.push_back(Cyl(Offset(T, {0, 0, zc}), h.x() - w * 0.5, w / 2, o.color * 0.85f));
        break;
      }
    }
  }
  if (model) {
    const Eigen::Vector3f arm(0.55f, 0.6f, 0.7f);
    for (size_t i = 0; i < model->links().size() && i < link_poses.size(); ++i) {
      for (const auto& s : model->links()[i].collision) {
        const Eigen::Isometry3d Ts = link_poses[i] * s.T_link_shape;
        if (s.type == CollisionShape::Type::kCylinder) {
          out.push_back(Cyl(Ts, s.size_m.x(), s.size_m.y() / 2, arm));
        } else if (s.type == CollisionShape::Type::kBox) {
          out.push_back(Box(Ts, s.size_m / 2, arm));
        } else {
          out.push_back(Cyl(Ts, s.size_m.x(), s.size_m.x(), arm));
        }
      }
    }
  }
  return out;
}

void Renderer::Render(const std::vector<Primitive>& prims, uint64_t noise_seed, RgbdFrame* frame) const {
  const CameraIntrinsics& K = camera_.intrinsics;
  frame->camera_name = camera_.name;
  frame->intrinsics = K;
  frame->T_base_camera = camera_.T_base_camera;
  frame->rgb.assign(static_cast<size_t>(K.width) * K.height * 3, 0);
  frame->depth_m.assign(static_cast<size_t>(K.width) * K.height, 0.0f);

  std::vector<Prepared> prepared;
  prepared.reserve(prims.size());
  for (const auto& p : prims) {
    Prepared q;
    q.p = &p;
    q.R_inv = p.T_world_shape.linear().transpose();
    q.t_inv = -(q.R_inv * p.T_world_shape.translation());
    q.center = p.T_world_shape.translation();
    q.radius = p.kind == Primitive::Kind::kBox ? p.size.norm() : std::hypot(p.size.x(), p.size.z());
    prepared.push_back(q);
  }
  const Eigen::Matrix3d R = camera_.T_base_camera.linear();
  const Eigen::Vector3d eye = camera_.T_base_camera.translation();
  const Eigen::Vector3d light = Eigen::Vector3d(0.3, -0.5, 1.0).normalized();
  std::mt19937_64 rng(noise_seed);
  std::normal_distribution<double> noise(0.0, std::max(camera_.depth_noise_std_m, 1e-12));
  const bool noisy = camera_.depth_noise_std_m > 0;
  // Rays are cast through pixel centres; `d` has unit optical-axis component, so t is the depth.
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      const Eigen::Vector3d d_cam((u + 0.5 - K.cx) / K.fx, (v + 0.5 - K.cy) / K.fy, 1.0);
      const Eigen::Vector3d d = R * d_cam;
      const double dd = d.squaredNorm();
      double best = kInf;
      Eigen::Vector3d best_n = Eigen::Vector3d::UnitZ();
      const Prepared* hit = nullptr;
      for (const auto& q : prepared) {
        // Bounding-sphere rejection.
        const Eigen::Vector3d oc = q.center - eye;
        const double tc = oc.dot(d) / dd;
        if ((oc - tc * d).squaredNorm() > q.radius * q.radius) continue;
        if (tc + q.radius / std::sqrt(dd) < 0) continue;
        Eigen::Vector3d n;
        const double t = Hit(*q.p, q.R_inv * eye + q.t_inv, q.R_inv * d, &n);
        if (t < best) {
          best = t;
          best_n = q.p->T_world_shape.linear() * n;
          hit = &q;
        }
      }
      const size_t i = static_cast<size_t>(v) * K.width + u;
      if (!hit || best > camera_.max_range_m) continue;
      if (best_n.dot(d) > 0) best_n = -best_n;
      const float shade = static_cast<float>(0.35 + 0.65 * std::max(0.0, best_n.dot(light)));
      for (int c = 0; c < 3; ++c) {
        frame->rgb[i * 3 + c] = static_cast<uint8_t>(std::clamp(hit->p->color[c] * shade * 255.0f, 0.0f, 255.0f));
      }
      double depth = best;
      if (noisy) depth = std::max(0.0, depth + noise(rng));
      frame->depth_m[i] = static_cast<float>(depth);
    }
  }
}

}  // namespace behact::sim
