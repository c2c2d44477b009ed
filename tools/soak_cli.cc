#include "tools/soak_cli.h"

// Before httplib.h: glibc's <resolv.h> (pulled in by httplib) defines `_res`, which Eigen uses.
#include "services/common/config.h"

#include <signal.h>
#include <sqlite3.h>
#include <unistd.h>

#include <httplib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "services/common/cli.h"
#include "services/common/sqlite_statement.h"
#include "tools/up_cli.h"

namespace behact::tools {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

struct SoakFlags {
  double minutes = 30;
  int max_jobs = 2000;
  int clients = 4;
  double fault_every_s = 30;
  int seed = 1;
  std::string out;
  std::string bin_dir, cell, log_level = "warn";
  int dds_domain = -1;
  int startup_timeout_s = 180;
};

// Commands the clients cycle through: phrasings of the task of the scene every job starts from
// (put_in/poker_box), so that a job that executes and verifies can succeed.
const char* const kCommands[] = {"put the poker in the box", "put the poker into the box",
                                 "place the poker in the box"};

bool Terminal(const std::string& status) {
  return status != "queued" && status != "planning" && status != "executing" && status != "awaiting_operator";
}

// One gateway resource sample.
struct Sample {
  double t_s = 0;
  long rss_kb = 0;
  int fds = 0;
  long long db_bytes = 0;
};

long ReadRssKb(int pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  }
  return 0;
}

int CountFds(int pid) {
  std::error_code ec;
  int n = 0;
  for (auto it = std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec);
       !ec && it != std::filesystem::directory_iterator(); it.increment(ec)) {
    ++n;
  }
  return n;
}

long long DbBytes(const std::string& db) {
  long long total = 0;
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::error_code ec;
    const auto size = std::filesystem::file_size(db + suffix, ec);
    if (!ec) total += static_cast<long long>(size);
  }
  return total;
}

// Mean of a field over the samples in [from, to) of the run's duration (fractions).
template <typename F>
double QuarterMean(const std::vector<Sample>& samples, double from, double to, F field) {
  if (samples.empty()) return 0;
  const double end = samples.back().t_s;
  double sum = 0;
  int n = 0;
  for (const Sample& s : samples) {
    if (s.t_s >= from * end && s.t_s < to * end + 1e-9) {
      sum += field(s);
      ++n;
    }
  }
  return n ? sum / n : 0;
}

// The ids of submitted jobs, shared by the client threads.
struct Submitted {
  std::mutex mu;
  std::vector<std::string> ids;
  int refused = 0;  // 429/503 answers (the queue was full): not jobs
  int errors = 0;   // transport failures or unexpected answers
};

void RunClient(const std::string& host, int port, int index, const std::atomic<bool>* stop,
               const std::atomic<int>* budget, std::atomic<int>* used, Submitted* out) {
  httplib::Client http(host, port);
  http.set_connection_timeout(5);
  http.set_read_timeout(30);
  std::mt19937 rng(1000 + index);
  while (!stop->load()) {
    if (used->fetch_add(1) >= budget->load()) break;
    const json body = {{"text", kCommands[rng() % std::size(kCommands)]}};
    auto r = http.Post("/v1/commands", body.dump(), "application/json");
    {
      std::lock_guard<std::mutex> lock(out->mu);
      if (r && r->status == 202) {
        const json j = json::parse(r->body, nullptr, false);
        if (j.is_object() && j.contains("id")) out->ids.push_back(j["id"].get<std::string>());
      } else if (r && (r->status == 429 || r->status == 503)) {
        used->fetch_sub(1);  // not a job: try again later
        ++out->refused;
      } else {
        used->fetch_sub(1);
        ++out->errors;
      }
    }
    // Clients think between commands, so the queue holds a few jobs rather than thousands.
    std::this_thread::sleep_for(std::chrono::milliseconds(200 + rng() % 600));
  }
}

// GET /v1/commands/{id}: the job's JSON, or null.
json GetJob(httplib::Client& http, const std::string& id) {
  auto r = http.Get("/v1/commands/" + id);
  if (!r || r->status != 200) return nullptr;
  json j = json::parse(r->body, nullptr, false);
  return j.is_discarded() ? json(nullptr) : j;
}

