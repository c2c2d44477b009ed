#include "robot_bridge/motion_planner.h"

#include <chrono>
#include <cmath>
#include <exception>
#include <mutex>

#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/est/BiEST.h>
#include <ompl/geometric/planners/est/EST.h>
#include <ompl/geometric/planners/kpiece/BKPIECE1.h>
#include <ompl/geometric/planners/kpiece/KPIECE1.h>
#include <ompl/geometric/planners/kpiece/LBKPIECE1.h>
#include <ompl/geometric/planners/prm/LazyPRM.h>
#include <ompl/geometric/planners/prm/PRM.h>
#include <ompl/geometric/planners/prm/PRMstar.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/geometric/planners/sbl/SBL.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

namespace behact::bridge {
namespace {

namespace ob = ompl::base;
namespace og = ompl::geometric;

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

ob::PlannerPtr MakePlanner(const std::string& name, const ob::SpaceInformationPtr& si) {
  if (name == "RRTConnect") return std::make_shared<og::RRTConnect>(si);
  if (name == "RRT") return std::make_shared<og::RRT>(si);
  if (name == "RRTstar") return std::make_shared<og::RRTstar>(si);
  if (name == "PRM") return std::make_shared<og::PRM>(si);
  if (name == "PRMstar") return std::make_shared<og::PRMstar>(si);
  if (name == "LazyPRM") return std::make_shared<og::LazyPRM>(si);
  if (name == "KPIECE1") return std::make_shared<og::KPIECE1>(si);
  if (name == "BKPIECE1") return std::make_shared<og::BKPIECE1>(si);
  if (name == "LBKPIECE1") return std::make_shared<og::LBKPIECE1>(si);
  if (name == "EST") return std::make_shared<og::EST>(si);
  if (name == "BiEST") return std::make_shared<og::BiEST>(si);
  if (name == "SBL") return std::make_shared<og::SBL>(si);
  return nullptr;
}

void InitOmplOnce(uint64_t seed) {
  static std::once_flag once;
  std::call_once(once, [seed] {
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
    if (seed != 0) ompl::RNG::setSeed(static_cast<std::uint_fast32_t>(seed));
  });
}

}  // namespace

MotionPlanner::MotionPlanner(const CollisionChecker* checker, PlannerOptions options)
    : checker_(checker), options_(std::move(options)) {
  InitOmplOnce(options_.seed);
}

const std::vector<std::string>& MotionPlanner::KnownPlanners() {
  static const std::vector<std::string>* names =
      new std::vector<std::string>{"RRTConnect", "RRT",      "RRTstar",   "PRM", "PRMstar", "LazyPRM",
                                   "KPIECE1",    "BKPIECE1", "LBKPIECE1", "EST", "BiEST",   "SBL"};
  return *names;
}

bool MotionPlanner::IsKnownPlanner(const std::string& name) {
  for (const std::string& n : KnownPlanners()) {
    if (n == name) return true;
  }
  return false;
}

namespace {

// The straight joint-space motion, used when it is collision-free.
PlanResult DirectPath(const JointVector& start, const JointVector& goal, std::chrono::steady_clock::time_point t0) {
  PlanResult r;
  r.waypoints = {start, goal};
  r.direct = true;
  r.planner = "direct";
  r.planning_ms = MsSince(t0);
  return r;
}

}  // namespace

StatusOr<PlanResult> MotionPlanner::Plan(const JointVector& start, const JointVector& goal, const std::string& planner,
                                         double time_limit_s, std::function<bool()> cancelled) const {
  const std::string name = planner.empty() ? options_.planner : planner;
  if (!IsKnownPlanner(name)) return InvalidArgumentError("unknown OMPL planner '" + name + "'");
  const auto t0 = std::chrono::steady_clock::now();
  std::string reason;
  if (!checker_->IsValid(goal, &reason)) return FailedPreconditionError("goal state is in collision: " + reason);
  if (!checker_->IsValid(start, &reason)) {
    // The arm may sit just inside a safety margin (a tracking error after touching down):
    // leaving along the straight motion is allowed when every later state is free.
    const double span = (goal - start).cwiseAbs().maxCoeff();
    const double step = std::min(1.0, options_.check_resolution_rad / std::max(span, 1e-9));
    if (step < 1.0 && checker_->IsSegmentValid(start + step * (goal - start), goal, options_.check_resolution_rad)) {
      return DirectPath(start, goal, t0);
    }
    return FailedPreconditionError("start state is in collision: " + reason);
  }
  if (options_.direct_first && checker_->IsSegmentValid(start, goal, options_.check_resolution_rad)) {
    return DirectPath(start, goal, t0);
  }
  return PlanWithOmpl(start, goal, name, time_limit_s, std::move(cancelled));
}

StatusOr<PlanResult> MotionPlanner::PlanWithOmpl(const JointVector& start, const JointVector& goal,
                                                 const std::string& planner, double time_limit_s,
                                                 std::function<bool()> cancelled) const {
  const std::string name = planner.empty() ? options_.planner : planner;
  if (!IsKnownPlanner(name)) return InvalidArgumentError("unknown OMPL planner '" + name + "'");
  const auto t0 = std::chrono::steady_clock::now();
  std::string reason;
  if (!checker_->IsValid(start, &reason)) return FailedPreconditionError("start state is in collision: " + reason);
  if (!checker_->IsValid(goal, &reason)) return FailedPreconditionError("goal state is in collision: " + reason);
  const double time_s =
      time_limit_s > 0.0 ? std::min(time_limit_s, options_.planning_time_s) : options_.planning_time_s;
  StatusOr<PlanResult> r = SolveInWindow(start, goal, name, options_.window_rad, 0.5 * time_s, cancelled);
  if (!r.ok() && r.status().code() == StatusCode::kFailedPrecondition) {
    const double left_s = time_s - MsSince(t0) / 1000.0;
    if (left_s > 0.0) r = SolveInWindow(start, goal, name, 3.0 * options_.window_rad, left_s, cancelled);
  }
  if (r.ok()) r->planning_ms = MsSince(t0);
  return r;
}

StatusOr<PlanResult> MotionPlanner::SolveInWindow(const JointVector& start, const JointVector& goal,
                                                  const std::string& name, double window_rad, double time_s,
                                                  const std::function<bool()>& cancelled) const {
  try {
    auto space = std::make_shared<ob::RealVectorStateSpace>(kArmDof);
    ob::RealVectorBounds bounds(kArmDof);
    const JointVector lo = checker_->model().lower_limits(), hi = checker_->model().upper_limits();
    for (int i = 0; i < kArmDof; ++i) {
      bounds.setLow(i, std::max(lo[i], std::min(start[i], goal[i]) - window_rad));
      bounds.setHigh(i, std::min(hi[i], std::max(start[i], goal[i]) + window_rad));
    }
    space->setBounds(bounds);
    og::SimpleSetup ss(space);
    const CollisionChecker* checker = checker_;
    ss.setStateValidityChecker([checker](const ob::State* s) {
      const double* v = s->as<ob::RealVectorStateSpace::StateType>()->values;
      return checker->IsValid(Eigen::Map<const JointVector>(v));
    });
    ss.getSpaceInformation()->setStateValidityCheckingResolution(options_.check_resolution_rad /
                                                                 space->getMaximumExtent());
    ob::ScopedState<ob::RealVectorStateSpace> s(space), g(space);
    for (int i = 0; i < kArmDof; ++i) {
      s[i] = start[i];
      g[i] = goal[i];
    }
    ss.setStartAndGoalStates(s, g);
    ss.setPlanner(MakePlanner(name, ss.getSpaceInformation()));
    ss.setup();
    ob::PlannerTerminationCondition ptc = ob::timedPlannerTerminationCondition(time_s);
    if (cancelled) ptc = ob::plannerOrTerminationCondition(ptc, ob::PlannerTerminationCondition(cancelled));
    const ob::PlannerStatus status = ss.solve(ptc);
    if (cancelled && cancelled()) return CancelledError("planning was cancelled");
    if (status != ob::PlannerStatus::EXACT_SOLUTION) {
      return FailedPreconditionError("no collision-free path found by " + name + " within " + std::to_string(time_s) +
                                     " s (" + status.asString() + ")");
    }
    ss.simplifySolution(options_.simplify_time_s);
    const og::PathGeometric& path = ss.getSolutionPath();
    PlanResult r;
    r.planner = name;
    for (size_t k = 0; k < path.getStateCount(); ++k) {
      const double* v = path.getState(k)->as<ob::RealVectorStateSpace::StateType>()->values;
      r.waypoints.push_back(Eigen::Map<const JointVector>(v));
    }
    // The path must start and end exactly at the requested states.
    if (r.waypoints.empty()) return InternalError("OMPL returned an empty path");
    r.waypoints.front() = start;
    r.waypoints.back() = goal;
    return r;
  } catch (const std::exception& e) {
    return InternalError(std::string("OMPL failed: ") + e.what());
  }
}

}  // namespace behact::bridge
