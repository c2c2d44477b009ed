#include "robot_bridge/arm_executor.h"

#include <cmath>
#include <random>
#include <sstream>

#include "services/common/log.h"

namespace behact::bridge {
namespace {

using Clock = std::chrono::steady_clock;

double MsBetween(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

std::string Fmt(double v, int precision = 3) {
  std::ostringstream s;
  s.precision(precision);
  s << v;
  return s.str();
}

}  // namespace

ArmExecutor::ArmExecutor(const CellConfig& cell, const ArmModel* model, CollisionOptions collision, ArmClient* arm,
                         ExecutorOptions options)
    : cell_(cell),
      grid_(cell.grid()),
      binner_(cell.rotation_binner()),
      model_(model),
      arm_(arm),
      options_(std::move(options)),
      checker_(model, std::move(collision)),
      planner_(&checker_, options_.planner),
      ik_(model) {
  watchdog_ = std::thread([this] { WatchdogLoop(); });
}

ArmExecutor::~ArmExecutor() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    shutting_down_ = true;
  }
  watchdog_cv_.notify_all();
  watchdog_.join();
}

TimingLimits ArmExecutor::Limits(double speed_scale) const {
  TimingLimits limits;
  for (int j = 0; j < kArmDof; ++j) {
    limits.max_velocity_rad_s[j] = model_->joints()[j].velocity_limit_rad_s * options_.velocity_fraction * speed_scale;
    limits.max_acceleration_rad_s2[j] = options_.max_acceleration_rad_s2 * speed_scale;
  }
  return limits;
}

StatusOr<Eigen::Isometry3d> ArmExecutor::ResolveTarget(const ExecuteCommand& c) const {
  if (!std::isfinite(c.speed_scale) || c.speed_scale < 0.0 || c.speed_scale > 1.0) {
    return InvalidArgumentError("speed_scale must be in (0, 1] (0 means 1), got " + Fmt(c.speed_scale));
  }
  if (!c.planner.empty() && !MotionPlanner::IsKnownPlanner(c.planner)) {
    std::string names;
    for (const std::string& n : MotionPlanner::KnownPlanners()) names += (names.empty() ? "" : ", ") + n;
    return InvalidArgumentError("unknown planner '" + c.planner + "' (known: " + names + ")");
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (c.action) {
    const Eigen::Vector3i& v = c.action->voxel;
    if (!grid_.IsValidIndex(v)) {
      std::ostringstream m;
      m << "voxel (" << v.x() << ", " << v.y() << ", " << v.z() << ") is outside the " << grid_.dims().x() << "x"
        << grid_.dims().y() << "x" << grid_.dims().z() << " grid";
      return InvalidArgumentError(m.str());
    }
    const Eigen::Vector3i& b = c.action->rotation_bins;
    if (!binner_.AreValidBins(b)) {
      std::ostringstream m;
      m << "rotation bins (" << b.x() << ", " << b.y() << ", " << b.z() << ") are outside [0, "
        << binner_.bins_per_axis() << ")";
      return InvalidArgumentError(m.str());
    }
    BEHACT_ASSIGN_OR_RETURN(const Eigen::Vector3d center, grid_.IndexToCenter(v));
    BEHACT_ASSIGN_OR_RETURN(const Eigen::Quaterniond q, binner_.BinsToQuaternion(b));
    T.linear() = q.toRotationMatrix();
    T.translation() = center;
    return T;
  }
  if (!c.tool_pose) return InvalidArgumentError("the command has no target (an action or a tool pose)");
  T = *c.tool_pose;
  if (!T.matrix().allFinite()) return InvalidArgumentError("the tool pose is not finite");
  const Eigen::Matrix3d R = T.linear();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6) {
    return InvalidArgumentError("the tool pose's rotation is not orthonormal");
  }
  if (!cell_.bounds.Contains(T.translation())) {
    const Eigen::Vector3d p = T.translation(), lo = cell_.bounds.min_m, hi = cell_.bounds.max_m;
    std::ostringstream m;
    m << "target (" << p.x() << ", " << p.y() << ", " << p.z() << ") m is outside the workspace x[" << lo.x() << ", "
      << hi.x() << "] y[" << lo.y() << ", " << hi.y() << "] z[" << lo.z() << ", " << hi.z() << "]";
    return FailedPreconditionError(m.str());
  }
  return T;
}

