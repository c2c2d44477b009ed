// bench_bridge: the bridge's two quality bars, each against its baseline in the same run.
//  (a) command -> state round trip over DDS through DdsArmClient (a suction command
//      answered by an echoing fake arm in another process) vs `ddsperf ping`/`pong`;
//  (b) OMPL (RRTConnect) planning time for table-top motions between random reachable
//      top-down tool poses in the workspace.
// The last lines are the figures (`bench_bridge --help` lists the flags).
// Also printed: context switches per round trip (bridge process, echo arm, ddsperf ping).
#include <dirent.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "robot_bridge/collision_checker.h"
#include "robot_bridge/dds_arm_client.h"
#include "robot_bridge/motion_planner.h"
#include "robot_bridge/testing/fake_arm.h"
#include "robot_bridge/testing/round_trip.h"
#include "services/common/cell_config.h"
#include "services/common/child_process.h"
#include "services/common/cli.h"
#include "services/dds/participant.h"
#include "services/kinematics/ik_solver.h"

namespace {

using namespace behact;
using namespace behact::bridge;
using Clock = std::chrono::steady_clock;

using testing::Median;
using testing::Percentile;
using testing::SuctionRoundTrip;

// Times the threads of process `pid` were put on a CPU so far (the sum over /proc/PID/task/*/schedstat
// of the third field: run periods), or -1 when unreadable. The difference over a phase, per round
// trip, counts the context switches the round trip costs that process.
long long RunPeriods(pid_t pid) {
  const std::string dir = "/proc/" + std::to_string(pid) + "/task";
  std::unique_ptr<DIR, int (*)(DIR*)> d(opendir(dir.c_str()), closedir);
  if (!d) return -1;
  long long total = 0;
  while (const dirent* e = readdir(d.get())) {
    if (e->d_name[0] == '.') continue;
    FILE* f = std::fopen((dir + "/" + e->d_name + "/schedstat").c_str(), "r");
    if (!f) continue;
    unsigned long long on_cpu_ns = 0, wait_ns = 0, periods = 0;
    if (std::fscanf(f, "%llu %llu %llu", &on_cpu_ns, &wait_ns, &periods) == 3) total += static_cast<long long>(periods);
    std::fclose(f);
  }
  return total;
}

std::vector<std::string> JointNames() {
  return {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
          "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
}

// The echoing arm, run in a child process until its parent goes away.
int EchoArmMain(uint32_t domain) {
  prctl(PR_SET_PDEATHSIG, SIGTERM);
  testing::FakeArmOptions o;
  o.domain_id = domain;
  o.joint_names = JointNames();
  o.state_rate_hz = 0.0;
  o.echo = true;
  auto arm = testing::FakeArm::Create(o);
  if (!arm.ok()) {
    std::fprintf(stderr, "echo arm: %s\n", arm.status().ToString().c_str());
    return 1;
  }
  char c;
  while (read(STDIN_FILENO, &c, 1) > 0) {
  }
  return 0;
}

// Median of the per-second "50%" figures of `ddsperf ping`, microseconds (0 on failure). Also the
// ping process's context switches per round trip, from its per-second "vcsw:V ivcsw:I" and "cnt N"
// figures (-1 when it prints none).
double DdsperfMedianUs(uint32_t domain, int seconds, double* ping_switches_per_rt) {
  const std::string uri = dds::LoopbackConfigXml();
  const std::string d = std::to_string(domain), s = std::to_string(seconds);
  const std::string cmd = "command -v ddsperf >/dev/null || exit 3; export CYCLONEDDS_URI='" + uri + "'; ddsperf -D " +
                          s + " -i " + d + " pong >/dev/null 2>&1 & ddsperf -D " + s + " -i " + d + " ping 2>&1; wait";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return 0.0;
  std::vector<double> medians;
  double samples = 0, switches = 0;
  char line[1024];
  while (std::fgets(line, sizeof(line), p)) {
    if (const char* c = std::strstr(line, " cnt ")) samples += std::atof(c + 5);
    if (const char* v = std::strstr(line, " vcsw:")) {
      switches += std::atof(v + 6);
      if (const char* iv = std::strstr(line, " ivcsw:")) switches += std::atof(iv + 7);
    }
    const char* m = std::strstr(line, " 50% ");
    if (!m) continue;
    const double us = std::atof(m + 5);
    if (us > 0) medians.push_back(us);
  }
  pclose(p);
  *ping_switches_per_rt = samples > 0 && switches > 0 ? switches / samples : -1.0;
  return Median(medians);
}

struct RoundTrip {
  // default_us: the client as the bridge configures it (DdsArmClientOptions defaults);
  // sleeping_us: wait_spin_us = 0 (always sleeps on the condition variable);
  // yield_us: the default spin with sched_yield between polls.
  std::vector<double> default_us, sleeping_us, yield_us, trajectory_us, ddsperf_us, listener_us, write_us;
  // Context switches per round trip, per waiting mode (default, sleeping, yielding), summed over
  // the rounds: the bridge process's threads and the echo arm's; and ddsperf ping's per round.
  long long bridge_periods[3] = {0, 0, 0}, arm_periods[3] = {0, 0, 0}, trips[3] = {0, 0, 0};
  std::vector<double> ddsperf_switches;
};

Status TrajectoryRoundTrip(DdsArmClient& arm, double q0, double* us) {
  JointTrajectory one;
  one.points.resize(1);
  one.points[0].position[0] = q0;
  one.points[0].time_from_start_s = 0.01;
  // The version is read before sending: the echo can arrive before the write call returns.
  uint64_t v = arm.Snapshot().version;
  const auto t0 = Clock::now();
  BEHACT_RETURN_IF_ERROR(arm.SendTrajectory(one));
  for (;;) {
    v = arm.WaitForUpdate(v, t0 + std::chrono::seconds(1));
    if (std::abs(arm.Snapshot().position_rad[0] - q0) < 1e-12) break;
    if (Clock::now() - t0 > std::chrono::seconds(1)) return UnavailableError("no joint state echo");
  }
  *us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  return Status::Ok();
}

// Rounds of [ddsperf ping/pong, bridge round trips], interleaved so that both see the
// same machine load.
StatusOr<RoundTrip> RoundTrips(uint32_t domain, int n, int rounds, int ddsperf_s) {
  // The echo arm ends when its stdin closes.
  process::ChildProcess echo;
  process::ChildOptions co;
  co.name = "echo-arm";
  co.stdin_pipe = true;
  BEHACT_RETURN_IF_ERROR(echo.Start({process::SelfDir() + "/bench_bridge", "--echo-arm", std::to_string(domain)}, co));
  const pid_t child = echo.pid();
  RoundTrip rt;
  {
    DdsArmClientOptions o;
    o.domain_id = domain;
    o.joint_names = JointNames();
    auto client = DdsArmClient::Create(o);
    if (!client.ok()) return client.status();
    DdsArmClient& arm = **client;
    if (!arm.WaitForCommandSubscribers(std::chrono::seconds(10))) return UnavailableError("echo arm never matched");
    bool on = false;
    double us;
    // Warm up until the echo arm's writers have matched our readers as well.
    for (int i = 0; i < 300; ++i) {
      if (!SuctionRoundTrip(arm, on = !on, &us).ok() && i > 200) return UnavailableError("no suction state echo");
    }
    const int per_round = std::max(1, n / rounds);
    const DdsArmClientOptions defaults;
    for (int r = 0; r < rounds; ++r) {
      double ddsperf_switches = -1;
      rt.ddsperf_us.push_back(DdsperfMedianUs(domain + 1, ddsperf_s, &ddsperf_switches));
      if (ddsperf_switches > 0) rt.ddsperf_switches.push_back(ddsperf_switches);
      for (int mode = 0; mode < 3; ++mode) {
        const long long bridge0 = RunPeriods(getpid()), arm0 = RunPeriods(child);
        std::vector<double>* out = &rt.default_us;
        if (mode == 0) arm.set_wait_spin_us(defaults.wait_spin_us, defaults.wait_spin_yields);
        if (mode == 1) arm.set_wait_spin_us(0), out = &rt.sleeping_us;
        if (mode == 2) arm.set_wait_spin_us(defaults.wait_spin_us, true), out = &rt.yield_us;
        for (int i = 0; i < per_round; ++i) {
          double in_listener = 0, in_write = 0;
          BEHACT_RETURN_IF_ERROR(SuctionRoundTrip(arm, on = !on, &us, &in_listener, &in_write));
          out->push_back(us);
          if (mode == 0) {
            rt.listener_us.push_back(in_listener);
            rt.write_us.push_back(in_write);
            if (i % 10 == 0) {
              BEHACT_RETURN_IF_ERROR(TrajectoryRoundTrip(arm, 0.001 * (i + 1), &us));
              rt.trajectory_us.push_back(us);
            }
          }
        }
        const long long bridge1 = RunPeriods(getpid()), arm1 = RunPeriods(child);
        if (bridge0 >= 0 && bridge1 >= 0 && arm0 >= 0 && arm1 >= 0) {
          rt.bridge_periods[mode] += bridge1 - bridge0;
          rt.arm_periods[mode] += arm1 - arm0;
          // Mode 0 also sends a trajectory every 10th round trip.
          rt.trips[mode] += per_round + (mode == 0 ? (per_round + 9) / 10 : 0);
        }
      }
      arm.set_wait_spin_us(defaults.wait_spin_us, defaults.wait_spin_yields);
    }
  }
  echo.CloseStdin();
  echo.Wait();
  return rt;
}

std::string ToString(const JointVector& q) {
  std::string out;
  for (int j = 0; j < kArmDof; ++j) out += std::to_string(q[j]) + " ";
  return out;
}

struct PlanningFigures {
  std::vector<double> all_ms, colliding_ms, wall_ms;
  int failures = 0, wall_failures = 0;
};

StatusOr<PlanningFigures> PlanningBench(int pairs) {
  BEHACT_ASSIGN_OR_RETURN(const CellConfig cell, LoadCellConfig(DefaultCellConfigPath()));
  BEHACT_ASSIGN_OR_RETURN(const ArmModel model, ArmModel::FromUrdfFile(cell.urdf_path, cell.base_link, cell.tool_link));
  CollisionOptions co;
  co.table_height_m = cell.table_height_m;
  CollisionChecker checker(&model, co);
  PlannerOptions po;
  po.planning_time_s = 1.0;
  MotionPlanner planner(&checker, po);
  IkSolver ik(&model);
  std::mt19937 rng(1234);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  // A random reachable top-down tool pose in the workspace, solved near `seed` (as the
  // bridge's Execute solves near the current joints).
  const auto random_config_in = [&](const JointVector& seed, const CollisionChecker& chk, Eigen::Vector3d lo,
                                    Eigen::Vector3d hi) -> JointVector {
    for (;;) {
      const Eigen::Vector3d p(lo.x() + u01(rng) * (hi.x() - lo.x()), lo.y() + u01(rng) * (hi.y() - lo.y()),
                              lo.z() + u01(rng) * (hi.z() - lo.z()));
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = (Eigen::AngleAxisd(u01(rng) * M_PI - M_PI / 2, Eigen::Vector3d::UnitZ()) *
                    Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
                       .toRotationMatrix();
      T.translation() = p;
      IkOptions o;
      o.solutions_to_compare = 4;
      auto r = ik.Solve(T, seed, o);
      if (r.ok() && chk.IsValid(r->q)) return r->q;
    }
  };
  const auto random_config = [&](const JointVector& seed) {
    return random_config_in(seed, checker, cell.bounds.min_m, cell.bounds.max_m);
  };
  JointVector home;
  home << -M_PI / 2, -1.0, 1.5, -M_PI / 2, -M_PI / 2, 0;  // elbow up, as the arm works
  home = random_config(home);
  PlanningFigures f;
  for (int i = 0; i < pairs; ++i) {
    const JointVector a = random_config(home), b = random_config(a);
    const bool straight_free = checker.IsSegmentValid(a, b, po.check_resolution_rad);
    auto plan = planner.PlanWithOmpl(a, b, "RRTConnect");
    if (!plan.ok()) {
      if (f.failures < 3) {
        std::string ra, rb;
        std::fprintf(stderr, "planning failure (straight free %d, start ok %d, goal ok %d): %s\n  a=%s\n  b=%s\n",
                     straight_free, checker.IsValid(a, &ra), checker.IsValid(b, &rb), plan.status().ToString().c_str(),
                     ToString(a).c_str(), ToString(b).c_str());
      }
      ++f.failures;
      continue;
    }
    f.all_ms.push_back(plan->planning_ms);
    if (!straight_free) f.colliding_ms.push_back(plan->planning_ms);
  }
  // Harder: a wall across the middle of the table (6 cm x 50 cm x 20 cm); low poses on
  // either side, kept only when the straight joint motion hits the wall or the table.
  CollisionOptions wall = co;
  wall.obstacles.push_back({"wall", Eigen::Vector3d(0.0, -0.5, 0.1), Eigen::Vector3d(0.06, 0.5, 0.2)});
  CollisionChecker wall_checker(&model, wall);
  MotionPlanner wall_planner(&wall_checker, po);
  const Eigen::Vector3d left_lo(-0.3, -0.7, 0.02), left_hi(-0.15, -0.3, 0.12);
  const Eigen::Vector3d right_lo(0.15, -0.7, 0.02), right_hi(0.3, -0.3, 0.12);
  for (int i = 0, tries = 0; i < pairs / 2 && tries < pairs * 20; ++tries) {
    const JointVector a = random_config_in(home, wall_checker, left_lo, left_hi);
    const JointVector b = random_config_in(a, wall_checker, right_lo, right_hi);
    if (wall_checker.IsSegmentValid(a, b, po.check_resolution_rad)) continue;
    ++i;
    auto plan = wall_planner.PlanWithOmpl(a, b, "RRTConnect");
    if (!plan.ok()) {
      ++f.wall_failures;
      continue;
    }
    f.wall_ms.push_back(plan->planning_ms);
  }
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  int round_trips = 6000, plans = 200, ddsperf_s = 3, echo_arm_domain = -1;
  CLI::App app(
      "The bridge's two quality bars against their baselines: command -> state round trip over DDS vs "
      "ddsperf ping/pong, and OMPL planning time for table-top motions; the last lines are the figures.",
      "bench_bridge");
  // Smaller values are raised to the least that gives a median.
  const auto at_least = [](int lo) { return CLI::Bound(lo, std::numeric_limits<int>::max()).description(""); };
  app.add_option("--round-trips", round_trips, "command -> state round trips over 3 interleaved rounds (at least 10)")
      ->transform(at_least(10))
      ->capture_default_str();
  app.add_option("--plans", plans, "table-top motions to plan (at least 1)")
      ->transform(at_least(1))
      ->capture_default_str();
  app.add_option("--ddsperf-s", ddsperf_s, "seconds of ddsperf per round (at least 2)")
      ->transform(at_least(2))
      ->capture_default_str();
  // The echoing arm: this binary started as its own child process (not for users, so not in --help).
  app.add_option("--echo-arm", echo_arm_domain)->check(CLI::Range(0, 232))->group("");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  if (echo_arm_domain >= 0) return EchoArmMain(static_cast<uint32_t>(echo_arm_domain));
  const uint32_t domain = 200 + static_cast<uint32_t>(getpid() % 30);
  auto rt = RoundTrips(domain, round_trips, 3, ddsperf_s);
  if (!rt.ok()) {
    std::fprintf(stderr, "bench_bridge: round trip: %s\n", rt.status().ToString().c_str());
    return 1;
  }
  const double ddsperf_us = Median(rt->ddsperf_us);
  const double bridge_us = Median(rt->default_us);
  const double sleeping_us = Median(rt->sleeping_us);
  const double yield_us = Median(rt->yield_us);
  auto planning = PlanningBench(plans);
  if (!planning.ok()) {
    std::fprintf(stderr, "bench_bridge: planning: %s\n", planning.status().ToString().c_str());
    return 1;
  }
  const DdsArmClientOptions defaults;
  std::printf(
      "round trip over DDS, loopback, 3 interleaved rounds: suction command -> suction state through "
      "DdsArmClient as the bridge configures it (wait_spin_us=%d%s), %zu samples: median %.1f us "
      "(p99 %.1f us); always sleeping (wait_spin_us=0): median %.1f us (p99 %.1f us); spin yielding "
      "between polls: median %.1f us (p99 %.1f us); trajectory -> joint state median %.1f us\n",
      defaults.wait_spin_us, defaults.wait_spin_yields ? ", yielding" : ", busy poll", rt->default_us.size(), bridge_us,
      Percentile(rt->default_us, 0.99), sleeping_us, Percentile(rt->sleeping_us, 0.99), yield_us,
      Percentile(rt->yield_us, 0.99), Median(rt->trajectory_us));
  std::printf("of which the command's write call: median %.1f us\n", Median(rt->write_us));
  std::printf("of which command -> state arrival in the client's DDS listener: median %.1f us\n",
              Median(rt->listener_us));
  if (rt->trips[0] > 0) {
    const char* names[3] = {"as configured", "sleeping", "yielding"};
    std::printf("context switches per round trip (run periods from /proc schedstat), bridge process + echo arm:");
    for (int m = 0; m < 3; ++m) {
      std::printf(" %s %.2f + %.2f%s", names[m], double(rt->bridge_periods[m]) / double(rt->trips[m]),
                  double(rt->arm_periods[m]) / double(rt->trips[m]), m < 2 ? ";" : "");
    }
    std::printf("; ddsperf ping process (its vcsw + ivcsw per sample):");
    for (double d : rt->ddsperf_switches) std::printf(" %.2f", d);
    std::printf("\n");
  }
  std::printf("ddsperf ping/pong (12-byte samples, %d s per round) per-round medians:", ddsperf_s);
  for (double d : rt->ddsperf_us) std::printf(" %.1f", d);
  std::printf(" us\n");
  std::printf(
      "OMPL RRTConnect (+ simplification), %zu table-top motions: median %.2f ms, p90 %.2f ms, failures %d; "
      "%zu whose straight joint motion collides: median %.2f ms\n",
      planning->all_ms.size(), Median(planning->all_ms), Percentile(planning->all_ms, 0.9), planning->failures,
      planning->colliding_ms.size(), Median(planning->colliding_ms));
  std::printf(
      "OMPL RRTConnect over a 20 cm wall across the table, %zu motions whose straight joint motion collides: "
      "median %.2f ms, p90 %.2f ms, failures %d\n",
      planning->wall_ms.size(), Median(planning->wall_ms), Percentile(planning->wall_ms, 0.9), planning->wall_failures);
  std::printf("ddsperf_ping_median_us=%.1f\n", ddsperf_us);
  std::printf("bridge_round_trip_median_us=%.1f\n", bridge_us);
  std::printf("bridge_round_trip_sleeping_median_us=%.1f\n", sleeping_us);
  std::printf("bridge_round_trip_yielding_median_us=%.1f\n", yield_us);
  if (ddsperf_us > 0) {
    std::printf("round_trip_ratio=%.2f (bar <= 2)\n", bridge_us / ddsperf_us);
    std::printf("round_trip_ratio_sleeping=%.2f\n", sleeping_us / ddsperf_us);
    std::printf("round_trip_ratio_yielding=%.2f\n", yield_us / ddsperf_us);
  } else
    std::printf("round_trip_ratio=n/a (ddsperf not available)\n");
  std::printf("planning_median_ms=%.2f (bar <= 50)\n", Median(planning->all_ms));
  return 0;
}
