#pragma once
/// Static-scene collision checking for the arm: every moving link's collision shapes
/// (the URDF's cylinders, boxes and spheres) against the table plane and axis-aligned box
/// obstacles, plus the joint limits. The base link is fixed to the table and is skipped.
/// Self-collision is not checked.
///
/// Frames: everything in the robot base frame, metres. Thread safety: immutable after
/// construction; IsValid and IsSegmentValid may be called from any number of threads.

#include <string>
#include <vector>

#include <Eigen/Core>

#include "services/kinematics/arm_model.h"

namespace behact::bridge {

/// An axis-aligned box in the base frame (a known static obstacle of the cell).
struct BoxObstacle {
  std::string name;
  Eigen::Vector3d center_m = Eigen::Vector3d::Zero();
  /// Full edge lengths, metres.
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();
};

struct CollisionOptions {
  /// Height of the table top in the base frame; every link must stay above it + margin.
  double table_height_m = 0.0;
  double table_margin_m = 0.005;
  std::vector<BoxObstacle> obstacles;
  /// Clearance kept from box obstacles, metres.
  double obstacle_margin_m = 0.01;
};

class CollisionChecker {
 public:
  /// `model` must outlive the checker.
  CollisionChecker(const ArmModel* model, CollisionOptions options);

  /// True when q is within the joint limits and no link touches the table or an obstacle.
  /// On false, `reason` (when given) names the link and what it hits.
  bool IsValid(const JointVector& q, std::string* reason = nullptr) const;
  /// Checks the straight joint-space segment a -> b at steps of at most `max_step_rad`
  /// on any joint (both ends included).
  bool IsSegmentValid(const JointVector& a, const JointVector& b, double max_step_rad,
                      std::string* reason = nullptr) const;

  /// Lowest point of all moving links above the table at q, metres (negative: below it).
  double TableClearance(const JointVector& q) const;

  const CollisionOptions& options() const { return options_; }
  const ArmModel& model() const { return *model_; }

 private:
  struct Shape {
    int link = 0;  // index into ArmModel::links()
    CollisionShape shape;
    std::vector<Eigen::Vector3d> sphere_centers_shape;  // spheres covering the shape, shape frame
    double sphere_radius_m = 0.0;
  };

  bool CheckShapes(const JointVector& q, std::string* reason, double* min_clearance) const;

  const ArmModel* model_;
  CollisionOptions options_;
  std::vector<Shape> shapes_;
};

}  // namespace behact::bridge
