#pragma once
/// The simulator's rigid-object layer: the objects of the paper's cell as rigid primitives
/// on a table (top at z = 0), and the simplified contact rules of the suction tool
/// (attach, release and settle, sideways push, button press, twist). See sim/README.md for
/// the exact rules. The arm itself is simulated by ArmDynamics; this layer only sees the
/// tool pose.
///
/// Frames: world = robot base frame, metres. An object's pose is the pose of its geometric
/// centre; objects stay upright (only yaw changes), except while held.
/// Thread safety: none; SimCore guards a World with its mutex.

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace behact::sim {

enum class ShapeType {
  kBox,       ///< solid box, half extents (x, y, z)
  kCylinder,  ///< solid cylinder along z, half extents (r, r, h/2)
  kOpenBox,   ///< container: floor and four walls, open at the top
  kBowl,      ///< container: cylindrical wall and floor; `inverted` puts the floor on top
};

struct SceneObject {
  std::string name;  ///< e.g. "poker", "yellow block", "bowl"
  ShapeType shape = ShapeType::kBox;
  Eigen::Vector3d half_extents_m = Eigen::Vector3d::Constant(0.02);
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  Eigen::Vector3f color = Eigen::Vector3f::Ones();  ///< linear RGB in [0, 1]
  double wall_m = 0.006;                            ///< containers only
  bool inverted = false;                            ///< bowl upside down (a dome)
  bool pushable = true;                             ///< moved by a sideways push
  bool graspable = true;                            ///< suction can hold it (not an open container, not the button)
  bool held = false;
  /// Yaw at scene reset, radians (for rotate / move / push checks).
  double initial_yaw_rad = 0.0;
  Eigen::Vector3d initial_position_m = Eigen::Vector3d::Zero();
  /// Tool yaw turned while the cup pressed on this object's top, radians (twist gesture).
  double twist_rad = 0.0;

  double radius_m() const { return half_extents_m.x(); }
  double bottom_z() const { return T_world_object.translation().z() - half_extents_m.z(); }
  double top_z() const { return T_world_object.translation().z() + half_extents_m.z(); }
  double yaw_rad() const;
  bool is_round() const { return shape == ShapeType::kCylinder || shape == ShapeType::kBowl; }
  bool is_container() const { return shape == ShapeType::kOpenBox || (shape == ShapeType::kBowl && !inverted); }
  /// Radius of the circle that encloses the footprint, metres.
  double bounding_radius_m() const;
};

/// A 2D footprint on the table plane: a circle or a yawed rectangle.
struct Footprint {
  bool circle = true;
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double radius = 0.0;                             ///< circle
  Eigen::Vector2d half = Eigen::Vector2d::Zero();  ///< rectangle half sizes
  double yaw = 0.0;                                ///< rectangle
};

Footprint FootprintOf(const SceneObject& o);
/// Footprint shrunk (or grown, for negative values) by `margin_m` on every side.
Footprint Inset(const Footprint& f, double margin_m);
/// True when the interiors overlap.
bool Overlaps(const Footprint& a, const Footprint& b);
/// True when `inner` lies entirely inside `outer`.
bool Contains(const Footprint& outer, const Footprint& inner);
/// The smallest translation of `b` that separates it from `a` (zero when apart).
Eigen::Vector2d SeparationOf(const Footprint& a, const Footprint& b);
/// True when the point lies inside the footprint.
bool ContainsPoint(const Footprint& f, const Eigen::Vector2d& p);

/// Tunables of the contact rules, metres / radians.
struct WorldRules {
  double cup_radius_m = 0.02;
  double tool_length_m = 0.12;          ///< suction tool, tip to flange
  double attach_above_m = 0.008;        ///< cup lip at most this far above the top surface
  double attach_below_m = 0.006;        ///< ... or at most this far pressed into it
  double attach_edge_margin_m = 0.003;  ///< cup centre at least this far inside the top face
  double push_min_depth_m = 0.008;      ///< pusher bottom this far below an object's top
  double press_depth_m = 0.002;         ///< button registers when pressed this far
  double twist_window_m = 0.012;        ///< cup within this height above a top for a twist
};

class World {
 public:
  World() = default;
  explicit World(std::vector<SceneObject> objects, WorldRules rules = {});

  const std::vector<SceneObject>& objects() const { return objects_; }
  std::vector<SceneObject>& mutable_objects() { return objects_; }
  const WorldRules& rules() const { return rules_; }
  /// Index of the named object or -1.
  int Find(const std::string& name) const;
  const SceneObject* Get(const std::string& name) const;

  bool suction_on() const { return suction_on_; }
  /// Index of the held object or -1.
  int held_index() const { return held_; }
  std::string held_name() const { return held_ >= 0 ? objects_[held_].name : std::string(); }
  bool button_pressed() const { return button_pressed_; }
  /// Pose of the held object in the tool frame (valid while holding).
  const Eigen::Isometry3d& T_tool_held() const { return T_tool_held_; }

  /// Applies the contact rules for the tool at T_world_tool: the held object follows,
  /// pushed objects move, a pressed button registers, a twist accumulates; with suction on
  /// and nothing held, an object under the cup is attached. Call at the physics rate.
  void Update(const Eigen::Isometry3d& T_world_tool);
  /// Switches the suction; off releases the held object, which settles straight down.
  void SetSuction(bool on, const Eigen::Isometry3d& T_world_tool);

  /// Height of the highest support under footprint `f` of object `self` (table = 0),
  /// ignoring `self` and the held object.
  double SupportHeight(int self, const Footprint& f) const;
  /// Drops object i straight down onto its support, upright with its yaw kept.
  void Settle(int i);

  /// The object whose top surface is under the cup (the one an attach would take) or -1.
  int ObjectUnderCup(const Eigen::Isometry3d& T_world_tool) const;

 private:
  void TryAttach(const Eigen::Isometry3d& T_world_tool);
  void Push(const Eigen::Isometry3d& T_world_tool);

  std::vector<SceneObject> objects_;
  WorldRules rules_;
  bool suction_on_ = false;
  int held_ = -1;
  Eigen::Isometry3d T_tool_held_ = Eigen::Isometry3d::Identity();
  bool button_pressed_ = false;
  std::optional<double> last_tool_yaw_;
};

/// Yaw of a rotation about world z (from its x axis), radians.
double YawOf(const Eigen::Matrix3d& R);
/// An upright pose with yaw `yaw_rad` at `p`.
Eigen::Isometry3d UprightPose(const Eigen::Vector3d& p, double yaw_rad);
/// Wraps an angle to (-pi, pi].
double WrapPi(double a);

}  // namespace behact::sim
