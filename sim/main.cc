// behact-sim: the simulated cell. Serves SimControl over gRPC and the arm over DDS; or runs
// the expert evaluation / demonstration recorder through the robot bridge.
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>

#include "services/common/process.h"
#include "services/common/cell_config.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "sim/dds_driver.h"
#include "sim/episodes.h"
#include "sim/sim_core.h"
#include "sim/sim_service.h"

namespace {

constexpr char kUsage[] =
    "usage: behact-sim [flags]\n"
    "Serves the simulated cell: SimControl on gRPC, the arm driver on DDS.\n"
    "  --listen HOST:PORT          gRPC address (default 127.0.0.1:50055; port 0 = ephemeral)\n"
    "  --cell PATH                 cell file (default configs/cell.json)\n"
    "  --tasks PATH                task variations (default configs/tasks.json)\n"
    "  --dds-domain N              DDS domain (default 0; eval/record: 30 + pid % 60)\n"
    "  --realtime                  pace the simulation at wall-clock speed\n"
    "  --variation ID              initial scene (default put_in/poker_box)\n"
    "  --seed N                    scene seed; with --record-demos the first seed (default 0)\n"
    "  --distractors N             distractor objects per scene (default 2)\n"
    "  --log-level LEVEL           debug, info, warn or error (default info)\n"
    "  --help                      this text\n"
    "Expert evaluation and demonstrations (through build/bin/behact-bridge):\n"
    "  --expert-eval               run the expert on every expressible variation x seeds\n"
    "  --seeds N                   seeds per variation for --expert-eval (default 10)\n"
    "  --record-demos              record demonstrations\n"
    "  --out DIR                   output folder of --record-demos\n"
    "  --episodes-per-variation N  demonstrations per variation (default 5)\n"
    "  --variations A,B,...        only these variation ids\n"
    "  --seen-only                 only the seen variations\n"
    "  --bridge PATH               the bridge binary (default: behact-bridge next to this binary)\n";

int BadFlag(const std::string& m) {
  std::fprintf(stderr, "behact-sim: %s (see --help)\n", m.c_str());
  return 2;
}

bool ParseInt(const std::string& s, long long lo, long long hi, long long* out) {
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || v < lo || v > hi) return false;
  *out = v;
  return true;
}

std::string SelfDir() {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("build/bin") : p.parent_path().string();
}

}  // namespace