StatusOr<JointVector> ArmExecutor::SolveGoal(const Eigen::Isometry3d& target, const JointVector& seed) const {
  IkOptions o = ik_.options();
  o.solutions_to_compare = std::max(1, options_.ik_solutions);
  StatusOr<IkResult> nearest = ik_.Solve(target, seed, o);
  if (!nearest.ok()) return FailedPreconditionError("target is unreachable: " + nearest.status().message());
  std::string collision_reason;
  if (checker_.IsValid(nearest->q, &collision_reason)) return nearest->q;
  // The solution nearest the current joints collides (e.g. elbow down into the table):
  // look for other branches from spread seeds and keep the collision-free one nearest
  // the current joints. Deterministic: the seeds come from a fixed-seed generator.
  std::mt19937_64 rng(o.seed);
  const JointVector lo = model_->lower_limits(), hi = model_->upper_limits();
  std::optional<JointVector> best;
  int found = 0;
  o.solutions_to_compare = 1;
  o.max_attempts = 3;
  for (int k = 0; k < 24 && found < 3; ++k) {
    JointVector s;
    for (int j = 0; j < kArmDof; ++j) {
      s[j] =
          std::uniform_real_distribution<double>(std::max(lo[j], seed[j] - M_PI), std::min(hi[j], seed[j] + M_PI))(rng);
    }
    o.seed = rng();
    StatusOr<IkResult> r = ik_.Solve(target, s, o);
    if (!r.ok() || !checker_.IsValid(r->q)) continue;
    ++found;
    if (!best || (r->q - seed).squaredNorm() < (*best - seed).squaredNorm()) best = r->q;
  }
  if (best) return *best;
  return FailedPreconditionError("target is colliding: " + collision_reason);
}

Status ArmExecutor::StoppedOrCancelled(uint64_t generation, const CallControl& call) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stop_generation_ != generation) return AbortedError("stopped by a Stop call");
    if (!motion_fault_.ok()) return motion_fault_;
  }
  if (call.cancelled && call.cancelled()) return CancelledError("the call was cancelled");
  if (Clock::now() >= call.deadline) return DeadlineExceededError("the call's deadline passed");
  return Status::Ok();
}

StatusOr<ExecuteOutcome> ArmExecutor::Execute(const ExecuteCommand& command, const CallControl& call) {
  const auto t0 = Clock::now();
  BEHACT_ASSIGN_OR_RETURN(const Eigen::Isometry3d target, ResolveTarget(command));
  const bool suction_on = command.action ? command.action->suction_on : command.suction_on;
  const double scale = command.speed_scale > 0.0 ? command.speed_scale : 1.0;

  uint64_t generation;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (busy_) return AbortedError("another Execute is in progress on this arm");
    busy_ = true;
    generation = stop_generation_;
    motion_fault_ = Status::Ok();
  }
  struct Release {
    ArmExecutor* self;
    ~Release() {
      std::lock_guard<std::mutex> lock(self->mu_);
      self->busy_ = false;
      self->motion_active_ = false;
    }
  } release{this};

  const ArmSnapshot snap = arm_->Snapshot();
  if (!snap.has_joint_state) return UnavailableError("no joint states from the arm yet");
  const double age_s = std::chrono::duration<double>(Clock::now() - snap.joint_received).count();
  if (age_s > options_.joint_state_timeout_s) {
    return UnavailableError("arm stopped publishing joint states (last one " + Fmt(age_s * 1000.0) + " ms ago)");
  }
  const JointVector start = snap.position_rad;

  ExecuteOutcome out;
  out.target_pose = target;
  const auto t_ik = Clock::now();
  BEHACT_ASSIGN_OR_RETURN(const JointVector goal, SolveGoal(target, start));
  out.ik_ms = MsBetween(t_ik, Clock::now());

  const double remaining_s = std::chrono::duration<double>(call.deadline - Clock::now()).count();
  const auto cancelled = [this, generation, &call] {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stop_generation_ != generation) return true;
    }
    return (call.cancelled && call.cancelled()) || Clock::now() >= call.deadline;
  };
  StatusOr<PlanResult> plan = planner_.Plan(start, goal, command.planner, std::max(1e-3, remaining_s), cancelled);
  if (!plan.ok()) {
    if (plan.status().code() == StatusCode::kCancelled) {
      Status s = StoppedOrCancelled(generation, call);
      return s.ok() ? plan.status() : s;
    }
    return plan.status();
  }
  out.planning_ms = plan->planning_ms;
  out.planner = plan->planner;
  out.waypoints = static_cast<int>(plan->waypoints.size());

  BEHACT_ASSIGN_OR_RETURN(const JointTrajectory traj,
                          TimeParameterize(plan->waypoints, Limits(scale), options_.sample_period_s));
  out.duration_s = traj.duration_s();
  if (call.deadline != Clock::time_point::max()) {
    const double left_s = std::chrono::duration<double>(call.deadline - Clock::now()).count();
    if (left_s < traj.duration_s()) {
      return DeadlineExceededError("the motion takes " + Fmt(traj.duration_s()) + " s, more than the " + Fmt(left_s) +
                                   " s left before the call's deadline; nothing moved");
    }
  }
  BEHACT_RETURN_IF_ERROR(StoppedOrCancelled(generation, call));

  const auto t_motion = Clock::now();
  {
    std::lock_guard<std::mutex> lock(mu_);
    motion_active_ = true;
  }
  watchdog_cv_.notify_all();
  if (Status s = arm_->SendTrajectory(traj); !s.ok()) return s;
  log::Info("bridge.motion", {{"planner", out.planner},
                              {"waypoints", out.waypoints},
                              {"duration_s", traj.duration_s()},
                              {"planning_ms", out.planning_ms}});
  BEHACT_RETURN_IF_ERROR(WaitForArrival(goal, traj.duration_s(), generation, call));
  {
    std::lock_guard<std::mutex> lock(mu_);
    motion_active_ = false;
  }
  out.motion_ms = MsBetween(t_motion, Clock::now());

  BEHACT_RETURN_IF_ERROR(WaitForSuction(suction_on, generation, call, &out.holding));
  out.suction_on = suction_on;

  const ArmSnapshot end = arm_->Snapshot();
  out.reached_pose = model_->ForwardKinematics(end.position_rad);
  PoseError(target, out.reached_pose, &out.position_error_m, &out.orientation_error_rad);
  out.total_ms = MsBetween(t0, Clock::now());
  return out;
}

