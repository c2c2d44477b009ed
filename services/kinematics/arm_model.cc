#include "services/kinematics/arm_model.h"

#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

namespace behact {
namespace {

// urdfdom reports parse errors through console_bridge; capture the first one so it
// lands in our Status instead of on stderr.
class CapturingHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR && first_error.empty()) first_error = text;
  }
  std::string first_error;
};

std::mutex g_console_mutex;  // console_bridge's handler is process-global

Eigen::Isometry3d ToIsometry(const urdf::Pose& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  T.linear() =
      Eigen::Quaterniond(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z).normalized().toRotationMatrix();
  return T;
}

void AddCollision(const urdf::Link& link, const Eigen::Isometry3d& T_body_link, LinkInfo* body) {
  for (const auto& c : link.collision_array) {
    if (!c || !c->geometry) continue;
    CollisionShape shape;
    shape.T_link_shape = T_body_link * ToIsometry(c->origin);
    switch (c->geometry->type) {
      case urdf::Geometry::CYLINDER: {
        auto* g = static_cast<urdf::Cylinder*>(c->geometry.get());
        shape.type = CollisionShape::Type::kCylinder;
        shape.size_m = {g->radius, g->length, 0};
        break;
      }
      case urdf::Geometry::BOX: {
        auto* g = static_cast<urdf::Box*>(c->geometry.get());
        shape.type = CollisionShape::Type::kBox;
        shape.size_m = {g->dim.x, g->dim.y, g->dim.z};
        break;
      }
      case urdf::Geometry::SPHERE: {
        auto* g = static_cast<urdf::Sphere*>(c->geometry.get());
        shape.type = CollisionShape::Type::kSphere;
        shape.size_m = {g->radius, 0, 0};
        break;
      }
      default:
        continue;  // meshes are not used for collision here
    }
    body->collision.push_back(shape);
  }
}

// Adds `link`'s inertia, expressed with T_body_link, to `body` (parallel-axis theorem).
void AddInertia(const urdf::Link& link, const Eigen::Isometry3d& T_body_link, LinkInfo* body) {
  if (!link.inertial || link.inertial->mass <= 0) return;
  const auto& in = *link.inertial;
  const Eigen::Isometry3d T_body_com = T_body_link * ToIsometry(in.origin);
  Eigen::Matrix3d I_com;
  I_com << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
  const Eigen::Matrix3d R = T_body_com.linear();
  const Eigen::Matrix3d I_rot = R * I_com * R.transpose();
  const double m_new = in.mass;
  const Eigen::Vector3d c_new = T_body_com.translation();
  const double m_old = body->mass_kg;
  const Eigen::Vector3d c_old = body->com_m;
  const double m = m_old + m_new;
  const Eigen::Vector3d c = (m_old * c_old + m_new * c_new) / m;
  auto shift = [](double mass, const Eigen::Vector3d& d) {
    return mass * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose());
  };
  body->inertia_kgm2 = body->inertia_kgm2 + shift(m_old, c_old - c) + I_rot + shift(m_new, c_new - c);
  body->mass_kg = m;
  body->com_m = c;
}

// Merges `link` and its fixed descendants into `body`; records the tool frame if found.
void MergeFixedSubtree(const urdf::Link& link, const Eigen::Isometry3d& T_body_link, LinkInfo* body,
                       const std::string& tool_link, Eigen::Isometry3d* T_body_tool, bool* found_tool) {
  AddInertia(link, T_body_link, body);
  AddCollision(link, T_body_link, body);
  if (link.name == tool_link) {
    *T_body_tool = T_body_link;
    *found_tool = true;
  }
  for (const auto& child_joint : link.child_joints) {
    if (child_joint->type != urdf::Joint::FIXED) continue;
    for (const auto& cl : link.child_links) {
      if (cl->name == child_joint->child_link_name) {
        MergeFixedSubtree(*cl, T_body_link * ToIsometry(child_joint->parent_to_joint_origin_transform), body, tool_link,
                          T_body_tool, found_tool);
      }
    }
  }
}

