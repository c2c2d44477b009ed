#include "sim/world.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace behact::sim {
namespace {

constexpr int kCircleSides = 24;

// Convex polygon of a footprint (circles approximated by an inscribed 24-gon), CCW.
int Vertices(const Footprint& f, std::array<Eigen::Vector2d, kCircleSides>* v) {
  if (f.circle) {
    for (int i = 0; i < kCircleSides; ++i) {
      const double a = 2.0 * M_PI * i / kCircleSides;
      (*v)[i] = f.center + f.radius * Eigen::Vector2d(std::cos(a), std::sin(a));
    }
    return kCircleSides;
  }
  const Eigen::Rotation2Dd R(f.yaw);
  const Eigen::Vector2d c[4] = {
      {f.half.x(), f.half.y()}, {-f.half.x(), f.half.y()}, {-f.half.x(), -f.half.y()}, {f.half.x(), -f.half.y()}};
  for (int i = 0; i < 4; ++i) (*v)[i] = f.center + R * c[i];
  return 4;
}

// Minimum overlap over the separating axes of both polygons; returns false when apart.
bool Sat(const Footprint& a, const Footprint& b, Eigen::Vector2d* mtv) {
  std::array<Eigen::Vector2d, kCircleSides> va, vb;
  const int na = Vertices(a, &va), nb = Vertices(b, &vb);
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector2d best_axis = Eigen::Vector2d::UnitX();
  auto test = [&](const std::array<Eigen::Vector2d, kCircleSides>& v, int n) {
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d e = v[(i + 1) % n] - v[i];
      Eigen::Vector2d axis(e.y(), -e.x());
      const double len = axis.norm();
      if (len < 1e-12) continue;
      axis /= len;
      double amin = 1e9, amax = -1e9, bmin = 1e9, bmax = -1e9;
      for (int k = 0; k < na; ++k) {
        const double p = axis.dot(va[k]);
        amin = std::min(amin, p);
        amax = std::max(amax, p);
      }
      for (int k = 0; k < nb; ++k) {
        const double p = axis.dot(vb[k]);
        bmin = std::min(bmin, p);
        bmax = std::max(bmax, p);
      }
      const double overlap = std::min(amax, bmax) - std::max(amin, bmin);
      if (overlap <= 1e-9) return false;
      if (overlap < best) {
        best = overlap;
        best_axis = axis;
      }
    }
    return true;
  };
  if (!test(va, na) || !test(vb, nb)) return false;
  if (mtv) {
    if ((b.center - a.center).dot(best_axis) < 0) best_axis = -best_axis;
    *mtv = best * best_axis;
  }
  return true;
}

Eigen::Vector2d ToLocal(const Footprint& rect, const Eigen::Vector2d& p) {
  return Eigen::Rotation2Dd(-rect.yaw) * (p - rect.center);
}

bool ToolPointsDown(const Eigen::Isometry3d& T) { return T.linear().col(2).z() < -0.9; }

}  // namespace

double WrapPi(double a) {
  a = std::fmod(a + M_PI, 2.0 * M_PI);
  if (a <= 0) a += 2.0 * M_PI;
  return a - M_PI;
}

double YawOf(const Eigen::Matrix3d& R) { return std::atan2(R(1, 0), R(0, 0)); }

Eigen::Isometry3d UprightPose(const Eigen::Vector3d& p, double yaw_rad) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = p;
  return T;
}

double SceneObject::yaw_rad() const { return YawOf(T_world_object.linear()); }

double SceneObject::bounding_radius_m() const {
  return is_round() ? half_extents_m.x() : half_extents_m.head<2>().norm();
}

Footprint FootprintOf(const SceneObject& o) {
  Footprint f;
  f.center = o.T_world_object.translation().head<2>();
  if (o.is_round()) {
    f.circle = true;
    f.radius = o.half_extents_m.x();
  } else {
    f.circle = false;
    f.half = o.half_extents_m.head<2>();
    f.yaw = o.yaw_rad();
  }
  return f;
}

Footprint Inset(const Footprint& f, double margin_m) {
  Footprint g = f;
  if (g.circle) {
    g.radius = std::max(0.0, g.radius - margin_m);
  } else {
    g.half = (g.half.array() - margin_m).max(0.0);
  }
  return g;
}

