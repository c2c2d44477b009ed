// behact-sim: the simulated cell. Serves SimControl over gRPC and the arm over DDS.
#include <algorithm>
#include <cstdio>
#include <string>

#include "services/common/cell_config.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/grpc_security.h"
#include "services/common/log.h"
#include "services/common/process.h"
#include "services/dds/ros_interface.h"
#include "sim/dds_driver.h"
#include "sim/sim_core.h"
#include "sim/sim_service.h"

int main(int argc, char** argv) {
  using namespace behact;
  std::string listen = "127.0.0.1:50055", cell_path = DefaultCellConfigPath(), tasks_path = sim::DefaultTasksPath();
  std::string log_level = "info", variation = "put_in/poker_box";
  std::string color_encoding = "rgb8", depth_encoding = "32FC1";
  int domain = 0, distractors = 2;
  uint64_t seed = 0;
  bool realtime = false;

  CLI::App app("Serves the simulated cell: SimControl on gRPC, the arm driver on DDS.", "behact-sim");
  cli::AddListen(app, &listen, "gRPC");
  grpc_security::Options grpc_options;
  grpc_security::AddServerFlags(app, &grpc_options);
  cli::AddCell(app, &cell_path);
  app.add_option("--tasks", tasks_path, "task variations")->capture_default_str();
  cli::AddDdsDomain(app, &domain);
  app.add_flag("--realtime", realtime, "pace the simulation at wall-clock speed");
  cli::OneOf(app.add_option("--color-encoding", color_encoding, "encoding of the published colour images"),
             {"rgb8", "bgr8", "rgba8", "bgra8", "mono8"})
      ->capture_default_str();
  cli::OneOf(app.add_option("--depth-encoding", depth_encoding,
                            "encoding of the published depth images (16UC1: millimetres, 32FC1: metres)"),
             {"16UC1", "32FC1"})
      ->capture_default_str();
  CLI::Option* variation_flag =
      app.add_option("--variation", variation, "initial scene (default: put_in/poker_box, else the tasks' first)")
          ->capture_default_str();
  app.add_option("--seed", seed, "scene seed")->check(cli::NonNegative())->capture_default_str();
  app.add_option("--distractors", distractors, "distractor objects per scene")
      ->check(CLI::Range(0, 8))
      ->capture_default_str();
  cli::AddLogLevel(app, &log_level);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto grpc_credentials = grpc_security::ServerCredentialsFor(grpc_options, listen);
  if (!grpc_credentials.ok()) return cli::BadFlag("behact-sim", grpc_credentials.status().message());
  if (Status s = log::Init("behact-sim", log_level); !s.ok()) return cli::BadFlag("behact-sim", s.message());

  auto fail = [](const Status& s) {
    std::fprintf(stderr, "behact-sim: %s\n", s.ToString().c_str());
    return 1;
  };
  auto cell = LoadCellConfig(ResolveProjectPath(cell_path));
  if (!cell.ok()) return fail(cell.status());
  auto ros = dds::LoadRosInterface(ResolveProjectPath(cell_path));
  if (!ros.ok()) return fail(ros.status());
  auto variations = sim::LoadTaskVariations(ResolveProjectPath(tasks_path));
  if (!variations.ok()) return fail(variations.status());
  if (variations->empty()) return fail(InvalidArgumentError(tasks_path + " has no variations"));
  const bool has_default = std::any_of(variations->begin(), variations->end(),
                                       [&](const sim::TaskVariation& v) { return v.id == variation; });
  if (variation_flag->count() == 0 && !has_default) variation = variations->front().id;
  auto core = sim::SimCore::Create(*cell, *variations);
  if (!core.ok()) return fail(core.status());
  if (auto r = (*core)->ResetScene(variation, seed, distractors); !r.ok()) return fail(r.status());

  // Signals are taken by sigwait; block them before threads start.
  process::BlockShutdownSignals();

  sim::DdsDriverOptions dopt;
  dopt.domain_id = static_cast<uint32_t>(domain);
  dopt.realtime = realtime;
  dopt.noise_seed = seed + 1;
  dopt.ros = *ros;
  dopt.color_encoding = color_encoding;
  dopt.depth_encoding = depth_encoding;
  auto driver = sim::DdsArmDriver::Create(core->get(), dopt);
  if (!driver.ok()) return fail(driver.status());
  (*driver)->Start();

  sim::SimControlService service(core->get());
  int port = 0;
  auto server = sim::StartSimServer(&service, listen, &port, *grpc_credentials);
  if (!server.ok()) return fail(server.status());
  log::Info("sim.serving", {{"port", port},
                            {"dds_domain", domain},
                            {"realtime", realtime},
                            {"joint_states", ros->DdsTopic(ros->joint_states)},
                            {"joint_trajectory", ros->DdsTopic(ros->joint_trajectory)},
                            {"color_encoding", color_encoding},
                            {"depth_encoding", depth_encoding}});
  process::AnnounceListening("127.0.0.1", port);
  const int sig = process::WaitForShutdownSignal();
  log::Info("sim.shutdown", {{"signal", sig}});
  (*server)->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  (*server)->Wait();
  (*driver)->Stop();
  return 0;
}
