#include "sim/expert.h"

#include <cmath>

#include "sim/scene.h"

namespace behact::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

bool StartsWith(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }

// Wraps to (-period/2, period/2].
double WrapPeriod(double a, double period) {
  a = std::fmod(a + period / 2, period);
  if (a <= 0) a += period;
  return a - period / 2;
}

bool IsRect(const SceneObject& o) { return !o.is_round(); }

}  // namespace

Expert::Expert(const CellConfig& cell, ExpertOptions options)
    : grid_(cell.grid()), binner_(cell.rotation_binner()), options_(options) {}

Eigen::Matrix3d Expert::ToolDown(double yaw_rad) {
  return (Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

StatusOr<ExpertKeyframe> Expert::Snap(const Eigen::Vector3d& p_in, double yaw, double z_lo, double z_hi,
                                      bool suction_on) const {
  const SceneBounds& b = grid_.bounds();
  const Eigen::Vector3d p = p_in.cwiseMax(b.min_m).cwiseMin(b.max_m);
  BEHACT_ASSIGN_OR_RETURN(Eigen::Vector3i idx, grid_.PointToIndex(p));
  for (int i = 0; i < 4; ++i) {
    BEHACT_ASSIGN_OR_RETURN(Eigen::Vector3d c, grid_.IndexToCenter(idx));
    if (c.z() > z_hi && idx.z() > 0) {
      --idx.z();
    } else if (c.z() < z_lo && idx.z() + 1 < grid_.dims().z()) {
      ++idx.z();
    } else {
      break;
    }
  }
  const double res = binner_.resolution_deg() * kDeg;
  const double yaw_snapped = std::round(WrapPi(yaw) / res) * res;
  const Eigen::Quaterniond q(ToolDown(yaw_snapped));
  BEHACT_ASSIGN_OR_RETURN(Eigen::Vector3i bins, binner_.QuaternionToBins(q));
  BEHACT_ASSIGN_OR_RETURN(Eigen::Quaterniond qb, binner_.BinsToQuaternion(bins));
  BEHACT_ASSIGN_OR_RETURN(Eigen::Vector3d centre, grid_.IndexToCenter(idx));
  ExpertKeyframe k;
  k.T_world_tool.linear() = qb.normalized().toRotationMatrix();
  k.T_world_tool.translation() = centre;
  k.suction_on = suction_on;
  k.action.voxel = idx;
  k.action.rotation_bins = bins;
  k.action.suction_on = suction_on;
  return k;
}

StatusOr<ExpertKeyframe> Expert::Keyframe(const TaskVariation& v, const World& w, const Eigen::Isometry3d& T,
                                          const std::string& behavior) const {
  const Eigen::Vector3d tip = T.translation();
  const double psi = YawOf(T.linear());
  const bool suction = w.suction_on();
  const SceneObject* held = w.held_index() >= 0 ? &w.objects()[w.held_index()] : nullptr;
  auto object = [&](const std::string& name) -> StatusOr<const SceneObject*> {
    const SceneObject* o = w.Get(name);
    if (!o) return InvalidArgumentError("behavior '" + behavior + "': no '" + name + "' in the scene");
    return o;
  };
  auto need_held = [&]() -> Status {
    if (!held) return FailedPreconditionError("behavior '" + behavior + "' needs a held object");
    return Status::Ok();
  };
  // Tool pose placing the held object's centre at `xy` with its bottom at `bottom_z`, tool yaw `yaw`.
  const double hang = held ? tip.z() - held->bottom_z() : 0.0;
  auto place_held = [&](const Eigen::Vector2d& xy, double bottom_z, double yaw) {
    const Eigen::Vector3d c_tool = w.T_tool_held().translation();
    const Eigen::Vector3d offset = ToolDown(yaw) * c_tool;
    return Eigen::Vector3d(xy.x() - offset.x(), xy.y() - offset.y(), bottom_z + hang);
  };
  // Tool yaw turning the held object's yaw to match `target` modulo `period`, with the least turn.
  auto align_yaw = [&](double target, double period) { return psi + WrapPeriod(target - held->yaw_rad(), period); };
  auto held_xy = [&]() { return Eigen::Vector2d(held->T_world_object.translation().head<2>()); };
  auto xy_of = [](const SceneObject* o) { return Eigen::Vector2d(o->T_world_object.translation().head<2>()); };
  const std::string task_object = v.args.empty() ? std::string() : v.args[0];

  if (StartsWith(behavior, "get ")) {
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* o, object(behavior.substr(4)));
    const double yaw = IsRect(*o) ? WrapPeriod(o->yaw_rad(), M_PI / 2) : 0.0;
    const double top = o->top_z();
    return Snap({xy_of(o).x(), xy_of(o).y(), top + 0.002}, yaw, top - 0.0045, top + 0.0065, true);
  }
  if (behavior == "pull up") {
    return Snap({tip.x(), tip.y(), options_.safe_height_m}, psi, -1, 1, suction);
  }
  if (behavior == "drop down" || behavior == "drop left" || behavior == "drop right") {
    BEHACT_RETURN_IF_ERROR(need_held());
    Eigen::Vector2d xy = held_xy();
    if (behavior != "drop down") xy += options_.move_distance_m * DirectionOf(behavior.substr(5));
    Footprint f = FootprintOf(*held);
    f.center = xy;
    const double support = w.SupportHeight(w.held_index(), f);
    const Eigen::Vector3d p = place_held(xy, support + 0.006, psi);
    return Snap(p, psi, p.z() - 0.0035, p.z() + 0.006, false);
  }
  if (behavior == "drop cover on cream") {
    BEHACT_RETURN_IF_ERROR(need_held());
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* jar, object("cream"));
    const Eigen::Vector3d p = place_held(xy_of(jar), jar->top_z() + 0.003, psi);
    return Snap(p, psi, p.z() - 0.002, p.z() + 0.004, false);
  }
  if (StartsWith(behavior, "drop ")) {
    BEHACT_RETURN_IF_ERROR(need_held());
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* t, object(behavior.substr(5)));
    if (t->is_container()) {
      const double yaw = IsRect(*t) && IsRect(*held) ? align_yaw(t->yaw_rad(), M_PI / 2) : psi;
      const Eigen::Vector3d p = place_held(xy_of(t), t->top_z() + 0.015, yaw);
      return Snap(p, yaw, p.z() - 0.005, p.z() + 0.01, false);
    }
    if (held->shape == ShapeType::kBowl && held->inverted) {
      // Cover: lower the dome over the object until its rim is just above the table.
      const Eigen::Vector3d p = place_held(xy_of(t), 0.006, psi);
      return Snap(p, psi, p.z() - 0.003, p.z() + 0.006, false);
    }
    const double yaw = IsRect(*t) && IsRect(*held) ? align_yaw(t->yaw_rad(), M_PI / 2) : psi;
    const Eigen::Vector3d p = place_held(xy_of(t), t->top_z() + 0.004, yaw);
    return Snap(p, yaw, p.z() - 0.002, p.z() + 0.004, false);
  }
  if (behavior == "move left" || behavior == "move right" || behavior == "move back") {
    const Eigen::Vector2d d = options_.move_distance_m * DirectionOf(behavior.substr(5));
    return Snap({tip.x() + d.x(), tip.y() + d.y(), tip.z()}, psi, -1, 1, suction);
  }
  if (StartsWith(behavior, "move ")) {
    BEHACT_RETURN_IF_ERROR(need_held());
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* t, object(behavior.substr(5)));
    Eigen::Vector2d d = xy_of(t) - held_xy();
    if (d.norm() < 1e-6) d = Eigen::Vector2d::UnitX();
    d.normalize();
    if (held->name == "tool") {
      // Hit: sweep the stick, held across the approach direction, through the object.
      const double want = std::atan2(d.y(), d.x()) + M_PI / 2;
      const double yaw = align_yaw(want, M_PI);
      const Eigen::Vector3d p = place_held(xy_of(t) + 0.03 * d, 0.006, yaw);
      return Snap(p, yaw, p.z() - 0.003, p.z() + 0.004, suction);
    }
    // Bring: set the held object down beside the target, on the side it comes from.
    const double gap = t->bounding_radius_m() + held->bounding_radius_m() + 0.025;
    const Eigen::Vector3d p = place_held(xy_of(t) - gap * d, 0.01, psi);
    return Snap(p, psi, p.z() - 0.004, p.z() + 0.004, suction);
  }
  if (StartsWith(behavior, "above ")) {
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* t, object(behavior.substr(6)));
    if (held) {
      const double yaw = IsRect(*t) && IsRect(*held) ? align_yaw(t->yaw_rad(), M_PI / 2) : psi;
      const Eigen::Vector3d p = place_held(xy_of(t), t->top_z() + 0.03, yaw);
      return Snap(p, yaw, p.z() - 0.005, p.z() + 0.005, suction);
    }
    return Snap({xy_of(t).x(), xy_of(t).y(), t->top_z() + 0.04}, 0.0, -1, 1, suction);
  }
  if (StartsWith(behavior, "behind ")) {
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* t, object(behavior.substr(7)));
    const Eigen::Vector2d xy = xy_of(t) + Eigen::Vector2d(0, 0.07);
    return Snap({xy.x(), xy.y(), t->top_z() + 0.03}, 0.0, -1, 1, suction);
  }
  if (StartsWith(behavior, "right of ") || StartsWith(behavior, "left of ")) {
    // Beside X, where a push toward the other side starts (see sim/README.md).
    const bool right = StartsWith(behavior, "right of ");
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* t, object(behavior.substr(right ? 9 : 8)));
    const double side = right ? 1.0 : -1.0;
    const double clear = (IsRect(*t) ? t->half_extents_m.x() : t->radius_m()) + w.rules().cup_radius_m + 0.012;
    const double z = t->top_z() - 0.011;
    return Snap({xy_of(t).x() + side * clear, xy_of(t).y(), z}, 0.0, z - 0.0015, z + 0.0015, suction);
  }
  if (behavior == "align") {
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* t, object(task_object));
    const double z = t->T_world_object.translation().z();
    return Snap({tip.x(), tip.y(), z}, 0.0, z - 0.002, z + 0.002, suction);
  }
  if (behavior == "push left" || behavior == "push right") {
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* t, object(task_object));
    const Eigen::Vector2d d = DirectionOf(behavior.substr(5));
    const Eigen::Vector2d xy(xy_of(t).x() + d.x() * 0.06, tip.y());
    return Snap({xy.x(), xy.y(), tip.z()}, psi, tip.z() - 0.002, tip.z() + 0.002, suction);
  }
  if (behavior == "rotate") {
    const double yaw = psi + M_PI / 2 > M_PI + 1e-6 ? psi - M_PI / 2 : psi + M_PI / 2;
    if (held) return Snap(tip, yaw, tip.z() - 0.003, tip.z() + 0.003, suction);
    // Twist what the cup rests on (the cover of Close).
    const SceneObject* t = w.Get("cover");
    if (!t) return Snap(tip, yaw, -1, 1, suction);
    const double top = t->top_z();
    return Snap({xy_of(t).x(), xy_of(t).y(), top + 0.003}, yaw, top - 0.003, top + 0.008, suction);
  }
  if (behavior == "press") {
    BEHACT_ASSIGN_OR_RETURN(const SceneObject* b, object("button"));
    const double top = b->top_z();
    return Snap({xy_of(b).x(), xy_of(b).y(), top - 0.005}, psi, top - 0.0075, top - 0.0028, suction);
  }
  return InvalidArgumentError("behavior '" + behavior + "' is not in the library");
}

}  // namespace behact::sim
