// behact-bridge: the robot bridge service. Serves behact.v1.RobotBridge over gRPC and
// drives an arm (a real cell's driver or behact-sim) over Cyclone DDS.
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <grpcpp/grpcpp.h>

#include "robot_bridge/bridge.h"
#include "services/common/process.h"
#include "services/common/log.h"

namespace {

constexpr char kUsage[] =
    "usage: behact-bridge [options]\n"
    "  --listen HOST:PORT       gRPC address (default 127.0.0.1:50054; port 0 = ephemeral)\n"
    "  --dds-domain N           DDS domain of the arm (default 0)\n"
    "  --cell PATH              cell file (default configs/cell.json)\n"
    "  --planner NAME           default OMPL planner (default RRTConnect)\n"
    "  --planning-time-s S      planning time limit, seconds (default 1.0)\n"
    "  --speed-fraction F       fraction of the URDF joint velocity limits, (0, 1] (default 1.0)\n"
    "  --max-accel-rad-s2 A     joint acceleration limit, rad/s^2 (default 4.0)\n"
    "  --goal-tolerance-rad T   arrival tolerance per joint, rad (default 0.005)\n"
    "  --always-plan            plan with OMPL even when the straight joint motion is free\n"
    "  --log-level LEVEL        debug, info, warn or error (default info)\n"
    "  --help                   this text\n";

int BadFlag(const std::string& message) {
  std::fprintf(stderr, "behact-bridge: %s (see --help)\n", message.c_str());
  return 2;
}

bool ParseDouble(const std::string& s, double* out) {
  char* end = nullptr;
  *out = std::strtod(s.c_str(), &end);
  return !s.empty() && end && *end == '\0' && std::isfinite(*out);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace behact;
  std::string listen = "127.0.0.1:50054";
  std::string log_level = "info";
  bridge::BridgeOptions options;
  for (int i = 1; i < argc; ++i) {
    std::string flag = argv[i];
    std::string value;
    const size_t eq = flag.find('=');
    bool has_value = false;
    if (flag.rfind("--", 0) == 0 && eq != std::string::npos) {
      value = flag.substr(eq + 1);
      flag = flag.substr(0, eq);
      has_value = true;
    }
    const auto need = [&](std::string* out) {
      if (has_value) {
        *out = value;
        return true;
      }
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    if (flag == "--help" || flag == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (flag == "--always-plan") {
      options.executor.planner.direct_first = false;
    } else if (flag == "--listen" || flag == "--cell" || flag == "--planner" || flag == "--log-level" ||
               flag == "--dds-domain" || flag == "--planning-time-s" || flag == "--speed-fraction" ||
               flag == "--max-accel-rad-s2" || flag == "--goal-tolerance-rad") {
      std::string v;
      if (!need(&v)) return BadFlag(flag + " needs a value");
      if (flag == "--listen") {
        if (v.find(':') == std::string::npos) return BadFlag("--listen expects HOST:PORT, got '" + v + "'");
        listen = v;
      } else if (flag == "--cell") {
        options.cell_path = v;
      } else if (flag == "--planner") {
        if (!bridge::MotionPlanner::IsKnownPlanner(v)) return BadFlag("unknown planner '" + v + "'");
        options.executor.planner.planner = v;
      } else if (flag == "--log-level") {
        log_level = v;
      } else if (flag == "--dds-domain") {
        char* end = nullptr;
        const long d = std::strtol(v.c_str(), &end, 10);
        if (v.empty() || *end != '\0' || d < 0 || d > 232) return BadFlag("--dds-domain expects 0..232, got '" + v + "'");
        options.dds_domain = static_cast<uint32_t>(d);
      } else {
        double d;
        if (!ParseDouble(v, &d) || d <= 0.0) return BadFlag(flag + " expects a positive number, got '" + v + "'");
        if (flag == "--planning-time-s") {
          options.executor.planner.planning_time_s = d;
        } else if (flag == "--speed-fraction") {
          if (d > 1.0) return BadFlag("--speed-fraction must be in (0, 1]");
          options.executor.velocity_fraction = d;
        } else if (flag == "--goal-tolerance-rad") {
          options.executor.goal_tolerance_rad = d;
        } else {
          options.executor.max_acceleration_rad_s2 = d;
        }
      }
    } else {
      return BadFlag("unknown flag '" + flag + "'");
    }
  }
  if (Status s = log::Init("behact-bridge", log_level); !s.ok()) return BadFlag(s.message());

  // Signals are taken by sigwait below; block them before any thread starts.
  process::BlockShutdownSignals();

  StatusOr<std::unique_ptr<bridge::Bridge>> b = bridge::Bridge::Create(options);
  if (!b.ok()) {
    std::fprintf(stderr, "behact-bridge: %s\n", b.status().ToString().c_str());
    return 1;
  }
  int port = 0;
  StatusOr<std::unique_ptr<grpc::Server>> server = bridge::StartBridgeServer(&(*b)->service(), listen, &port);
  if (!server.ok()) {
    std::fprintf(stderr, "behact-bridge: %s\n", server.status().ToString().c_str());
    return 1;
  }
  log::Info("bridge.serving", {{"port", port},
                               {"dds_domain", static_cast<int>(options.dds_domain)},
                               {"planner", options.executor.planner.planner}});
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
