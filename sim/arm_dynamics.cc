#include "sim/arm_dynamics.h"

#include <algorithm>
#include <exception>
#include <vector>

#include <Simbody.h>

namespace behact::sim {
namespace {

SimTK::Transform ToTransform(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  SimTK::Mat33 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = R(r, c);
  return SimTK::Transform(SimTK::Rotation(m, true),
                          SimTK::Vec3(T.translation().x(), T.translation().y(), T.translation().z()));
}

// Computed-torque PD: tau = M (qdd* + kp e + kd e') + C - G, clamped to the effort limits.
class JointController : public SimTK::Force::Custom::Implementation {
 public:
  JointController(const SimTK::SimbodyMatterSubsystem& matter, const SimTK::Force::Gravity& gravity,
                  std::vector<SimTK::MobilizedBodyIndex> bodies, JointVector effort_limit, double kp, double kd,
                  const JointSetpoint* setpoint, JointVector* last_effort)
      : matter_(matter),
        gravity_(gravity),
        bodies_(std::move(bodies)),
        limit_(effort_limit),
        kp_(kp),
        kd_(kd),
        setpoint_(setpoint),
        last_effort_(last_effort) {}

  void calcForce(const SimTK::State& s, SimTK::Vector_<SimTK::SpatialVec>&, SimTK::Vector_<SimTK::Vec3>&,
                 SimTK::Vector& mobility_forces) const override {
    const int n = static_cast<int>(bodies_.size());
    SimTK::Vector udot(n);
    for (int i = 0; i < n; ++i) {
      const auto& b = matter_.getMobilizedBody(bodies_[i]);
      const double e = setpoint_->q[i] - b.getOneQ(s, SimTK::MobilizerQIndex(0));
      const double ed = setpoint_->qd[i] - b.getOneU(s, SimTK::MobilizerUIndex(0));
      udot[i] = setpoint_->qdd[i] + kp_ * e + kd_ * ed;
    }
    SimTK::Vector tau;
    matter_.calcResidualForceIgnoringConstraints(s, SimTK::Vector(n, 0.0), gravity_.getBodyForces(s), udot, tau);
    for (int i = 0; i < n; ++i) {
      const double t = std::clamp(tau[i], -limit_[i], limit_[i]);
      (*last_effort_)[i] = t;
      matter_.getMobilizedBody(bodies_[i]).applyOneMobilityForce(s, SimTK::MobilizerUIndex(0), t, mobility_forces);
    }
  }
  SimTK::Real calcPotentialEnergy(const SimTK::State&) const override { return 0; }

