// behact-bridge: the robot bridge service. Serves behact.v1.RobotBridge over gRPC and
// drives an arm (a real cell's driver or behact-sim) over Cyclone DDS.
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

#include <grpcpp/grpcpp.h>

#include "robot_bridge/bridge.h"
#include "services/common/cli.h"
#include "services/common/grpc_security.h"
#include "services/common/log.h"
#include "services/common/process.h"

int main(int argc, char** argv) {
  using namespace behact;
  std::string listen = "127.0.0.1:50054";
  std::string log_level = "info";
  bridge::BridgeOptions options;
  int dds_domain = static_cast<int>(options.dds_domain);
  bool always_plan = false;
  bridge::ExecutorOptions& ex = options.executor;

  CLI::App app(
      "Serves behact.v1.RobotBridge over gRPC and drives an arm (a real cell's driver or behact-sim) "
      "over Cyclone DDS.",
      "behact-bridge");
  cli::AddListen(app, &listen, "gRPC");
  grpc_security::Options grpc_options;
  grpc_security::AddServerFlags(app, &grpc_options);
  cli::AddDdsDomain(app, &dds_domain, "DDS domain of the arm");
  cli::AddCell(app, &options.cell_path);
  cli::OneOf(app.add_option("--planner", ex.planner.planner, "default OMPL planner"),
             bridge::MotionPlanner::KnownPlanners())
      ->capture_default_str();
  cli::AddPositive(app, "--planning-time-s", &ex.planner.planning_time_s, "planning time limit, seconds");
  cli::AddPositive(app, "--speed-fraction", &ex.velocity_fraction, "fraction of the URDF joint velocity limits, (0, 1]")
      ->check(CLI::Range(0.0, 1.0));
  cli::AddPositive(app, "--max-accel-rad-s2", &ex.max_acceleration_rad_s2, "joint acceleration limit, rad/s^2");
  cli::AddPositive(app, "--goal-tolerance-rad", &ex.goal_tolerance_rad, "arrival tolerance per joint, rad");
  app.add_flag("--always-plan", always_plan, "plan with OMPL even when the straight joint motion is free");
  app.add_option("--record-dir", options.record_dir,
                 "allow StartRecording to write MCAP files, only inside DIR (default: recording off)")
      ->type_name("DIR");
  cli::AddLogLevel(app, &log_level);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto grpc_credentials = grpc_security::ServerCredentialsFor(grpc_options, listen);
  if (!grpc_credentials.ok()) return cli::BadFlag("behact-bridge", grpc_credentials.status().message());
  options.dds_domain = static_cast<uint32_t>(dds_domain);
  if (always_plan) ex.planner.direct_first = false;
  if (Status s = log::Init("behact-bridge", log_level); !s.ok()) return cli::BadFlag("behact-bridge", s.message());

  // Signals are taken by sigwait below; block them before any thread starts.
  process::BlockShutdownSignals();

  StatusOr<std::unique_ptr<bridge::Bridge>> b = bridge::Bridge::Create(options);
  if (!b.ok()) {
    std::fprintf(stderr, "behact-bridge: %s\n", b.status().ToString().c_str());
    return 1;
  }
  int port = 0;
  StatusOr<std::unique_ptr<grpc::Server>> server =
      bridge::StartBridgeServer(&(*b)->service(), listen, &port, *grpc_credentials);
  if (!server.ok()) {
    std::fprintf(stderr, "behact-bridge: %s\n", server.status().ToString().c_str());
    return 1;
  }
  log::Info("bridge.serving", {{"port", port},
                               {"dds_domain", static_cast<int>(options.dds_domain)},
                               {"planner", options.executor.planner.planner}});
  const dds::RosInterface& ros = (*b)->arm().ros();
  log::Info("bridge.topics",
            {{"joint_states", ros.DdsTopic(ros.joint_states)},
             {"joint_trajectory", ros.DdsTopic(ros.joint_trajectory)},
             {"suction", ros.suction == dds::SuctionInterface::kStdBool ? "std_msgs/Bool" : "behact_msgs"},
             {"suction_command", ros.DdsTopic(ros.suction_command)},
             {"suction_state", ros.DdsTopic(ros.suction_state)}});
  process::AnnounceListening("127.0.0.1", port);

  const int sig = process::WaitForShutdownSignal();
  log::Info("bridge.shutdown", {{"signal", sig}});
  (*b)->executor().Stop();
  (*server)->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  (*server)->Wait();
  log::Info("bridge.drained");
  server.value().reset();
  b.value().reset();
  log::Info("bridge.exit");
  // Everything of ours is released above; skip the libraries' atexit teardown, which
  // waits about 2 s for background threads.
  std::fflush(stdout);
  std::fflush(stderr);
  _exit(0);
}