// T <- T * T_parent_joint * Rot(axis, q). Joints about +z (every joint of a DH-style URDF)
// take a shortcut: rotating the first two columns costs far less than an AngleAxis.
inline void ApplyJoint(const JointInfo& j, double q, Eigen::Isometry3d* T) {
  *T = *T * j.T_parent_joint;
  if (j.axis.x() == 0.0 && j.axis.y() == 0.0 && j.axis.z() == 1.0) {
    const double c = std::cos(q), s = std::sin(q);
    auto R = T->linear();
    const Eigen::Vector3d c0 = R.col(0), c1 = R.col(1);
    R.col(0) = c * c0 + s * c1;
    R.col(1) = c * c1 - s * c0;
  } else {
    *T = *T * Eigen::AngleAxisd(q, j.axis);
  }
}

}  // namespace

StatusOr<ArmModel> ArmModel::FromUrdfFile(const std::string& path, const std::string& base_link,
                                          const std::string& tool_link) {
  std::ifstream in(path);
  if (!in) return NotFoundError(path + ": cannot open URDF file");
  std::stringstream xml;
  xml << in.rdbuf();
  return FromUrdfString(xml.str(), path, base_link, tool_link);
}

StatusOr<ArmModel> ArmModel::FromUrdfString(const std::string& xml, const std::string& source,
                                            const std::string& base_link, const std::string& tool_link) {
  urdf::ModelInterfaceSharedPtr urdf_model;
  {
    std::lock_guard<std::mutex> lock(g_console_mutex);
    CapturingHandler handler;
    console_bridge::useOutputHandler(&handler);
    urdf_model = urdf::parseURDF(xml);
    console_bridge::restorePreviousOutputHandler();
    if (!urdf_model) {
      return InvalidArgumentError(
          source + ": malformed URDF: " + (handler.first_error.empty() ? "parse failed" : handler.first_error));
    }
  }
  urdf::LinkConstSharedPtr tool = urdf_model->getLink(tool_link);
  if (!tool) return InvalidArgumentError(source + ": URDF has no link '" + tool_link + "'");
  if (!urdf_model->getLink(base_link)) return InvalidArgumentError(source + ": URDF has no link '" + base_link + "'");

  // Walk up from the tool to the base, collecting the moving joints.
  std::vector<urdf::JointConstSharedPtr> chain;
  for (urdf::LinkConstSharedPtr l = tool; l->name != base_link;) {
    urdf::JointConstSharedPtr j = l->parent_joint;
    if (!j) return InvalidArgumentError(source + ": link '" + tool_link + "' is not below '" + base_link + "'");
    if (j->type == urdf::Joint::REVOLUTE || j->type == urdf::Joint::CONTINUOUS) {
      chain.push_back(j);
    } else if (j->type != urdf::Joint::FIXED) {
      return InvalidArgumentError(source + ": joint '" + j->name + "' is neither revolute nor fixed");
    }
    l = urdf_model->getLink(j->parent_link_name);
  }
  std::reverse(chain.begin(), chain.end());
  if (static_cast<int>(chain.size()) != kArmDof) {
    return InvalidArgumentError(source + ": expected " + std::to_string(kArmDof) + " revolute joints between '" +
                                base_link + "' and '" + tool_link + "', found " + std::to_string(chain.size()));
  }

  ArmModel model;
  model.name_ = urdf_model->getName();
  bool found_tool = false;
  Eigen::Isometry3d T_body_tool = Eigen::Isometry3d::Identity();

  LinkInfo base;
  base.name = base_link;
  // The base body collects everything rigidly attached below the base up to the first joint.
  {
    urdf::LinkConstSharedPtr b = urdf_model->getLink(base_link);
    AddInertia(*b, Eigen::Isometry3d::Identity(), &base);
    AddCollision(*b, Eigen::Isometry3d::Identity(), &base);
  }
  model.links_.push_back(base);

  for (size_t i = 0; i < chain.size(); ++i) {
    const urdf::Joint& j = *chain[i];
    JointInfo info;
    info.name = j.name;
    info.T_parent_joint = ToIsometry(j.parent_to_joint_origin_transform);
    info.axis = Eigen::Vector3d(j.axis.x, j.axis.y, j.axis.z).normalized();
    if (!info.axis.allFinite()) return InvalidArgumentError(source + ": joint '" + j.name + "' has a zero axis");
    if (j.type == urdf::Joint::CONTINUOUS || !j.limits) {
      info.lower_rad = -2 * M_PI;
      info.upper_rad = 2 * M_PI;
    } else {
      info.lower_rad = j.limits->lower;
      info.upper_rad = j.limits->upper;
      if (!(info.lower_rad < info.upper_rad)) {
        return InvalidArgumentError(source + ": joint '" + j.name + "' has lower limit >= upper limit");
      }
    }
    if (j.limits) {
      if (j.limits->velocity > 0) info.velocity_limit_rad_s = j.limits->velocity;
      if (j.limits->effort > 0) info.effort_limit_nm = j.limits->effort;
    }
    if (j.dynamics) info.damping_nms = j.dynamics->damping;
    model.joints_.push_back(info);

    // The moving body: the joint's child link plus its fixed descendants, up to the next joint.
    LinkInfo body;
    urdf::LinkConstSharedPtr child = urdf_model->getLink(j.child_link_name);
    body.name = child->name;
    MergeFixedSubtree(*child, Eigen::Isometry3d::Identity(), &body, tool_link, &T_body_tool, &found_tool);
    model.links_.push_back(body);

    // Keep the model simple: each moving joint hangs directly off the previous moving body.
    if (i + 1 < chain.size() && chain[i + 1]->parent_link_name != child->name) {
      return InvalidArgumentError(source + ": fixed links between moving joints are not supported ('" +
                                  chain[i + 1]->name + "')");
    }
  }
  if (!found_tool)
    return InvalidArgumentError(source + ": tool link '" + tool_link + "' is not rigidly attached to the last joint");
  model.T_flange_tool_ = T_body_tool;
  return model;
}