int main(int argc, char** argv) {
  using namespace behact;
  std::string listen = "127.0.0.1:50055", cell_path = DefaultCellConfigPath(), tasks_path = sim::DefaultTasksPath();
  std::string log_level = "info", variation = "put_in/poker_box", out_dir, bridge_path, variations_csv;
  long long domain = -1, seed = 0, distractors = 2, seeds = 10, episodes = 5;
  bool realtime = false, expert_eval = false, record = false, seen_only = false;
  for (int i = 1; i < argc; ++i) {
    std::string flag = argv[i], value;
    bool has_value = false;
    if (const size_t eq = flag.find('='); flag.rfind("--", 0) == 0 && eq != std::string::npos) {
      value = flag.substr(eq + 1);
      flag = flag.substr(0, eq);
      has_value = true;
    }
    auto need = [&]() {
      if (has_value) return true;
      if (i + 1 >= argc) return false;
      value = argv[++i];
      return true;
    };
    if (flag == "--help" || flag == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (flag == "--realtime") {
      realtime = true;
    } else if (flag == "--expert-eval") {
      expert_eval = true;
    } else if (flag == "--record-demos") {
      record = true;
    } else if (flag == "--seen-only") {
      seen_only = true;
    } else if (flag == "--listen" || flag == "--cell" || flag == "--tasks" || flag == "--log-level" ||
               flag == "--variation" || flag == "--out" || flag == "--bridge" || flag == "--variations") {
      if (!need()) return BadFlag(flag + " needs a value");
      if (flag == "--listen") {
        if (value.find(':') == std::string::npos) return BadFlag("--listen expects HOST:PORT, got '" + value + "'");
        listen = value;
      } else if (flag == "--cell") {
        cell_path = value;
      } else if (flag == "--tasks") {
        tasks_path = value;
      } else if (flag == "--log-level") {
        log_level = value;
      } else if (flag == "--variation") {
        variation = value;
      } else if (flag == "--out") {
        out_dir = value;
      } else if (flag == "--bridge") {
        bridge_path = value;
      } else {
        variations_csv = value;
      }
    } else if (flag == "--dds-domain" || flag == "--seed" || flag == "--distractors" || flag == "--seeds" ||
               flag == "--episodes-per-variation") {
      if (!need()) return BadFlag(flag + " needs a value");
      long long v = 0;
      if (flag == "--dds-domain") {
        if (!ParseInt(value, 0, 232, &v)) return BadFlag("--dds-domain expects 0..232, got '" + value + "'");
        domain = v;
      } else if (flag == "--seed") {
        if (!ParseInt(value, 0, 1LL << 62, &v)) return BadFlag("--seed expects a non-negative integer, got '" + value + "'");
        seed = v;
      } else if (flag == "--distractors") {
        if (!ParseInt(value, 0, 8, &v)) return BadFlag("--distractors expects 0..8, got '" + value + "'");
        distractors = v;
      } else {
        if (!ParseInt(value, 1, 100000, &v)) return BadFlag(flag + " expects a positive integer, got '" + value + "'");
        (flag == "--seeds" ? seeds : episodes) = v;
      }
    } else {
      return BadFlag("unknown flag '" + flag + "'");
    }
  }
  if (expert_eval && record) return BadFlag("--expert-eval and --record-demos are exclusive");
  if (record && out_dir.empty()) return BadFlag("--record-demos needs --out DIR");
  if (Status s = log::Init("behact-sim", log_level); !s.ok()) return BadFlag(s.message());

  auto cell = LoadCellConfig(ResolveProjectPath(cell_path));
  if (!cell.ok()) {
    std::fprintf(stderr, "behact-sim: %s\n", cell.status().ToString().c_str());
    return 1;
  }
  auto variations = sim::LoadTaskVariations(ResolveProjectPath(tasks_path));
  if (!variations.ok()) {
    std::fprintf(stderr, "behact-sim: %s\n", variations.status().ToString().c_str());
    return 1;
  }
  auto core = sim::SimCore::Create(*cell, *variations);
  if (!core.ok()) {
    std::fprintf(stderr, "behact-sim: %s\n", core.status().ToString().c_str());
    return 1;
  }
  const bool episodes_mode = expert_eval || record;
  if (domain < 0) domain = episodes_mode ? 30 + getpid() % 60 : 0;
  if (auto r = (*core)->ResetScene(variation, seed, static_cast<int>(distractors)); !r.ok()) {
    std::fprintf(stderr, "behact-sim: %s\n", r.status().ToString().c_str());
    return 1;
  }

  // Signals are taken by sigwait (serve mode) or end the run; block them before threads start.
  process::BlockShutdownSignals();

  sim::DdsDriverOptions dopt;
  dopt.domain_id = static_cast<uint32_t>(domain);
  dopt.realtime = realtime;
  dopt.noise_seed = static_cast<uint64_t>(seed) + 1;
  auto driver = sim::DdsArmDriver::Create(core->get(), dopt);
  if (!driver.ok()) {
    std::fprintf(stderr, "behact-sim: %s\n", driver.status().ToString().c_str());
    return 1;
  }
  (*driver)->Start();

  if (episodes_mode) {
    sim::EpisodeOptions eo;
    eo.bridge_path = bridge_path.empty() ? SelfDir() + "/behact-bridge" : bridge_path;
    eo.cell_path = ResolveProjectPath(cell_path);
    eo.dds_domain = static_cast<uint32_t>(domain);
    eo.seen_only = seen_only;
    eo.seeds = static_cast<int>(expert_eval ? seeds : episodes);
    eo.first_seed = static_cast<uint64_t>(seed);
    eo.distractors = static_cast<int>(distractors);
    eo.out_dir = out_dir;
    std::stringstream ss(variations_csv);
    for (std::string id; std::getline(ss, id, ',');) {
      if (!id.empty()) eo.variations.push_back(id);
    }
    log::Info("sim.episodes", {{"mode", expert_eval ? "expert-eval" : "record-demos"}, {"dds_domain", static_cast<int>(domain)}});
    const Status s = expert_eval ? sim::RunExpertEvaluation(core->get(), eo) : sim::RecordDemonstrations(core->get(), eo);
    (*driver)->Stop();
    if (!s.ok()) {
      std::fprintf(stderr, "behact-sim: %s\n", s.ToString().c_str());
      return 1;
    }
    return 0;
  }

  sim::SimControlService service(core->get());
  int port = 0;
  auto server = sim::StartSimServer(&service, listen, &port);
  if (!server.ok()) {
    std::fprintf(stderr, "behact-sim: %s\n", server.status().ToString().c_str());
    return 1;
  }
  log::Info("sim.serving", {{"port", port}, {"dds_domain", static_cast<int>(domain)}, {"realtime", realtime}});
  process::AnnounceListening("127.0.0.1", port);
  const int sig = process::WaitForShutdownSignal();
  log::Info("sim.shutdown", {{"signal", sig}});
  (*server)->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  (*server)->Wait();
  (*driver)->Stop();
  return 0;
}
