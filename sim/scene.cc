#include "sim/scene.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace behact::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr double kClearance = 0.03;

SceneObject Solid(const std::string& name, ShapeType shape, Eigen::Vector3d half, Eigen::Vector3f color) {
  SceneObject o;
  o.name = name;
  o.shape = shape;
  o.half_extents_m = half;
  o.color = color;
  o.T_world_object = UprightPose(Eigen::Vector3d(0, 0, half.z()), 0.0);
  return o;
}

// Uniform doubles from a 64-bit engine, identical on every standard library.
class Rng {
 public:
  explicit Rng(uint64_t seed) : e_(seed * 0x9E3779B97F4A7C15ull + 0x5eed) {}
  double Uniform(double lo, double hi) { return lo + (hi - lo) * ((e_() >> 11) * 0x1.0p-53); }
  int Int(int lo, int hi) { return lo + static_cast<int>(e_() % static_cast<uint64_t>(hi - lo + 1)); }

 private:
  std::mt19937_64 e_;
};

struct Capsule {
  Eigen::Vector2d a, b;
  double radius;
};

double SegmentDistance(const Eigen::Vector2d& p, const Capsule& c) {
  const Eigen::Vector2d ab = c.b - c.a;
  const double t = ab.squaredNorm() < 1e-12 ? 0.0 : std::clamp((p - c.a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (p - (c.a + t * ab)).norm();
}

class Layout {
 public:
  Layout(Rng* rng, const PlacementRegion& region) : rng_(rng), region_(region) {}

  bool Free(const SceneObject& o, const Eigen::Vector2d& c, const std::vector<int>& ignore = {}) const {
    const double r = o.bounding_radius_m();
    if (c.x() - r < region_.x_min - 0.04 || c.x() + r > region_.x_max + 0.04) return false;
    if (c.y() - r < region_.y_min - 0.04 || c.y() + r > region_.y_max + 0.04) return false;
    for (size_t i = 0; i < placed_.size(); ++i) {
      if (std::find(ignore.begin(), ignore.end(), static_cast<int>(i)) != ignore.end()) continue;
      const SceneObject& p = placed_[i];
      if ((p.T_world_object.translation().head<2>() - c).norm() < p.bounding_radius_m() + r + kClearance) return false;
    }
    for (const auto& k : keepouts_) {
      if (SegmentDistance(c, k) < k.radius + r) return false;
    }
    return true;
  }

  /// Places `o` at a random free spot in [x_lo, x_hi] x [y_lo, y_hi]; false when none found.
  bool Place(SceneObject o, double x_lo, double x_hi, double y_lo, double y_hi, int attempts = 400) {
    for (int i = 0; i < attempts; ++i) {
      const Eigen::Vector2d c(rng_->Uniform(x_lo, x_hi), rng_->Uniform(y_lo, y_hi));
      const double yaw = o.name == "box" ? rng_->Int(-3, 3) * 5 * kDeg : rng_->Int(-9, 9) * 5 * kDeg;
      if (!Free(o, c)) continue;
      o.T_world_object = UprightPose(Eigen::Vector3d(c.x(), c.y(), o.half_extents_m.z()), yaw);
      placed_.push_back(std::move(o));
      return true;
    }
    return false;
  }
  bool PlaceAnywhere(SceneObject o) {
    return Place(std::move(o), region_.x_min, region_.x_max, region_.y_min, region_.y_max);
  }
  void AddKeepout(Eigen::Vector2d a, Eigen::Vector2d b, double radius) { keepouts_.push_back({a, b, radius}); }
  std::vector<SceneObject>& placed() { return placed_; }
  const SceneObject& back() const { return placed_.back(); }

 private:
  Rng* rng_;
  PlacementRegion region_;
  std::vector<SceneObject> placed_;
  std::vector<Capsule> keepouts_;
};

Eigen::Vector2d Xy(const SceneObject& o) { return o.T_world_object.translation().head<2>(); }

// The task objects of one variation; false when the random draws left no room.
bool PlaceTaskObjects(const TaskVariation& v, Rng* rng, const PlacementRegion& R, Layout* L, Status* error) {
  auto make = [&](const std::string& name) -> std::optional<SceneObject> {
    auto o = MakeObject(name);
    if (!o.ok()) {
      *error = InvalidArgumentError("variation " + v.id + ": " + o.status().message());
      return std::nullopt;
    }
    SceneObject obj = *o;
    if (obj.name == "bowl") {
      const bool container = v.family_key == "put_in" && v.args.size() > 1 && v.args[1] == "bowl";
      obj.inverted = !container;
      obj.graspable = obj.inverted;
      obj.pushable = false;
    }
    return obj;
  };
  const std::string& k = v.family_key;
  const auto& a = v.args;
  auto need = [&](size_t n) {
    if (a.size() < n) *error = InvalidArgumentError("variation " + v.id + ": expected " + std::to_string(n) + " names");
    return a.size() >= n;
  };
  if (k == "move" || k == "push") {
    if (!need(2)) return false;
    auto o = make(a[0]);
    if (!o) return false;
    const Eigen::Vector2d dir = DirectionOf(a[1]);
    if (!L->Place(*o, -0.07, 0.07, -0.62, -0.42)) return false;
    const Eigen::Vector2d c = Xy(L->back());
    if (k == "move") {
      L->AddKeepout(c, c + 0.16 * dir, 0.07);
    } else {
      L->AddKeepout(c - 0.08 * dir, c + 0.14 * dir, 0.07);
      L->AddKeepout(c, c + Eigen::Vector2d(0, 0.08), 0.05);
    }
    return true;
  }
  if (k == "uncover") {
    if (!need(2)) return false;
    auto bowl = make("bowl");
    auto x = make(a[1]);
    if (!bowl || !x) return false;
    if (!L->Place(*bowl, -0.2, 0.2, -0.64, -0.50)) return false;
    const SceneObject& b = L->back();
    SceneObject inner = *x;
    const Eigen::Vector2d c = Xy(b) + Eigen::Vector2d(rng->Uniform(-0.01, 0.01), rng->Uniform(-0.01, 0.01));
    inner.T_world_object =
        UprightPose(Eigen::Vector3d(c.x(), c.y(), inner.half_extents_m.z()), rng->Int(-9, 9) * 5 * kDeg);
    L->AddKeepout(Xy(b), Xy(b) + Eigen::Vector2d(0, 0.16), 0.09);
    L->placed().push_back(inner);
    return true;
  }
  if (k == "hit" || k == "bring") {
    const std::string first = k == "hit" ? "tool" : (need(2) ? a[0] : "");
    const std::string target = k == "hit" ? (need(1) ? a[0] : "") : (a.size() > 1 ? a[1] : "");
    if (first.empty() || target.empty()) return false;
    auto t = make(target);
    auto f = make(first);
    if (!t || !f) return false;
    if (!L->PlaceAnywhere(*t)) return false;
    const Eigen::Vector2d ct = Xy(L->back());
    const double gap = k == "hit" ? 0.13 : 0.20;
    for (int i = 0; i < 300; ++i) {
      const double ang = rng->Uniform(-M_PI, M_PI);
      const double d = rng->Uniform(gap, gap + 0.1) + f->bounding_radius_m();
      const Eigen::Vector2d c = ct + d * Eigen::Vector2d(std::cos(ang), std::sin(ang));
      if (c.x() < R.x_min || c.x() > R.x_max || c.y() < R.y_min || c.y() > R.y_max) continue;
      if (!L->Place(*f, c.x(), c.x(), c.y(), c.y(), 1)) continue;
      L->AddKeepout(c, ct, 0.10);
      return true;
    }
    return false;
  }
  std::vector<std::string> names;
  if (k == "cover") {
    names = {need(1) ? a[0] : "", "bowl"};
  } else if (k == "close") {
    names = {need(1) ? a[0] : "", "cover"};
  } else {
    names = a;
  }
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i].empty()) return false;
    auto o = make(names[i]);
    if (!o) return false;
    if (!L->PlaceAnywhere(*o)) return false;
    if (k == "cover" && i == 0) L->AddKeepout(Xy(L->back()), Xy(L->back()), 0.10);
  }
  return true;
}

}  // namespace