bool Overlaps(const Footprint& a, const Footprint& b) {
  if (a.circle && b.circle) return (a.center - b.center).norm() < a.radius + b.radius;
  return Sat(a, b, nullptr);
}

bool Contains(const Footprint& outer, const Footprint& inner) {
  if (inner.circle) {
    if (outer.circle) return (inner.center - outer.center).norm() + inner.radius <= outer.radius + 1e-9;
    const Eigen::Vector2d l = ToLocal(outer, inner.center);
    return std::abs(l.x()) + inner.radius <= outer.half.x() + 1e-9 &&
           std::abs(l.y()) + inner.radius <= outer.half.y() + 1e-9;
  }
  std::array<Eigen::Vector2d, kCircleSides> v;
  const int n = Vertices(inner, &v);
  for (int i = 0; i < n; ++i) {
    if (!ContainsPoint(Inset(outer, -1e-9), v[i])) return false;
  }
  return true;
}

bool ContainsPoint(const Footprint& f, const Eigen::Vector2d& p) {
  if (f.circle) return (p - f.center).norm() <= f.radius;
  const Eigen::Vector2d l = ToLocal(f, p);
  return std::abs(l.x()) <= f.half.x() && std::abs(l.y()) <= f.half.y();
}

Eigen::Vector2d SeparationOf(const Footprint& a, const Footprint& b) {
  if (a.circle && b.circle) {
    Eigen::Vector2d d = b.center - a.center;
    const double dist = d.norm();
    const double pen = a.radius + b.radius - dist;
    if (pen <= 0) return Eigen::Vector2d::Zero();
    if (dist < 1e-9) d = Eigen::Vector2d::UnitX();
    return pen * d.normalized();
  }
  Eigen::Vector2d mtv = Eigen::Vector2d::Zero();
  if (!Sat(a, b, &mtv)) return Eigen::Vector2d::Zero();
  return mtv;
}

World::World(std::vector<SceneObject> objects, WorldRules rules) : objects_(std::move(objects)), rules_(rules) {
  for (auto& o : objects_) {
    o.initial_yaw_rad = o.yaw_rad();
    o.initial_position_m = o.T_world_object.translation();
    o.held = false;
    o.twist_rad = 0.0;
  }
}