// Submits one command with the simulator's scripted expert acting (so that its outcome measures
// the stack, not the policy) and waits (bounded) for its end; returns its final JSON (null on
// failure).
json RunOneJob(httplib::Client& http, const std::string& text, double timeout_s) {
  const auto until = Clock::now() + std::chrono::duration<double>(timeout_s);
  std::string id;
  while (id.empty() && Clock::now() < until) {
    auto r = http.Post("/v1/commands", json{{"text", text}, {"action_source", "expert"}}.dump(), "application/json");
    if (r && r->status == 202) {
      id = json::parse(r->body, nullptr, false).value("id", "");
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
  }
  while (!id.empty() && Clock::now() < until) {
    json j = GetJob(http, id);
    if (j.is_object() && Terminal(j.value("status", ""))) return j;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return id.empty() ? json(nullptr) : json{{"id", id}, {"status", "timeout"}};
}

}  // namespace

int SoakMain(int argc, char** argv) {
  SoakFlags f;
  CLI::App app(
      "Runs the whole stack under load from several clients while killing a random backend service at a fixed "
      "period; checks that every job ends with a reason, that no job record is lost or duplicated, that a job after "
      "each recovery succeeds, and reports the gateway's memory, file descriptors and database growth.",
      "behact soak");
  app.add_option("--minutes", f.minutes, "how long to submit jobs")
      ->check(CLI::Range(0.1, 600.0))
      ->capture_default_str();
  app.add_option("--max-jobs", f.max_jobs, "stop submitting after this many jobs")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--clients", f.clients, "concurrent clients")->check(CLI::Range(1, 64))->capture_default_str();
  app.add_option("--fault-every-s", f.fault_every_s, "seconds between faults (0: none)")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  app.add_option("--seed", f.seed, "which service is killed when")->capture_default_str();
  app.add_option("--out", f.out, "also write the summary as JSON to this file");
  cli::AddCell(app, &f.cell, "cell config passed to every service");
  app.add_option("--log-level", f.log_level, "passed to every service")->capture_default_str();
  app.add_option("--bin-dir", f.bin_dir, "where the service binaries are (default: next to behact)");
  app.add_option("--dds-domain", f.dds_domain, "DDS domain (default: 200 + pid % 30)")->check(CLI::Range(-1, 232));
  app.add_option("--startup-timeout-s", f.startup_timeout_s, "per service")->check(CLI::Range(1, 3600));
  if (auto code = cli::Parse(app, argc, argv)) return *code;

  const std::string db =
      (std::filesystem::temp_directory_path() / ("behact-soak-" + std::to_string(getpid()) + ".db")).string();
  StackOptions o = ToolStackOptions(f.bin_dir, f.dds_domain, f.startup_timeout_s, f.cell, f.log_level);
  const std::string model = ResolveProjectPath("models/behact_cpu.pt");
  o.actor_args = std::filesystem::exists(model) ? std::vector<std::string>{"--model", model}
                                                : std::vector<std::string>{"--random-weights"};
  // Every job starts from the same scene, so every job can succeed and a failure means a fault.
  o.gateway_args = {"--db", db, "--log-level", f.log_level, "--reset-scene-per-job", "put_in/poker_box"};

  BlockStopSignals();
  Stack stack(o);
  if (Status s = stack.Start(); !s.ok()) {
    std::fprintf(stderr, "soak: the stack did not start: %s\n", s.message().c_str());
    return 1;
  }
  const std::string gateway = stack.addresses().gateway;
  const std::string host = gateway.substr(0, gateway.rfind(':'));
  const int port = std::atoi(gateway.c_str() + gateway.rfind(':') + 1);
  std::fprintf(stderr, "soak: stack ready at http://%s; %d clients for %.1f min or %d jobs, a fault every %.0f s\n",
               gateway.c_str(), f.clients, f.minutes, f.max_jobs, f.fault_every_s);

  std::atomic<bool> stop{false};
  std::atomic<int> budget{f.max_jobs}, used{0};
  Submitted submitted;
  std::vector<std::thread> clients;
  for (int i = 0; i < f.clients; ++i) {
    clients.emplace_back(RunClient, host, port, i, &stop, &budget, &used, &submitted);
  }

  // The main thread owns the Stack: it samples, injects faults and supervises.
  const char* const kVictims[] = {"behact-sim", "behact-bridge", "behact-actor", "behact-brain"};
  std::mt19937 rng(f.seed);
  httplib::Client http(host, port);
  http.set_read_timeout(30);
  const auto t0 = Clock::now();
  const auto deadline = t0 + std::chrono::duration<double>(f.minutes * 60.0);
  auto next_fault = t0 + std::chrono::duration<double>(f.fault_every_s > 0 ? f.fault_every_s : 1e9);
  auto next_sample = t0;
  std::vector<Sample> samples;
  struct Fault {
    std::string service;
    double t_s;
    std::string recovery_status, recovery_id, recovery_error;
  };
  std::vector<Fault> faults;
  std::vector<std::string> recovery_ids;
  bool interrupted = false;
  while (Clock::now() < deadline && used.load() < f.max_jobs) {
    if (StopSignalWithin(100)) {
      interrupted = true;
      break;
    }
    const auto now = Clock::now();
    const double t_s = std::chrono::duration<double>(now - t0).count();
    if (now >= next_sample) {
      const int pid = stack.Pid("behact-gateway");
      if (pid > 0) samples.push_back({t_s, ReadRssKb(pid), CountFds(pid), DbBytes(db)});
      next_sample = now + std::chrono::seconds(5);
    }
    if (now >= next_fault) {
      const std::string victim = kVictims[rng() % std::size(kVictims)];
      std::fprintf(stderr, "soak: t=%.0f s: killing %s\n", t_s, victim.c_str());
      stack.Kill(victim, SIGKILL);
      // Wait for the supervisor to see the exit and restart the service, then prove the stack
      // works again with one job of our own.
      for (int i = 0; i < 50 && stack.Pid(victim) != 0; ++i) {
        if (!stack.Supervise(true)) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      if (!stack.Supervise(true)) {
        interrupted = true;
        break;
      }
      Fault fault{victim, t_s, "", "", ""};
      // As a client would after an outage: wait (bounded) until the gateway says it is ready
      // again (every service a job needs, the arm included), then run one job.
      const auto ready_until = Clock::now() + std::chrono::seconds(60);
      while (Clock::now() < ready_until) {
        auto r = http.Get("/readyz");
        if (r && r->status == 200) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
      }
      const json r = RunOneJob(http, "put the poker in the box", 180);
      fault.recovery_status = r.is_object() ? r.value("status", "") : "no answer";
      fault.recovery_id = r.is_object() ? r.value("id", "") : "";
      if (r.is_object() && r["error"].is_object()) fault.recovery_error = r["error"].value("message", "");
      if (!fault.recovery_id.empty()) recovery_ids.push_back(fault.recovery_id);
      std::fprintf(stderr, "soak: recovery job after killing %s: %s %s\n", victim.c_str(),
                   fault.recovery_status.c_str(), fault.recovery_error.c_str());
      faults.push_back(fault);
      next_fault = Clock::now() + std::chrono::duration<double>(f.fault_every_s);
    }
    if (!stack.Supervise(true)) {
      interrupted = true;
      break;
    }
  }
  stop = true;
  for (std::thread& t : clients) t.join();

  // Every submitted job must end: wait (bounded) while the queue drains.
  std::vector<std::string> ids;
  {
    std::lock_guard<std::mutex> lock(submitted.mu);
    ids = submitted.ids;
  }
  std::map<std::string, json> final_jobs;
  const auto drain_until = Clock::now() + std::chrono::minutes(10);
  // One pass even when interrupted, so that the summary says what became of each job.
  for (bool first = true; first || (!interrupted && Clock::now() < drain_until); first = false) {
    bool all_terminal = true;
    for (const std::string& id : ids) {
      if (final_jobs.count(id) && Terminal(final_jobs[id].value("status", ""))) continue;
      json j = GetJob(http, id);
      if (j.is_object()) final_jobs[id] = j;
      if (!j.is_object() || !Terminal(j.value("status", ""))) all_terminal = false;
    }
    if (all_terminal) break;
    if (StopSignalWithin(1000) || !stack.Supervise(true)) interrupted = true;
  }
  const int gateway_pid = stack.Pid("behact-gateway");
  if (gateway_pid > 0) {
    samples.push_back({std::chrono::duration<double>(Clock::now() - t0).count(), ReadRssKb(gateway_pid),
                       CountFds(gateway_pid), DbBytes(db)});
  }
  stack.Stop();

  // The checks.
  int missing = 0, not_terminal = 0, without_reason = 0;
  std::map<std::string, int> by_status, by_reason;
  for (const std::string& id : ids) {
    auto it = final_jobs.find(id);
    if (it == final_jobs.end()) {
      ++missing;
      continue;
    }
    const std::string status = it->second.value("status", "");
    ++by_status[status];
    if (!Terminal(status)) ++not_terminal;
    if (status != "succeeded") {
      // The reason: the error's code, or for `executed` (not verified) the failed check's error.
      const json& err = it->second["error"];
      const json& check = it->second["check"];
      std::string code = err.is_object() ? err.value("code", "") : "";
      if (code.empty() && status == "executed" && check.is_object() && check.contains("error")) {
        code = "not_verified";
      }
      if (code.empty()) ++without_reason;
      ++by_reason[code.empty() ? "(none)" : code];
    }
  }
  // The database after the stack stopped: every job exactly once, nothing else.
  int db_rows = 0, db_duplicates = 0, db_unknown = 0, db_lost = 0;
  {
    sqlite3* handle = nullptr;
    if (sqlite3_open_v2(db.c_str(), &handle, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
      std::map<std::string, int> rows;
      sqlite::Statement q(handle, "SELECT id FROM jobs");
      while (q.ok() && q.Step() == SQLITE_ROW) ++rows[q.ColText(0)];
      std::set<std::string> expected(ids.begin(), ids.end());
      expected.insert(recovery_ids.begin(), recovery_ids.end());
      for (const auto& [id, n] : rows) {
        db_rows += n;
        if (n > 1) ++db_duplicates;
        if (!expected.count(id)) ++db_unknown;
      }
      for (const std::string& id : expected) db_lost += rows.count(id) ? 0 : 1;
    } else {
      db_lost = static_cast<int>(ids.size());
    }
    sqlite3_close(handle);
  }
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db + suffix);
  int recoveries_failed = 0;
  for (const Fault& fault : faults) recoveries_failed += fault.recovery_status == "succeeded" ? 0 : 1;

  const auto rss = [](const Sample& s) { return static_cast<double>(s.rss_kb); };
  const auto fds = [](const Sample& s) { return static_cast<double>(s.fds); };
  const auto dbb = [](const Sample& s) { return static_cast<double>(s.db_bytes); };
  const double rss_first = QuarterMean(samples, 0, 0.25, rss), rss_last = QuarterMean(samples, 0.75, 1.0, rss);
  const double rss_growth = rss_first > 0 ? rss_last / rss_first - 1.0 : 0;
  const double fds_first = QuarterMean(samples, 0, 0.25, fds), fds_last = QuarterMean(samples, 0.75, 1.0, fds);
  const double db_first = QuarterMean(samples, 0, 0.25, dbb), db_last = QuarterMean(samples, 0.75, 1.0, dbb);
  const double minutes = samples.empty() ? 0 : samples.back().t_s / 60.0;

  json summary = {{"minutes", minutes},
                  {"clients", f.clients},
                  {"jobs", ids.size()},
                  {"refused_submissions", submitted.refused},
                  {"submission_errors", submitted.errors},
                  {"by_status", by_status},
                  {"failure_reasons", by_reason},
                  {"missing", missing},
                  {"not_terminal", not_terminal},
                  {"without_reason", without_reason},
                  {"db_rows", db_rows},
                  {"db_duplicates", db_duplicates},
                  {"db_unknown", db_unknown},
                  {"db_lost", db_lost},
                  {"faults", faults.size()},
                  {"recoveries_failed", recoveries_failed},
                  {"gateway_rss_kb_first_quarter", rss_first},
                  {"gateway_rss_kb_last_quarter", rss_last},
                  {"gateway_rss_growth", rss_growth},
                  {"gateway_fds_first_quarter", fds_first},
                  {"gateway_fds_last_quarter", fds_last},
                  {"db_bytes_first_quarter", db_first},
                  {"db_bytes_last_quarter", db_last},
                  {"interrupted", interrupted}};
  json fault_list = json::array();
  for (const Fault& fault : faults) {
    fault_list.push_back({{"service", fault.service},
                          {"t_s", fault.t_s},
                          {"recovery", fault.recovery_status},
                          {"recovery_error", fault.recovery_error}});
  }
  summary["fault_list"] = fault_list;
  if (!f.out.empty()) std::ofstream(f.out) << summary.dump(2) << "\n";
  std::printf("%s\n", summary.dump().c_str());

  const bool ok = !interrupted && !ids.empty() && missing == 0 && not_terminal == 0 && without_reason == 0 &&
                  db_duplicates == 0 && db_unknown == 0 && db_lost == 0 && recoveries_failed == 0 && rss_growth < 0.10;
  std::printf(
      "soak_jobs=%zu soak_lost=%d soak_duplicated=%d soak_not_terminal=%d soak_without_reason=%d faults=%zu "
      "recoveries_failed=%d gateway_rss_growth=%.3f fds=%.0f->%.0f db_bytes=%.0f->%.0f %s\n",
      ids.size(), missing + db_lost, db_duplicates, not_terminal, without_reason, faults.size(), recoveries_failed,
      rss_growth, fds_first, fds_last, db_first, db_last, ok ? "PASS" : "FAIL");
  return ok ? 0 : 1;
}

}  // namespace behact::tools
