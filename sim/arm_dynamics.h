#pragma once
/// Rigid-body dynamics of the arm in Simbody: one Pin mobiliser per revolute joint of the
/// ArmModel (masses, centres of mass and inertias from the URDF), gravity, joint stops at
/// the URDF limits (Force::MobilityLinearStop), and a joint controller: computed-torque
/// PD tracking (inverse dynamics feed-forward, which includes gravity compensation)
/// clamped to the URDF effort limits. Simbody stays behind this header.
///
/// Units: radians, rad/s, N m, seconds. Thread safety: none (SimCore serialises calls).

#include <memory>

#include "services/common/status.h"
#include "services/kinematics/arm_model.h"

namespace behact::sim {

struct ArmDynamicsOptions {
  double control_rate_hz = 1000.0;  ///< setpoint hold and integration interval
  double bandwidth_rad_s = 40.0;    ///< closed-loop natural frequency of the PD tracking
  double damping_ratio = 1.0;
  double accuracy = 1e-4;  ///< integrator accuracy
};

struct JointSetpoint {
  JointVector q = JointVector::Zero();
  JointVector qd = JointVector::Zero();
  JointVector qdd = JointVector::Zero();
};

class ArmDynamics {
 public:
  /// INTERNAL when Simbody rejects the model (the message carries Simbody's text).
  static StatusOr<std::unique_ptr<ArmDynamics>> Create(const ArmModel& model, ArmDynamicsOptions options = {});
  ~ArmDynamics();

  /// Puts the arm at `q` at rest (time is kept).
  Status Reset(const JointVector& q);
  /// The setpoint held until the next call.
  void SetSetpoint(const JointSetpoint& setpoint);
  /// Advances one control interval (1 / control_rate_hz). INTERNAL when the integrator fails.
  Status Step();

  double time_s() const;
  double step_s() const;
  JointVector q() const;
  JointVector qd() const;
  /// Joint torques the controller applied in the last evaluation, N m.
  JointVector effort() const;

 private:
  struct Impl;
  explicit ArmDynamics(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace behact::sim