 private:
  const SimTK::SimbodyMatterSubsystem& matter_;
  const SimTK::Force::Gravity& gravity_;
  std::vector<SimTK::MobilizedBodyIndex> bodies_;
  JointVector limit_;
  double kp_, kd_;
  const JointSetpoint* setpoint_;  // owned by Impl
  JointVector* last_effort_;       // owned by Impl
};

}  // namespace

struct ArmDynamics::Impl {
  SimTK::MultibodySystem system;
  SimTK::SimbodyMatterSubsystem matter{system};
  SimTK::GeneralForceSubsystem forces{system};
  SimTK::Force::Gravity gravity{forces, matter, SimTK::UnitVec3(0, 0, -1), 9.81};
  std::vector<SimTK::MobilizedBodyIndex> bodies;
  std::unique_ptr<SimTK::RungeKuttaMersonIntegrator> integ;
  JointSetpoint setpoint;
  JointVector last_effort = JointVector::Zero();
  double dt = 1e-3;
};

ArmDynamics::ArmDynamics(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ArmDynamics::~ArmDynamics() = default;

StatusOr<std::unique_ptr<ArmDynamics>> ArmDynamics::Create(const ArmModel& model, ArmDynamicsOptions options) {
  if (!(options.control_rate_hz >= 100.0)) return InvalidArgumentError("control rate must be >= 100 Hz");
  try {
    auto impl = std::make_unique<Impl>();
    impl->dt = 1.0 / options.control_rate_hz;
    SimTK::MobilizedBody parent = impl->matter.Ground();
    JointVector effort;
    for (int i = 0; i < kArmDof; ++i) {
      const JointInfo& j = model.joints()[i];
      const LinkInfo& link = model.links()[i + 1];
      const double mass = std::max(link.mass_kg, 1e-3);
      SimTK::Mat33 I_com;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) I_com(r, c) = link.inertia_kgm2(r, c);
      const SimTK::Vec3 com(link.com_m.x(), link.com_m.y(), link.com_m.z());
      SimTK::Inertia I(I_com);
      if (I.getMoments().norm() < 1e-9) I = SimTK::Inertia(1e-5);
      const SimTK::Body::Rigid body(SimTK::MassProperties(mass, com, I.shiftFromMassCenter(com, mass)));
      // A Pin turns about z of its mobiliser frames; rotate z onto the URDF axis.
      Eigen::Isometry3d Ra = Eigen::Isometry3d::Identity();
      Ra.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), j.axis).toRotationMatrix();
      SimTK::MobilizedBody::Pin pin(parent, ToTransform(j.T_parent_joint * Ra), body, ToTransform(Ra));
      SimTK::Force::MobilityLinearStop(impl->forces, pin, SimTK::MobilizerQIndex(0), 2e4, 0.5, j.lower_rad,
                                       j.upper_rad);
      impl->bodies.push_back(pin.getMobilizedBodyIndex());
      effort[i] = j.effort_limit_nm;
      parent = pin;
    }
    const double w = options.bandwidth_rad_s;
    SimTK::Force::Custom(impl->forces,
                         new JointController(impl->matter, impl->gravity, impl->bodies, effort, w * w,
                                             2.0 * options.damping_ratio * w, &impl->setpoint, &impl->last_effort));
    impl->system.realizeTopology();
    impl->integ = std::make_unique<SimTK::RungeKuttaMersonIntegrator>(impl->system);
    impl->integ->setAccuracy(options.accuracy);
    impl->integ->setMaximumStepSize(impl->dt);
    impl->integ->setAllowInterpolation(false);
    impl->integ->setReturnEveryInternalStep(false);
    SimTK::State s = impl->system.getDefaultState();
    impl->integ->initialize(s);
    return std::unique_ptr<ArmDynamics>(new ArmDynamics(std::move(impl)));
  } catch (const std::exception& e) {
    return InternalError(std::string("simbody: ") + e.what());
  }
}

Status ArmDynamics::Reset(const JointVector& q) {
  try {
    SimTK::State s = impl_->system.getDefaultState();
    s.setTime(impl_->integ->getTime());
    for (int i = 0; i < kArmDof; ++i) {
      const auto& b = impl_->matter.getMobilizedBody(impl_->bodies[i]);
      b.setOneQ(s, SimTK::MobilizerQIndex(0), q[i]);
      b.setOneU(s, SimTK::MobilizerUIndex(0), 0.0);
    }
    impl_->setpoint = JointSetpoint{q, JointVector::Zero(), JointVector::Zero()};
    impl_->integ->initialize(s);
  } catch (const std::exception& e) {
    return InternalError(std::string("simbody reset: ") + e.what());
  }
  return Status::Ok();
}

void ArmDynamics::SetSetpoint(const JointSetpoint& sp) { impl_->setpoint = sp; }

Status ArmDynamics::Step() {
  try {
    const double t_next = impl_->integ->getTime() + impl_->dt;
    while (impl_->integ->getTime() < t_next - 1e-12) {
      const auto status = impl_->integ->stepTo(t_next);
      if (status == SimTK::Integrator::EndOfSimulation) return InternalError("simbody: end of simulation");
    }
  } catch (const std::exception& e) {
    return InternalError(std::string("simbody step: ") + e.what());
  }
  return Status::Ok();
}

double ArmDynamics::time_s() const { return impl_->integ->getTime(); }
double ArmDynamics::step_s() const { return impl_->dt; }

JointVector ArmDynamics::q() const {
  JointVector q;
  const SimTK::State& s = impl_->integ->getState();
  for (int i = 0; i < kArmDof; ++i)
    q[i] = impl_->matter.getMobilizedBody(impl_->bodies[i]).getOneQ(s, SimTK::MobilizerQIndex(0));
  return q;
}

JointVector ArmDynamics::qd() const {
  JointVector v;
  const SimTK::State& s = impl_->integ->getState();
  for (int i = 0; i < kArmDof; ++i)
    v[i] = impl_->matter.getMobilizedBody(impl_->bodies[i]).getOneU(s, SimTK::MobilizerUIndex(0));
  return v;
}

JointVector ArmDynamics::effort() const { return impl_->last_effort; }

}  // namespace behact::sim
