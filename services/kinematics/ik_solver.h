#pragma once
/// Numerical inverse kinematics for ArmModel: Levenberg-Marquardt on the tool pose
/// error with adaptive damping, joint limits enforced at every step, and seeded
/// random restarts. Deterministic for a given options.seed.
///
/// Thread safety: Solve is const and keeps no state; share one solver across threads.

#include <cstdint>

#include "services/kinematics/arm_model.h"

namespace behact {

struct IkOptions {
  int max_iterations = 60;  ///< per attempt
  int max_attempts = 40;    ///< the seed, then random restarts
  double position_tolerance_m = 1e-6;
  double orientation_tolerance_rad = 1e-6;
  /// Solutions to collect before choosing the one nearest the seed (1: first found).
  int solutions_to_compare = 1;
  uint64_t seed = 0x5eed;
};

struct IkResult {
  JointVector q = JointVector::Zero();
  double position_error_m = 0.0;
  double orientation_error_rad = 0.0;
  int attempts = 0;
  int iterations = 0;
};

class IkSolver {
 public:
  explicit IkSolver(const ArmModel* model, IkOptions options = {}) : model_(model), options_(options) {}

  /// Joint positions placing the tool at `T_base_tool`, starting from `seed_q`.
  /// INVALID_ARGUMENT for a non-finite target; NOT_FOUND (with the best error reached)
  /// when no attempt converges, e.g. for an unreachable pose.
  StatusOr<IkResult> Solve(const Eigen::Isometry3d& T_base_tool, const JointVector& seed_q) const;
  StatusOr<IkResult> Solve(const Eigen::Isometry3d& T_base_tool, const JointVector& seed_q,
                           const IkOptions& options) const;

  const IkOptions& options() const { return options_; }

 private:
  /// One damped least-squares descent from q; returns true when it converged.
  bool Descend(const Eigen::Isometry3d& target, JointVector* q, double* pos_err, double* rot_err, int* iterations,
               const IkOptions& options) const;

  const ArmModel* model_;  // not owned
  IkOptions options_;
};

/// Pose error between a target and a reached pose: (position in metres, rotation angle in radians).
void PoseError(const Eigen::Isometry3d& target, const Eigen::Isometry3d& reached, double* position_m,
               double* rotation_rad);

}  // namespace behact