const std::vector<std::string>& CatalogueNames() {
  static const auto* names =
      new std::vector<std::string>{"poker",       "nuts",       "oil",        "cream", "cover",  "bowl", "yellow block",
                                   "green block", "pink block", "blue block", "tool",  "button", "box"};
  return *names;
}

StatusOr<SceneObject> MakeObject(const std::string& name) {
  using V = Eigen::Vector3d;
  using C = Eigen::Vector3f;
  if (name == "poker") return Solid(name, ShapeType::kBox, V(0.045, 0.0325, 0.0125), C(0.85f, 0.1f, 0.1f));
  if (name == "nuts") return Solid(name, ShapeType::kCylinder, V(0.03, 0.03, 0.025), C(0.6f, 0.4f, 0.2f));
  if (name == "oil") return Solid(name, ShapeType::kCylinder, V(0.025, 0.025, 0.04), C(0.95f, 0.78f, 0.1f));
  if (name == "cream") return Solid(name, ShapeType::kCylinder, V(0.035, 0.035, 0.025), C(0.95f, 0.95f, 0.92f));
  if (name == "cover") return Solid(name, ShapeType::kCylinder, V(0.04, 0.04, 0.006), C(0.6f, 0.2f, 0.85f));
  if (name == "yellow block") return Solid(name, ShapeType::kBox, V(0.02, 0.02, 0.02), C(1.0f, 0.92f, 0.0f));
  if (name == "green block") return Solid(name, ShapeType::kBox, V(0.02, 0.02, 0.02), C(0.1f, 0.75f, 0.2f));
  if (name == "pink block") return Solid(name, ShapeType::kBox, V(0.02, 0.02, 0.02), C(1.0f, 0.5f, 0.78f));
  if (name == "blue block") return Solid(name, ShapeType::kBox, V(0.02, 0.02, 0.02), C(0.1f, 0.3f, 0.95f));
  if (name == "tool") return Solid(name, ShapeType::kBox, V(0.08, 0.0125, 0.0125), C(0.25f, 0.25f, 0.25f));
  if (name == "button") {
    SceneObject o = Solid(name, ShapeType::kCylinder, V(0.03, 0.03, 0.015), C(1.0f, 0.5f, 0.0f));
    o.pushable = false;
    o.graspable = false;
    return o;
  }
  if (name == "bowl") {
    SceneObject o = Solid(name, ShapeType::kBowl, V(0.08, 0.08, 0.045), C(0.1f, 0.7f, 0.7f));
    o.pushable = false;
    return o;
  }
  if (name == "box") {
    SceneObject o = Solid(name, ShapeType::kOpenBox, V(0.09, 0.07, 0.03), C(0.8f, 0.65f, 0.45f));
    o.pushable = false;
    o.graspable = false;
    return o;
  }
  return NotFoundError("unknown object '" + name + "'");
}

