#include "sim/success.h"

#include <cmath>
#include <sstream>

#include "sim/scene.h"

namespace behact::sim {
namespace {

constexpr double kRestTol = 0.004;
constexpr double kYawTol = 1e-3;  // rad, about 0.06 degrees

SuccessResult Fail(const std::string& why) { return {false, why}; }
SuccessResult Pass(const std::string& what) { return {true, what}; }

std::string Cm(double m) {
  std::ostringstream s;
  s.precision(3);
  s << m * 100 << " cm";
  return s.str();
}

std::string Deg(double rad) {
  std::ostringstream s;
  s.precision(3);
  s << rad * 180 / M_PI << " deg";
  return s.str();
}

Eigen::Vector2d Displacement(const SceneObject& o) {
  return o.T_world_object.translation().head<2>() - o.initial_position_m.head<2>();
}

bool OnTable(const SceneObject& o) { return !o.held && o.bottom_z() < kRestTol; }

SuccessResult Directional(const SceneObject& o, const std::string& word, double along_min, double across_max) {
  const Eigen::Vector2d dir = DirectionOf(word);
  const Eigen::Vector2d d = Displacement(o);
  const double along = d.dot(dir);
  const double across = std::abs(d.x() * dir.y() - d.y() * dir.x());
  if (o.held) return Fail(o.name + " is still held");
  if (!OnTable(o)) return Fail(o.name + " is not resting on the table");
  if (along < along_min) return Fail(o.name + " moved " + Cm(along) + " " + word + ", needs " + Cm(along_min));
  if (across > across_max) return Fail(o.name + " drifted " + Cm(across) + " sideways");
  return Pass(o.name + " moved " + Cm(along) + " " + word);
}

}  // namespace

SuccessResult CheckSuccess(const TaskVariation& v, const World& w) {
  const std::string& k = v.family_key;
  const auto& a = v.args;
  auto get = [&](const std::string& n) { return w.Get(n); };
  // Variations the behavior library cannot express are judged like any other of their family: a
  // policy that does not decompose (the baselines) may still solve them.
  if (k == "put_in" && a.size() >= 2) {
    const SceneObject* o = get(a[0]);
    const SceneObject* c = get(a[1]);
    if (!o || !c) return Fail("scene lacks " + a[0] + " or " + a[1]);
    if (o->held) return Fail(o->name + " is still held");
    if (!Contains(Inset(FootprintOf(*c), c->wall_m), FootprintOf(*o)))
      return Fail(o->name + " is not inside the " + c->name);
    if (o->bottom_z() > c->bottom_z() + c->wall_m + kRestTol)
      return Fail(o->name + " is not resting on the " + c->name + "'s floor");
    return Pass(o->name + " is in the " + c->name);
  }
  if ((k == "move" || k == "push") && a.size() >= 2) {
    const SceneObject* o = get(a[0]);
    if (!o) return Fail("scene lacks " + a[0]);
    return k == "move" ? Directional(*o, a[1], 0.08, 0.06) : Directional(*o, a[1], 0.05, 0.05);
  }
  if (k == "stack" && a.size() >= 2) {
    const SceneObject* top = get(a[0]);
    const SceneObject* base = get(a[1]);
    if (!top || !base) return Fail("scene lacks " + a[0] + " or " + a[1]);
    if (top->held) return Fail(top->name + " is still held");
    if (std::abs(top->bottom_z() - base->top_z()) > kRestTol)
      return Fail(top->name + " does not rest on the " + base->name);
    const double off = (top->T_world_object.translation() - base->T_world_object.translation()).head<2>().norm();
    if (off > 0.015) return Fail(top->name + " is " + Cm(off) + " off the " + base->name + "'s centre");
    return Pass(top->name + " is on the " + base->name);
  }
  if (k == "cover" && !a.empty()) {
    const SceneObject* o = get(a[0]);
    const SceneObject* bowl = get("bowl");
    if (!o || !bowl) return Fail("scene lacks " + a[0] + " or the bowl");
    if (bowl->held) return Fail("the bowl is still held");
    if (!bowl->inverted || bowl->bottom_z() > kRestTol) return Fail("the bowl is not upside down on the table");
    if (!Contains(Inset(FootprintOf(*bowl), bowl->wall_m), FootprintOf(*o)))
      return Fail("the bowl does not cover the " + o->name);
    return Pass("the bowl covers the " + o->name);
  }
  if (k == "uncover" && a.size() >= 2) {
    const SceneObject* o = get(a[1]);
    const SceneObject* bowl = get("bowl");
    if (!o || !bowl) return Fail("scene lacks " + a[1] + " or the bowl");
    if (!o->held) return Fail(o->name + " is not held");
    if (o->bottom_z() < 0.03) return Fail(o->name + " is not lifted");
    if (bowl->held) return Fail("the bowl is still held");
    const double d = (bowl->T_world_object.translation() - o->initial_position_m).head<2>().norm();
    if (d < bowl->radius_m()) return Fail("the bowl was not moved off the " + o->name);
    return Pass(o->name + " uncovered and picked up");
  }
  if (k == "hit" && !a.empty()) {
    const SceneObject* o = get(a[0]);
    if (!o) return Fail("scene lacks " + a[0]);
    const double d = Displacement(*o).norm();
    if (d < 0.03) return Fail(o->name + " moved only " + Cm(d));
    return Pass(o->name + " was hit " + Cm(d));
  }
  if (k == "rotate" && !a.empty()) {
    const SceneObject* o = get(a[0]);
    if (!o) return Fail("scene lacks " + a[0]);
    if (o->held) return Fail(o->name + " is still held");
    if (o->bottom_z() > kRestTol) return Fail(o->name + " is not back on the table");
    double dyaw = std::fmod(std::abs(WrapPi(o->yaw_rad() - o->initial_yaw_rad)), M_PI);
    dyaw = std::min(dyaw, M_PI - dyaw);
    // Turns are commanded in 5-degree bins, so a policy that turns by exactly 45 degrees lands on the
    // threshold; the settled yaw carries about 1e-5 rad of numerical noise, which must not decide.
    if (dyaw < M_PI / 4 - kYawTol) return Fail(o->name + " turned only " + Deg(dyaw));
    return Pass(o->name + " turned " + Deg(dyaw));
  }
  if (k == "bring" && a.size() >= 2) {
    const SceneObject* o = get(a[0]);
    const SceneObject* t = get(a[1]);
    if (!o || !t) return Fail("scene lacks " + a[0] + " or " + a[1]);
    const double d = (o->T_world_object.translation() - t->T_world_object.translation()).head<2>().norm();
    const double gap = d - o->bounding_radius_m() - t->bounding_radius_m();
    if (gap > 0.05) return Fail(o->name + " is " + Cm(gap) + " from the " + t->name);
    return Pass(o->name + " is next to the " + t->name);
  }
  if (k == "press") {
    if (!w.Get("button")) return Fail("scene lacks the button");
    return w.button_pressed() ? Pass("the button was pressed") : Fail("the button was not pressed");
  }
  if (k == "close" && !a.empty()) {
    const SceneObject* jar = get(a[0]);
    const SceneObject* cover = get("cover");
    if (!jar || !cover) return Fail("scene lacks " + a[0] + " or the cover");
    if (cover->held) return Fail("the cover is still held");
    if (std::abs(cover->bottom_z() - jar->top_z()) > kRestTol)
      return Fail("the cover does not rest on the " + jar->name);
    const double off = (cover->T_world_object.translation() - jar->T_world_object.translation()).head<2>().norm();
    if (off > 0.012) return Fail("the cover is " + Cm(off) + " off centre");
    if (std::abs(cover->twist_rad) < M_PI / 4) return Fail("the cover was not twisted shut");
    return Pass("the " + jar->name + " is closed");
  }
  return Fail("no success check for variation " + v.id);
}

}  // namespace behact::sim
