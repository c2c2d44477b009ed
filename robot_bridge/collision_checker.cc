#include "robot_bridge/collision_checker.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace behact::bridge {
namespace {

// Lowest z of a shape placed at T_base_shape. Exact for cylinders, boxes and spheres.
double LowestZ(const CollisionShape& s, const Eigen::Isometry3d& T_base_shape) {
  const Eigen::Vector3d c = T_base_shape.translation();
  const Eigen::Matrix3d& R = T_base_shape.linear();
  switch (s.type) {
    case CollisionShape::Type::kCylinder: {
      const double r = s.size_m.x();
      const double half = 0.5 * s.size_m.y();
      const double az = std::abs(R(2, 2));
      return c.z() - half * az - r * std::sqrt(std::max(0.0, 1.0 - az * az));
    }
    case CollisionShape::Type::kBox: {
      const Eigen::Vector3d h = 0.5 * s.size_m;
      return c.z() - (std::abs(R(2, 0)) * h.x() + std::abs(R(2, 1)) * h.y() + std::abs(R(2, 2)) * h.z());
    }
    case CollisionShape::Type::kSphere:
      return c.z() - s.size_m.x();
  }
  return c.z();
}

// Squared distance from p to an axis-aligned box.
double SquaredDistanceToBox(const Eigen::Vector3d& p, const BoxObstacle& box) {
  const Eigen::Vector3d lo = box.center_m - 0.5 * box.size_m;
  const Eigen::Vector3d hi = box.center_m + 0.5 * box.size_m;
  const Eigen::Vector3d clamped = p.cwiseMax(lo).cwiseMin(hi);
  return (p - clamped).squaredNorm();
}

}  // namespace

CollisionChecker::CollisionChecker(const ArmModel* model, CollisionOptions options)
    : model_(model), options_(std::move(options)) {
  const auto& links = model_->links();
  for (size_t li = 1; li < links.size(); ++li) {  // links[0] is the base: fixed, skipped
    for (const CollisionShape& cs : links[li].collision) {
      Shape s;
      s.link = static_cast<int>(li);
      s.shape = cs;
      // Spheres covering the shape for the obstacle test: along the axis of a cylinder
      // (ends included, so it is slightly conservative), on the long axis of a box.
      if (cs.type == CollisionShape::Type::kCylinder) {
        const double r = cs.size_m.x();
        const double half = 0.5 * cs.size_m.y();
        const int n = std::max(2, static_cast<int>(std::ceil(2.0 * half / std::max(r, 1e-3))) + 1);
        s.sphere_radius_m = r;
        for (int k = 0; k < n; ++k) {
          s.sphere_centers_shape.emplace_back(0.0, 0.0, -half + 2.0 * half * k / (n - 1));
        }
      } else if (cs.type == CollisionShape::Type::kBox) {
        int axis;
        const Eigen::Vector3d h = 0.5 * cs.size_m;
        h.maxCoeff(&axis);
        Eigen::Vector3d others = h;
        others[axis] = 0.0;
        s.sphere_radius_m = others.norm();
        const int n = std::max(2, static_cast<int>(std::ceil(2.0 * h[axis] / std::max(s.sphere_radius_m, 1e-3))) + 1);
        for (int k = 0; k < n; ++k) {
          Eigen::Vector3d c = Eigen::Vector3d::Zero();
          c[axis] = -h[axis] + 2.0 * h[axis] * k / (n - 1);
          s.sphere_centers_shape.push_back(c);
        }
      } else {
        s.sphere_radius_m = cs.size_m.x();
        s.sphere_centers_shape.emplace_back(Eigen::Vector3d::Zero());
      }
      shapes_.push_back(std::move(s));
    }
  }
}

bool CollisionChecker::CheckShapes(const JointVector& q, std::string* reason, double* min_clearance) const {
  thread_local std::vector<Eigen::Isometry3d> poses;
  model_->LinkPoses(q, &poses);
  const double floor_z = options_.table_height_m + options_.table_margin_m;
  bool ok = true;
  for (const Shape& s : shapes_) {
    const Eigen::Isometry3d T = poses[s.link] * s.shape.T_link_shape;
    const double low = LowestZ(s.shape, T);
    if (min_clearance) *min_clearance = std::min(*min_clearance, low - options_.table_height_m);
    if (low <= floor_z) {
      if (reason) {
        std::ostringstream m;
        m << "link '" << model_->links()[s.link].name << "' reaches z = " << low << " m, below the table top ("
          << options_.table_height_m << " m) + margin " << options_.table_margin_m << " m";
        *reason = m.str();
      }
      if (!min_clearance) return false;
      ok = false;
    }
    for (const BoxObstacle& box : options_.obstacles) {
      const double limit = s.sphere_radius_m + options_.obstacle_margin_m;
      for (const Eigen::Vector3d& c : s.sphere_centers_shape) {
        if (SquaredDistanceToBox(T * c, box) < limit * limit) {
          if (reason) *reason = "link '" + model_->links()[s.link].name + "' hits obstacle '" + box.name + "'";
          if (!min_clearance) return false;
          ok = false;
          break;
        }
      }
    }
  }
  return ok;
}

bool CollisionChecker::IsValid(const JointVector& q, std::string* reason) const {
  if (!q.allFinite()) {
    if (reason) *reason = "joint positions are not finite";
    return false;
  }
  if (!model_->WithinLimits(q, 1e-6)) {
    if (reason) {
      const JointVector lo = model_->lower_limits(), hi = model_->upper_limits();
      for (int i = 0; i < kArmDof; ++i) {
        if (q[i] < lo[i] - 1e-6 || q[i] > hi[i] + 1e-6) {
          std::ostringstream m;
          m << "joint '" << model_->joints()[i].name << "' at " << q[i] << " rad is outside [" << lo[i] << ", " << hi[i]
            << "]";
          *reason = m.str();
          break;
        }
      }
    }
    return false;
  }
  return CheckShapes(q, reason, nullptr);
}

bool CollisionChecker::IsSegmentValid(const JointVector& a, const JointVector& b, double max_step_rad,
                                      std::string* reason) const {
  const double span = (b - a).cwiseAbs().maxCoeff();
  const int steps = std::max(1, static_cast<int>(std::ceil(span / std::max(max_step_rad, 1e-4))));
  for (int k = 0; k <= steps; ++k) {
    const JointVector q = a + (b - a) * (static_cast<double>(k) / steps);
    if (!IsValid(q, reason)) return false;
  }
  return true;
}

double CollisionChecker::TableClearance(const JointVector& q) const {
  double clearance = std::numeric_limits<double>::infinity();
  CheckShapes(q, nullptr, &clearance);
  return clearance;
}

}  // namespace behact::bridge