int World::Find(const std::string& name) const {
  for (size_t i = 0; i < objects_.size(); ++i) {
    if (objects_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

const SceneObject* World::Get(const std::string& name) const {
  const int i = Find(name);
  return i < 0 ? nullptr : &objects_[i];
}

double World::SupportHeight(int self, const Footprint& f) const {
  double z = 0.0;  // the table top
  const SceneObject* me = self >= 0 ? &objects_[self] : nullptr;
  const bool dome = me && me->shape == ShapeType::kBowl && me->inverted;
  for (size_t j = 0; j < objects_.size(); ++j) {
    if (static_cast<int>(j) == self || static_cast<int>(j) == held_) continue;
    const SceneObject& o = objects_[j];
    const Footprint fo = FootprintOf(o);
    if (o.is_container()) {
      if (Contains(Inset(fo, o.wall_m), f)) {
        z = std::max(z, o.bottom_z() + o.wall_m);
      } else if (Overlaps(fo, f)) {
        z = std::max(z, o.top_z());
      }
      continue;
    }
    if (!Overlaps(fo, f)) continue;
    if (dome && Contains(Inset(f, me->wall_m), fo)) {
      // Inside the dome's cavity: it only holds the dome up when taller than the cavity.
      z = std::max(z, o.top_z() - (2.0 * me->half_extents_m.z() - me->wall_m));
    } else {
      z = std::max(z, o.top_z());
    }
  }
  return z;
}

void World::Settle(int i) {
  SceneObject& o = objects_[i];
  const double yaw = o.yaw_rad();
  Eigen::Vector3d p = o.T_world_object.translation();
  o.T_world_object = UprightPose(p, yaw);
  p.z() = SupportHeight(i, FootprintOf(o)) + o.half_extents_m.z();
  o.T_world_object = UprightPose(p, yaw);
}

int World::ObjectUnderCup(const Eigen::Isometry3d& T) const {
  if (!ToolPointsDown(T)) return -1;
  const Eigen::Vector3d tip = T.translation();
  int best = -1;
  double best_top = -1e9;
  for (size_t i = 0; i < objects_.size(); ++i) {
    const SceneObject& o = objects_[i];
    if (!o.graspable || static_cast<int>(i) == held_) continue;
    if (!ContainsPoint(Inset(FootprintOf(o), rules_.attach_edge_margin_m), tip.head<2>())) continue;
    const double top = o.top_z();
    if (tip.z() > top + rules_.attach_above_m || tip.z() < top - rules_.attach_below_m) continue;
    if (top > best_top) {
      best_top = top;
      best = static_cast<int>(i);
    }
  }
  return best;
}

void World::TryAttach(const Eigen::Isometry3d& T) {
  const int i = ObjectUnderCup(T);
  if (i < 0) return;
  held_ = i;
  objects_[i].held = true;
  T_tool_held_ = T.inverse() * objects_[i].T_world_object;
}

void World::SetSuction(bool on, const Eigen::Isometry3d& T) {
  suction_on_ = on;
  if (on) {
    if (held_ < 0) TryAttach(T);
    return;
  }
  if (held_ >= 0) {
    const int i = held_;
    objects_[i].held = false;
    held_ = -1;
    Settle(i);
  }
}

void World::Push(const Eigen::Isometry3d& T) {
  struct Pusher {
    Footprint f;
    double bottom, top;
    double hollow_wall;  // > 0 for an inverted bowl: objects fully inside pass
  };
  Pusher pushers[2];
  int n = 0;
  if (ToolPointsDown(T)) {
    Footprint cup;
    cup.circle = true;
    cup.center = T.translation().head<2>();
    cup.radius = rules_.cup_radius_m;
    pushers[n++] = {cup, T.translation().z(), T.translation().z() + rules_.tool_length_m, 0.0};
  }
  if (held_ >= 0) {
    const SceneObject& h = objects_[held_];
    pushers[n++] = {FootprintOf(h), h.bottom_z(), h.top_z(),
                    h.shape == ShapeType::kBowl && h.inverted ? h.wall_m : 0.0};
  }
  for (int p = 0; p < n; ++p) {
    for (size_t j = 0; j < objects_.size(); ++j) {
      SceneObject& o = objects_[j];
      if (!o.pushable || static_cast<int>(j) == held_) continue;
      if (pushers[p].bottom >= o.top_z() - rules_.push_min_depth_m) continue;
      if (pushers[p].top <= o.bottom_z() + 0.001) continue;
      const Footprint fo = FootprintOf(o);
      if (pushers[p].hollow_wall > 0 && Contains(Inset(pushers[p].f, pushers[p].hollow_wall), fo)) continue;
      const Eigen::Vector2d sep = SeparationOf(pushers[p].f, fo);
      if (sep.squaredNorm() == 0.0) continue;
      o.T_world_object.translation().head<2>() += sep;
      Settle(static_cast<int>(j));
    }
  }
}

void World::Update(const Eigen::Isometry3d& T) {
  if (held_ >= 0) {
    objects_[held_].T_world_object = T * T_tool_held_;
  } else if (suction_on_) {
    TryAttach(T);
  }
  Push(T);
  const Eigen::Vector3d tip = T.translation();
  const bool down = ToolPointsDown(T);
  for (auto& o : objects_) {
    if (o.name != "button" || !down) continue;
    if ((tip.head<2>() - o.T_world_object.translation().head<2>()).norm() <= o.radius_m() &&
        tip.z() <= o.top_z() - rules_.press_depth_m) {
      button_pressed_ = true;
    }
  }
  const double yaw = YawOf(T.linear());
  if (down && held_ < 0 && last_tool_yaw_) {
    const double dyaw = WrapPi(yaw - *last_tool_yaw_);
    if (dyaw != 0.0) {
      for (auto& o : objects_) {
        if (!ContainsPoint(FootprintOf(o), tip.head<2>())) continue;
        if (tip.z() < o.top_z() - rules_.attach_below_m || tip.z() > o.top_z() + rules_.twist_window_m) continue;
        o.twist_rad += dyaw;
      }
    }
  }
  last_tool_yaw_ = yaw;
}

}  // namespace behact::sim