std::vector<std::string> ArmModel::joint_names() const {
  std::vector<std::string> names;
  for (const auto& j : joints_) names.push_back(j.name);
  return names;
}

JointVector ArmModel::lower_limits() const {
  JointVector v;
  for (int i = 0; i < kArmDof; ++i) v[i] = joints_[i].lower_rad;
  return v;
}

JointVector ArmModel::upper_limits() const {
  JointVector v;
  for (int i = 0; i < kArmDof; ++i) v[i] = joints_[i].upper_rad;
  return v;
}

bool ArmModel::WithinLimits(const JointVector& q, double tol) const {
  for (int i = 0; i < kArmDof; ++i) {
    if (!(q[i] >= joints_[i].lower_rad - tol && q[i] <= joints_[i].upper_rad + tol)) return false;
  }
  return true;
}

Eigen::Isometry3d ArmModel::ForwardKinematics(const JointVector& q) const {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < kArmDof; ++i) ApplyJoint(joints_[i], q[i], &T);
  return T * T_flange_tool_;
}

void ArmModel::LinkPoses(const JointVector& q, std::vector<Eigen::Isometry3d>* poses,
                         Eigen::Isometry3d* T_base_tool) const {
  poses->resize(links_.size());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  (*poses)[0] = T;
  for (int i = 0; i < kArmDof; ++i) {
    ApplyJoint(joints_[i], q[i], &T);
    (*poses)[i + 1] = T;
  }
  if (T_base_tool) *T_base_tool = T * T_flange_tool_;
}

Jacobian ArmModel::ToolJacobian(const JointVector& q, Eigen::Isometry3d* T_base_tool) const {
  std::array<Eigen::Vector3d, kArmDof> axes, origins;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < kArmDof; ++i) {
    ApplyJoint(joints_[i], q[i], &T);
    // A joint's axis and origin are unchanged by its own rotation.
    axes[i] = T.linear() * joints_[i].axis;
    origins[i] = T.translation();
  }
  const Eigen::Isometry3d tool = T * T_flange_tool_;
  Jacobian J;
  for (int i = 0; i < kArmDof; ++i) {
    J.block<3, 1>(0, i) = axes[i].cross(tool.translation() - origins[i]);
    J.block<3, 1>(3, i) = axes[i];
  }
  if (T_base_tool) *T_base_tool = tool;
  return J;
}

}  // namespace behact