Status ArmExecutor::WaitForArrival(const JointVector& goal, double duration_s, uint64_t generation,
                                   const CallControl& call) {
  const auto sent = Clock::now();
  const auto give_up = sent + std::chrono::duration_cast<Clock::duration>(
                                  std::chrono::duration<double>(duration_s + options_.settle_timeout_s));
  uint64_t version = 0;
  for (;;) {
    if (Status s = StoppedOrCancelled(generation, call); !s.ok()) {
      if (s.code() == StatusCode::kCancelled || s.code() == StatusCode::kDeadlineExceeded) {
        (void)arm_->SendStop();  // the caller gave up: do not leave the arm moving
        s = Status(s.code(), s.message() + " during the motion; the arm was stopped");
      }
      return s;
    }
    const ArmSnapshot snap = arm_->Snapshot();
    version = snap.version;
    const double err = (snap.position_rad - goal).cwiseAbs().maxCoeff();
    if (snap.joint_received > sent && err <= options_.goal_tolerance_rad &&
        snap.velocity_rad_s.cwiseAbs().maxCoeff() <= options_.settle_velocity_rad_s) {
      return Status::Ok();
    }
    const auto now = Clock::now();
    if (now >= give_up) {
      (void)arm_->SendStop();
      return AbortedError("goal tolerance violated: the arm is " + Fmt(err) + " rad from the goal " +
                          Fmt(std::chrono::duration<double>(now - sent).count()) + " s after the trajectory was sent");
    }
    arm_->WaitForUpdate(version, std::min({now + std::chrono::milliseconds(20), give_up, call.deadline}));
  }
}

