#include "sim/sim_core.h"

#include "services/common/config.h"

#include <algorithm>
#include <cmath>

#include "sim/scene.h"

namespace behact::sim {
namespace {

// Cubic Hermite basis and its first two derivatives at s in [0, 1].
void Hermite(double s, double b[4], double d1[4], double d2[4]) {
  const double s2 = s * s, s3 = s2 * s;
  b[0] = 2 * s3 - 3 * s2 + 1;
  b[1] = s3 - 2 * s2 + s;
  b[2] = -2 * s3 + 3 * s2;
  b[3] = s3 - s2;
  d1[0] = 6 * s2 - 6 * s;
  d1[1] = 3 * s2 - 4 * s + 1;
  d1[2] = -6 * s2 + 6 * s;
  d1[3] = 3 * s2 - 2 * s;
  d2[0] = 12 * s - 6;
  d2[1] = 6 * s - 4;
  d2[2] = -12 * s + 6;
  d2[3] = 6 * s - 2;
}

}  // namespace

SimCore::SimCore(CellConfig cell, ArmModel model, std::vector<TaskVariation> variations, SimCoreOptions options)
    : cell_(std::move(cell)),
      model_(std::move(model)),
      variations_(std::move(variations)),
      options_(options),
      expert_(cell_, options.expert) {
  for (const auto& c : cell_.cameras) renderers_.emplace_back(c);
}

StatusOr<std::unique_ptr<SimCore>> SimCore::Create(const CellConfig& cell, std::vector<TaskVariation> variations,
                                                   SimCoreOptions options) {
  BEHACT_ASSIGN_OR_RETURN(ArmModel model,
                          ArmModel::FromUrdfFile(ResolveProjectPath(cell.urdf_path), cell.base_link, cell.tool_link));
  std::unique_ptr<SimCore> core(new SimCore(cell, std::move(model), std::move(variations), options));
  // Home: tool down above the workspace, elbow up, from a fixed seed (deterministic).
  Eigen::Isometry3d home = Eigen::Isometry3d::Identity();
  home.linear() = Expert::ToolDown(0.0);
  home.translation() = options.home_tool_position_m;
  IkOptions ik;
  ik.solutions_to_compare = 8;
  JointVector seed;
  seed << M_PI / 2, -1.3, 1.7, -1.97, -M_PI / 2, 0.0;
  BEHACT_ASSIGN_OR_RETURN(IkResult r, IkSolver(&core->model_, ik).Solve(home, seed));
  core->home_q_ = r.q;
  BEHACT_ASSIGN_OR_RETURN(core->arm_, ArmDynamics::Create(core->model_, options.dynamics));
  BEHACT_RETURN_IF_ERROR(core->arm_->Reset(core->home_q_));
  core->traj_t_ = {core->arm_->time_s()};
  core->traj_q_ = {core->home_q_};
  core->traj_v_ = {JointVector::Zero()};
  return core;
}

StatusOr<TaskVariation> SimCore::ResetScene(const std::string& id, uint64_t seed, int distractors) {
  const TaskVariation* v = nullptr;
  for (const auto& t : variations_) {
    if (t.id == id) v = &t;
  }
  if (!v) return NotFoundError("unknown variation '" + id + "'");
  BEHACT_ASSIGN_OR_RETURN(World w, BuildScene(*v, seed, std::max(0, distractors)));
  std::lock_guard<std::mutex> lock(mu_);
  world_ = std::move(w);
  variation_ = *v;
  seed_ = seed;
  BEHACT_RETURN_IF_ERROR(arm_->Reset(home_q_));
  traj_t_ = {arm_->time_s()};
  traj_q_ = {home_q_};
  traj_v_ = {JointVector::Zero()};
  world_.Update(model_.ForwardKinematics(home_q_));
  ++scene_version_;
  return *v;
}

TaskVariation SimCore::current_variation() const {
  std::lock_guard<std::mutex> lock(mu_);
  return variation_;
}

uint64_t SimCore::seed() const {
  std::lock_guard<std::mutex> lock(mu_);
  return seed_;
}

void SimCore::SetpointAt(double t, JointSetpoint* sp) const {
  const size_t n = traj_t_.size();
  if (n == 1 || t >= traj_t_.back()) {
    *sp = JointSetpoint{traj_q_.back(), JointVector::Zero(), JointVector::Zero()};
    return;
  }
  if (t <= traj_t_.front()) {
    *sp = JointSetpoint{traj_q_.front(), traj_v_.front(), JointVector::Zero()};
    return;
  }
  const size_t i = std::upper_bound(traj_t_.begin(), traj_t_.end(), t) - traj_t_.begin() - 1;
  const double h = traj_t_[i + 1] - traj_t_[i];
  double b[4], d1[4], d2[4];
  Hermite((t - traj_t_[i]) / h, b, d1, d2);
  const JointVector &p0 = traj_q_[i], &p1 = traj_q_[i + 1];
  const JointVector m0 = traj_v_[i] * h, m1 = traj_v_[i + 1] * h;
  sp->q = b[0] * p0 + b[1] * m0 + b[2] * p1 + b[3] * m1;
  sp->qd = (d1[0] * p0 + d1[1] * m0 + d1[2] * p1 + d1[3] * m1) / h;
  sp->qdd = (d2[0] * p0 + d2[1] * m0 + d2[2] * p1 + d2[3] * m1) / (h * h);
}

Status SimCore::SetTrajectory(const JointTrajectory& tr) {
  for (size_t i = 0; i < tr.positions.size(); ++i) {
    if (!tr.positions[i].allFinite())
      return InvalidArgumentError("trajectory point " + std::to_string(i) + " is not finite");
    if (!std::isfinite(tr.time_from_start_s[i]) || tr.time_from_start_s[i] < 0 ||
        (i > 0 && tr.time_from_start_s[i] <= tr.time_from_start_s[i - 1])) {
      return InvalidArgumentError("trajectory times must be finite and increasing");
    }
  }
  if (tr.time_from_start_s.size() != tr.positions.size()) return InvalidArgumentError("trajectory sizes differ");
  std::lock_guard<std::mutex> lock(mu_);
  const double now = arm_->time_s();
  if (tr.positions.empty()) {
    traj_t_ = {now};
    traj_q_ = {arm_->q()};
    traj_v_ = {JointVector::Zero()};
    return Status::Ok();
  }
  JointSetpoint cur;
  SetpointAt(now, &cur);
  std::vector<double> t = {now};
  std::vector<JointVector> q = {cur.q};
  for (size_t i = 0; i < tr.positions.size(); ++i) {
    if (tr.time_from_start_s[i] < 1e-6) {
      q[0] = tr.positions[i];  // a point at t = 0 restates the start
      continue;
    }
    t.push_back(now + tr.time_from_start_s[i]);
    q.push_back(tr.positions[i]);
  }
  std::vector<JointVector> v(q.size(), JointVector::Zero());
  const bool given = tr.velocities.size() == tr.positions.size() && t.size() == tr.positions.size() + 1;
  v[0] = cur.qd;
  for (size_t i = 1; i + 1 < q.size(); ++i) {
    v[i] = given && tr.velocities[i - 1].allFinite() ? tr.velocities[i - 1]
                                                     : (q[i + 1] - q[i - 1]) / (t[i + 1] - t[i - 1]);
  }
  traj_t_ = std::move(t);
  traj_q_ = std::move(q);
  traj_v_ = std::move(v);
  return Status::Ok();
}

void SimCore::SetSuction(bool on) {
  std::lock_guard<std::mutex> lock(mu_);
  if (on == world_.suction_on()) return;
  world_.SetSuction(on, model_.ForwardKinematics(arm_->q()));
  ++scene_version_;
}

Status SimCore::StepLocked() {
  JointSetpoint sp;
  SetpointAt(arm_->time_s() + arm_->step_s(), &sp);
  arm_->SetSetpoint(sp);
  BEHACT_RETURN_IF_ERROR(arm_->Step());
  world_.Update(model_.ForwardKinematics(arm_->q()));
  return Status::Ok();
}

Status SimCore::Step() {
  std::lock_guard<std::mutex> lock(mu_);
  return StepLocked();
}

bool SimCore::MovingLocked() const {
  if (arm_->time_s() < traj_t_.back()) return true;
  return arm_->qd().cwiseAbs().maxCoeff() > 0.01 || (arm_->q() - traj_q_.back()).cwiseAbs().maxCoeff() > 1e-3;
}

Status SimCore::RunUntilSettled(double max_s) {
  std::lock_guard<std::mutex> lock(mu_);
  const double t_end = arm_->time_s() + max_s;
  while (MovingLocked() && arm_->time_s() < t_end) BEHACT_RETURN_IF_ERROR(StepLocked());
  return Status::Ok();
}

ArmSnapshot SimCore::Snapshot() const {
  std::lock_guard<std::mutex> lock(mu_);
  ArmSnapshot s;
  s.sim_time_s = arm_->time_s();
  s.q = arm_->q();
  s.qd = arm_->qd();
  s.effort = arm_->effort();
  s.T_world_tool = model_.ForwardKinematics(s.q);
  s.suction_on = world_.suction_on();
  s.holding = world_.held_index() >= 0;
  s.held_object = world_.held_name();
  s.moving = MovingLocked();
  s.scene_version = scene_version_;
  return s;
}

World SimCore::world() const {
  std::lock_guard<std::mutex> lock(mu_);
  return world_;
}

StatusOr<RgbdFrame> SimCore::Render(int index, int64_t stamp_ns, uint64_t noise_seed) const {
  if (index < 0 || index >= static_cast<int>(renderers_.size()))
    return InvalidArgumentError("no camera " + std::to_string(index));
  std::vector<Primitive> prims;
  {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<Eigen::Isometry3d> poses;
    model_.LinkPoses(arm_->q(), &poses);
    prims = ScenePrimitives(world_, &model_, poses);
  }
  RgbdFrame f;
  renderers_[index].Render(prims, noise_seed, &f);
  f.stamp_ns = stamp_ns;
  return f;
}

SuccessResult SimCore::CheckSuccess() const {
  std::lock_guard<std::mutex> lock(mu_);
  return sim::CheckSuccess(variation_, world_);
}

StatusOr<ExpertKeyframe> SimCore::ExpertAction(const std::string& behavior) const {
  std::lock_guard<std::mutex> lock(mu_);
  if (variation_.id.empty()) return FailedPreconditionError("no scene: call ResetScene first");
  return expert_.Keyframe(variation_, world_, model_.ForwardKinematics(arm_->q()), behavior);
}

Status SimCore::ExecuteInProcess(const Eigen::Isometry3d& target, bool suction_on) {
  const ArmSnapshot s = Snapshot();
  IkOptions opt;
  opt.solutions_to_compare = 4;
  BEHACT_ASSIGN_OR_RETURN(IkResult r, IkSolver(&model_, opt).Solve(target, s.q));
  const double dq = (r.q - s.q).cwiseAbs().maxCoeff();
  const double duration = std::max(0.5, 1.5 * dq / 1.0);
  JointTrajectory tr;
  tr.positions = {r.q};
  tr.time_from_start_s = {duration};
  BEHACT_RETURN_IF_ERROR(SetTrajectory(tr));
  BEHACT_RETURN_IF_ERROR(RunUntilSettled(duration + 3.0));
  SetSuction(suction_on);
  return Status::Ok();
}

}  // namespace behact::sim