Eigen::Vector2d DirectionOf(const std::string& w) {
  if (w == "left") return {-1, 0};
  if (w == "right") return {1, 0};
  if (w == "back") return {0, 1};
  return {0, 0};
}

StatusOr<World> BuildScene(const TaskVariation& v, uint64_t seed, int distractors, const PlacementRegion& region) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a of the id: the same layout on every platform
  for (char c : v.id) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  Rng rng(seed ^ h);
  for (int attempt = 0; attempt < 60; ++attempt) {
    Layout layout(&rng, region);
    Status error;
    if (!PlaceTaskObjects(v, &rng, region, &layout, &error)) {
      if (!error.ok()) return error;
      continue;
    }
    std::vector<std::string> pool;
    for (const auto& n : CatalogueNames()) {
      bool used = false;
      for (const auto& o : layout.placed()) used = used || o.name == n;
      if (!used && n != "bowl" && n != "box") pool.push_back(n);
    }
    for (int d = 0; d < distractors && !pool.empty(); ++d) {
      const int pick = rng.Int(0, static_cast<int>(pool.size()) - 1);
      auto o = MakeObject(pool[pick]);
      pool.erase(pool.begin() + pick);
      if (o.ok()) layout.PlaceAnywhere(*o);  // a distractor without room is left out
    }
    return World(std::move(layout.placed()));
  }
  return InternalError("no layout found for " + v.id + " seed " + std::to_string(seed));
}

}  // namespace behact::sim