Status ArmExecutor::WaitForSuction(bool on, uint64_t generation, const CallControl& call, bool* holding) {
  const auto sent = Clock::now();
  BEHACT_RETURN_IF_ERROR(arm_->SendSuction(on));
  const auto give_up =
      sent + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options_.suction_timeout_s));
  Clock::time_point confirmed{};
  for (;;) {
    BEHACT_RETURN_IF_ERROR(StoppedOrCancelled(generation, call));
    const ArmSnapshot snap = arm_->Snapshot();
    const auto now = Clock::now();
    if (snap.has_suction_state && snap.suction_received > sent && snap.suction_on == on) {
      if (confirmed == Clock::time_point{}) confirmed = now;
      // Off, or on and sealed: done. On but not holding: give the cup a moment to seal.
      if (!on || snap.holding || now - confirmed >= std::chrono::duration<double>(options_.hold_wait_s)) {
        *holding = snap.holding;
        return Status::Ok();
      }
    } else if (now >= give_up) {
      return UnavailableError(std::string("the suction state did not confirm '") + (on ? "on" : "off") + "' within " +
                              Fmt(options_.suction_timeout_s) + " s");
    }
    arm_->WaitForUpdate(snap.version, std::min({now + std::chrono::milliseconds(20), call.deadline}));
  }
}

bool ArmExecutor::Stop() {
  bool was_moving;
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++stop_generation_;
    was_moving = busy_;
  }
  (void)arm_->SendStop();
  arm_->WakeWaiters();
  log::Info("bridge.stop", {{"was_moving", was_moving}});
  return was_moving;
}

void ArmExecutor::WatchdogLoop() {
  const auto period = std::chrono::milliseconds(10);
  std::unique_lock<std::mutex> lock(mu_);
  while (!shutting_down_) {
    watchdog_cv_.wait_for(lock, period, [this] { return shutting_down_; });
    if (shutting_down_ || !motion_active_ || !motion_fault_.ok()) continue;
    const ArmSnapshot snap = arm_->Snapshot();
    const double age_ms = MsBetween(snap.joint_received, Clock::now());
    if (age_ms <= options_.joint_state_timeout_s * 1000.0) continue;
    motion_fault_ = UnavailableError("arm stopped publishing joint states (none for " + Fmt(age_ms) +
                                     " ms); the motion was aborted and a stop commanded");
    lock.unlock();
    arm_->WakeWaiters();
    (void)arm_->SendStop();
    log::Warn("bridge.watchdog", {{"joint_state_age_ms", age_ms}});
    lock.lock();
  }
}

StatusOr<ObserveResult> ArmExecutor::Observe(int64_t min_stamp_ns, const CallControl& call) {
  const auto until =
      std::min(call.deadline, Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                 std::chrono::duration<double>(options_.observe_timeout_s)));
  const std::vector<std::string> cameras = arm_->camera_names();
  for (;;) {
    const ArmSnapshot snap = arm_->Snapshot();
    std::vector<RgbdFrame> frames = arm_->LatestFrames(min_stamp_ns);
    const bool fresh =
        snap.has_joint_state && MsBetween(snap.joint_received, Clock::now()) <= options_.joint_state_timeout_s * 1000.0;
    if (fresh && frames.size() == cameras.size()) {
      ObserveResult r;
      r.observation.suction_on = snap.has_suction_state && snap.suction_on;
      r.observation.joint_positions_rad.assign(snap.position_rad.data(), snap.position_rad.data() + kArmDof);
      r.observation.stamp_ns = snap.joint_stamp_ns;
      for (const RgbdFrame& f : frames) r.observation.stamp_ns = std::max(r.observation.stamp_ns, f.stamp_ns);
      r.observation.frames = std::move(frames);
      r.tool_pose = model_->ForwardKinematics(snap.position_rad);
      return r;
    }
    // A camera whose newest image was refused (unsupported encoding, sizes that disagree) fails
    // the call with that reason now: waiting would only end in a timeout that hides it.
    for (const std::string& c : cameras) {
      bool have = false;
      for (const RgbdFrame& f : frames) have |= f.camera_name == c;
      if (Status fault = arm_->CameraFault(c, min_stamp_ns); !have && !fault.ok()) return fault;
    }
    const auto now = Clock::now();
    if (now >= until || (call.cancelled && call.cancelled())) {
      if (!fresh) return UnavailableError("no recent joint states from the arm");
      std::string missing;
      for (const std::string& c : cameras) {
        bool have = false;
        for (const RgbdFrame& f : frames) have |= f.camera_name == c;
        if (!have) missing += (missing.empty() ? "'" : ", '") + c + "'";
      }
      return UnavailableError("no colour + depth frames newer than stamp " + std::to_string(min_stamp_ns) +
                              " from camera " + missing);
    }
    // Images are not counted in the version; poll at the camera's pace.
    arm_->WaitForUpdate(snap.version, std::min(now + std::chrono::milliseconds(10), until));
  }
}

}  // namespace behact::bridge
