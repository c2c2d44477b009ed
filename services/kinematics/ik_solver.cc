#include "services/kinematics/ik_solver.h"

#include <cmath>
#include <limits>
#include <random>
#include <sstream>

#include <Eigen/Cholesky>

namespace behact {
namespace {

// Pose error as a 6-vector (position; rotation vector) taking `reached` to `target`.
Eigen::Matrix<double, 6, 1> ErrorTwist(const Eigen::Isometry3d& target, const Eigen::Isometry3d& reached) {
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = target.translation() - reached.translation();
  const Eigen::AngleAxisd aa(target.linear() * reached.linear().transpose());
  e.tail<3>() = aa.axis() * aa.angle();
  if (!e.tail<3>().allFinite()) e.tail<3>().setZero();
  return e;
}

// Moves q back inside the limits: whole turns first (same pose), clamping last.
void EnforceLimits(const JointVector& lo, const JointVector& hi, JointVector* q) {
  for (int i = 0; i < kArmDof; ++i) {
    double v = (*q)[i];
    while (v > hi[i] && v - 2 * M_PI >= lo[i]) v -= 2 * M_PI;
    while (v < lo[i] && v + 2 * M_PI <= hi[i]) v += 2 * M_PI;
    (*q)[i] = std::clamp(v, lo[i], hi[i]);
  }
}

}  // namespace

void PoseError(const Eigen::Isometry3d& target, const Eigen::Isometry3d& reached, double* position_m,
               double* rotation_rad) {
  *position_m = (target.translation() - reached.translation()).norm();
  const Eigen::Quaterniond a(target.linear()), b(reached.linear());
  *rotation_rad = 2.0 * std::acos(std::min(1.0, std::abs(a.dot(b))));
}

bool IkSolver::Descend(const Eigen::Isometry3d& target, JointVector* q, double* pos_err, double* rot_err,
                       int* iterations, const IkOptions& options) const {
  const JointVector lo = model_->lower_limits();
  const JointVector hi = model_->upper_limits();
  Eigen::Isometry3d reached;
  Jacobian J = model_->ToolJacobian(*q, &reached);
  Eigen::Matrix<double, 6, 1> e = ErrorTwist(target, reached);
  double cost = e.squaredNorm();
  double lambda = 1e-3;
  for (int it = 0; it < options.max_iterations; ++it) {
    ++*iterations;
    PoseError(target, reached, pos_err, rot_err);
    if (*pos_err < options.position_tolerance_m && *rot_err < options.orientation_tolerance_rad) return true;
    // Levenberg-Marquardt step: (J^T J + lambda diag(J^T J) + lambda I) dq = J^T e.
    const Eigen::Matrix<double, kArmDof, kArmDof> JtJ = J.transpose() * J;
    Eigen::Matrix<double, kArmDof, kArmDof> A = JtJ;
    A.diagonal() += lambda * (JtJ.diagonal() + JointVector::Ones());
    const JointVector dq = A.ldlt().solve(J.transpose() * e);
    JointVector candidate = *q + dq;
    EnforceLimits(lo, hi, &candidate);
    Eigen::Isometry3d cand_pose;
    const Jacobian cand_J = model_->ToolJacobian(candidate, &cand_pose);
    const Eigen::Matrix<double, 6, 1> cand_e = ErrorTwist(target, cand_pose);
    const double cand_cost = cand_e.squaredNorm();
    if (cand_cost < cost) {
      *q = candidate;
      J = cand_J;
      e = cand_e;
      reached = cand_pose;
      cost = cand_cost;
      lambda = std::max(lambda * 0.3, 1e-9);
    } else {
      lambda *= 10.0;
      if (lambda > 1e6) break;  // stuck in a local minimum or against a limit
    }
  }
  PoseError(target, reached, pos_err, rot_err);
  return *pos_err < options.position_tolerance_m && *rot_err < options.orientation_tolerance_rad;
}

StatusOr<IkResult> IkSolver::Solve(const Eigen::Isometry3d& target, const JointVector& seed_q) const {
  return Solve(target, seed_q, options_);
}

StatusOr<IkResult> IkSolver::Solve(const Eigen::Isometry3d& target, const JointVector& seed_q,
                                   const IkOptions& options) const {
  if (!target.matrix().allFinite()) return InvalidArgumentError("IK target pose is not finite");
  if (!seed_q.allFinite()) return InvalidArgumentError("IK seed is not finite");
  const JointVector lo = model_->lower_limits();
  const JointVector hi = model_->upper_limits();
  // Random restarts sample one turn around zero: it covers every pose and keeps
  // solutions away from the +-2 pi ends of the wide joints.
  JointVector sample_lo, sample_hi;
  for (int i = 0; i < kArmDof; ++i) {
    sample_lo[i] = std::max(lo[i], -M_PI);
    sample_hi[i] = std::min(hi[i], M_PI);
  }
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);

  IkResult best;
  double best_distance = std::numeric_limits<double>::infinity();
  int found = 0;
  double closest_pos = std::numeric_limits<double>::infinity(), closest_rot = 0;
  int iterations = 0;
  for (int attempt = 0; attempt < options.max_attempts; ++attempt) {
    JointVector q = seed_q;
    if (attempt > 0) {
      for (int i = 0; i < kArmDof; ++i) q[i] = sample_lo[i] + unit(rng) * (sample_hi[i] - sample_lo[i]);
    }
    EnforceLimits(lo, hi, &q);
    double pos_err = 0, rot_err = 0;
    const bool ok = Descend(target, &q, &pos_err, &rot_err, &iterations, options);
    if (pos_err < closest_pos) {
      closest_pos = pos_err;
      closest_rot = rot_err;
    }
    if (!ok) continue;
    ++found;
    const double distance = (q - seed_q).squaredNorm();
    if (distance < best_distance) {
      best_distance = distance;
      best.q = q;
      best.position_error_m = pos_err;
      best.orientation_error_rad = rot_err;
    }
    if (found >= options.solutions_to_compare) {
      best.attempts = attempt + 1;
      best.iterations = iterations;
      return best;
    }
  }
  if (found > 0) {
    best.attempts = options.max_attempts;
    best.iterations = iterations;
    return best;
  }
  std::ostringstream m;
  m << "no IK solution within joint limits after " << options.max_attempts
    << " attempts (closest: " << closest_pos * 1000.0 << " mm, " << closest_rot * 180.0 / M_PI << " deg)";
  return NotFoundError(m.str());
}

}  // namespace behact
