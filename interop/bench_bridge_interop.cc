// bench_bridge_interop: bench_bridge's command -> state round trip (robot_bridge/testing/
// round_trip.h: a suction command through DdsArmClient, answered with a suction state) against
// two arms in one run, each in a child process on a domain of its own: the Cyclone fake arm
// (robot_bridge/testing/fake_arm.h, echo mode) and the Fast DDS stand-in driver
// (interop/fastdds_driver.h). Rounds alternate between the two so both see the same machine
// load. The last line is the ratio of the medians (Fast DDS / Cyclone).
#include <unistd.h>

#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "interop/fastdds_driver.h"
#include "robot_bridge/dds_arm_client.h"
#include "robot_bridge/testing/fake_arm.h"
#include "robot_bridge/testing/round_trip.h"
#include "services/common/child_process.h"
#include "services/common/cli.h"

namespace {

using namespace behact;
using bridge::testing::Median;
using bridge::testing::Percentile;
using bridge::testing::SuctionRoundTrip;

std::vector<std::string> JointNames() {
  return {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
          "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
}

// An echoing arm of `kind` ("cyclone" or "fastdds") on `domain`, until stdin closes.
int EchoArmMain(const std::string& kind, uint32_t domain) {
  std::unique_ptr<bridge::testing::FakeArm> cyclone;
  std::unique_ptr<interop::FastDdsDriver> fastdds;
  if (kind == "cyclone") {
    bridge::testing::FakeArmOptions o;
    o.domain_id = domain;
    o.joint_names = JointNames();
    o.state_rate_hz = 0.0;
    o.echo = true;
    auto arm = bridge::testing::FakeArm::Create(o);
    if (!arm.ok()) {
      std::fprintf(stderr, "cyclone echo arm: %s\n", arm.status().ToString().c_str());
      return 1;
    }
    cyclone = std::move(*arm);
  } else {
    interop::FastDdsDriverOptions o;
    o.domain_id = domain;
    o.joint_names = JointNames();
    o.state_rate_hz = 0.0;  // states only in answer to commands
    auto driver = interop::FastDdsDriver::Create(o);
    if (!driver.ok()) {
      std::fprintf(stderr, "fast dds echo arm: %s\n", driver.status().ToString().c_str());
      return 1;
    }
    fastdds = std::move(*driver);
  }
  char c;
  while (read(STDIN_FILENO, &c, 1) > 0) {
  }
  return 0;
}

struct Arm {
  std::string name;
  uint32_t domain = 0;
  process::ChildProcess child;
  std::unique_ptr<bridge::DdsArmClient> client;
  std::vector<double> us;
  bool on = false;
};

Status StartArm(Arm& arm, const std::string& kind) {
  process::ChildOptions co;
  co.name = kind + "-arm";
  co.stdin_pipe = true;
  BEHACT_RETURN_IF_ERROR(arm.child.Start(
      {process::SelfDir() + "/bench_bridge_interop", "--echo-arm", kind, "--domain", std::to_string(arm.domain)}, co));
  bridge::DdsArmClientOptions o;
  o.domain_id = arm.domain;
  o.joint_names = JointNames();
  BEHACT_ASSIGN_OR_RETURN(arm.client, bridge::DdsArmClient::Create(o));
  if (!arm.client->WaitForCommandSubscribers(std::chrono::seconds(10))) {
    return UnavailableError(arm.name + " never matched the command writers");
  }
  // Warm up until the arm's writers have matched our readers as well.
  double us;
  for (int i = 0; i < 300; ++i) {
    if (!SuctionRoundTrip(*arm.client, arm.on = !arm.on, &us).ok() && i > 200) {
      return UnavailableError(arm.name + " does not answer suction commands");
    }
  }
  return Status::Ok();
}

}  // namespace

int main(int argc, char** argv) {
  int round_trips = 6000, rounds = 6, domain = -1;
  std::string echo_arm;
  CLI::App app(
      "bench_bridge's command -> state round trip against the Cyclone fake arm and the Fast DDS stand-in "
      "driver in one run; the last line is the ratio of the medians.",
      "bench_bridge_interop");
  const auto at_least = [](int lo) { return CLI::Bound(lo, std::numeric_limits<int>::max()).description(""); };
  app.add_option("--round-trips", round_trips, "round trips per arm (at least 10)")
      ->transform(at_least(10))
      ->capture_default_str();
  app.add_option("--rounds", rounds, "alternating rounds the round trips are split into (at least 1)")
      ->transform(at_least(1))
      ->capture_default_str();
  // The echoing arms: this binary started as its own child process (not for users).
  app.add_option("--echo-arm", echo_arm)->check(CLI::IsMember({"cyclone", "fastdds"}))->group("");
  app.add_option("--domain", domain)->check(CLI::Range(0, 232))->group("");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  if (!echo_arm.empty()) return EchoArmMain(echo_arm, static_cast<uint32_t>(std::max(domain, 0)));

  // Two domains of this run's own, below the ephemeral port range.
  const uint32_t base = 40 + 2 * static_cast<uint32_t>(getpid() % 30);
  Arm cyclone, fastdds;
  cyclone.name = "Cyclone fake arm";
  cyclone.domain = base;
  fastdds.name = "Fast DDS driver";
  fastdds.domain = base + 1;
  for (auto [arm, kind] : {std::pair{&cyclone, "cyclone"}, std::pair{&fastdds, "fastdds"}}) {
    if (Status s = StartArm(*arm, kind); !s.ok()) {
      std::fprintf(stderr, "bench_bridge_interop: %s\n", s.ToString().c_str());
      return 1;
    }
  }
  const int per_round = std::max(1, round_trips / rounds);
  for (int r = 0; r < rounds; ++r) {
    for (Arm* arm : {&cyclone, &fastdds}) {
      for (int i = 0; i < per_round; ++i) {
        double us;
        if (Status s = SuctionRoundTrip(*arm->client, arm->on = !arm->on, &us); !s.ok()) {
          std::fprintf(stderr, "bench_bridge_interop: %s: %s\n", arm->name.c_str(), s.ToString().c_str());
          return 1;
        }
        arm->us.push_back(us);
      }
    }
  }
  for (Arm* arm : {&cyclone, &fastdds}) {
    arm->client.reset();
    arm->child.CloseStdin();
    arm->child.Wait();
  }
  const double c50 = Median(cyclone.us), c99 = Percentile(cyclone.us, 0.99);
  const double f50 = Median(fastdds.us), f99 = Percentile(fastdds.us, 0.99);
  std::printf(
      "round trip over DDS, loopback, %d alternating rounds: suction command -> suction state through "
      "DdsArmClient as the bridge configures it, %zu samples per arm\n",
      rounds, cyclone.us.size());
  std::printf("cyclone fake arm: median %.1f us, p99 %.1f us\n", c50, c99);
  std::printf("fast dds driver:  median %.1f us, p99 %.1f us\n", f50, f99);
  std::printf("cyclone_round_trip_median_us=%.1f\n", c50);
  std::printf("cyclone_round_trip_p99_us=%.1f\n", c99);
  std::printf("fastdds_round_trip_median_us=%.1f\n", f50);
  std::printf("fastdds_round_trip_p99_us=%.1f\n", f99);
  std::printf("fastdds_round_trip_p99_ratio=%.2f\n", c99 > 0 ? f99 / c99 : 0.0);
  std::printf("fastdds_round_trip_ratio=%.2f (median, Fast DDS driver %.1f us vs Cyclone fake arm %.1f us)\n",
              c50 > 0 ? f50 / c50 : 0.0, f50, c50);
  return 0;
}
