// behact-gateway: the HTTP API, the job orchestrator and the web client.
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/orchestrator.h"
#include "gateway/request_policy.h"
#include "services/common/cell_config.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/grpc_security.h"
#include "services/common/log.h"
#include "services/common/process.h"
#include "services/common/secrets.h"

namespace {

using behact::Status;
using behact::StatusOr;

// NAME=BRIDGE_HOST:PORT[,SIM_HOST:PORT]
StatusOr<behact::gateway::CellEndpoint> ParseCellEndpoint(const std::string& spec) {
  const size_t eq = spec.find('=');
  const std::string expected = "expected NAME=BRIDGE_HOST:PORT[,SIM_HOST:PORT], got '" + spec + "'";
  if (eq == std::string::npos || eq == 0) return behact::InvalidArgumentError(expected);
  behact::gateway::CellEndpoint cell;
  cell.name = spec.substr(0, eq);
  if (cell.name.size() > 64 || cell.name.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                                           "0123456789-_.") != std::string::npos) {
    return behact::InvalidArgumentError("a cell's name is 1 to 64 letters, digits, '-', '_' or '.'; got '" +
                                        cell.name + "'");
  }
  const std::string rest = spec.substr(eq + 1);
  const size_t comma = rest.find(',');
  cell.bridge = rest.substr(0, comma);
  if (comma != std::string::npos) cell.sim = rest.substr(comma + 1);
  const auto valid = [](const std::string& address) {
    const size_t colon = address.rfind(':');
    return colon != std::string::npos && colon > 0 && colon + 1 < address.size() &&
           address.find_first_not_of("0123456789", colon + 1) == std::string::npos;
  };
  if (!valid(cell.bridge) || (comma != std::string::npos && !valid(cell.sim))) {
    return behact::InvalidArgumentError(expected);
  }
  return cell;
}

// HOSTNAME-PID: unique among the gateways of a fleet unless two share a host name and a pid.
std::string DefaultGatewayId() {
  char host[256] = {};
  if (gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') std::snprintf(host, sizeof(host), "gateway");
  return std::string(host) + "-" + std::to_string(getpid());
}

}  // namespace

int main(int argc, char** argv) {
  using namespace behact::gateway;
  namespace cli = behact::cli;
  std::string listen = "127.0.0.1:8080", db = "behact-gateway.db", log_level = "info";
  std::string web_dir, action_source = "actor", cell_file;
  OrchestratorOptions opts;
  opts.endpoints = {"127.0.0.1:50051", "127.0.0.1:50052", "127.0.0.1:50054", ""};
  HttpOptions http;

  CLI::App app("The HTTP API, the job orchestrator and the web client.", "behact-gateway");
  cli::AddListen(app, &listen, "HTTP");
  app.add_option("--brain", opts.endpoints.brain, "brain service")->type_name("HOST:PORT")->capture_default_str();
  app.add_option("--actor", opts.endpoints.actor,
                 "actor service: one address, a comma list of replicas, or a gRPC name such as dns:///HOST:PORT "
                 "(calls are balanced over every address)")
      ->type_name("TARGET")
      ->capture_default_str();
  app.add_option("--bridge", opts.endpoints.bridge, "robot bridge service")
      ->type_name("HOST:PORT")
      ->capture_default_str();
  app.add_option("--sim", opts.endpoints.sim, "simulator's SimControl (default: none)")->type_name("HOST:PORT");
  std::vector<std::string> cell_endpoints;
  auto* cells_option =
      app.add_option("--cell-endpoint", cell_endpoints,
                     "a cell this gateway drives, repeatable (instead of --bridge and --sim: one cell named default)")
          ->type_name("NAME=BRIDGE_HOST:PORT[,SIM_HOST:PORT]");
  opts.gateway_id = DefaultGatewayId();
  app.add_option("--gateway-id", opts.gateway_id, "this gateway's name in cell leases and job records")
      ->type_name("ID")
      ->envname("BEHACT_GATEWAY_ID")
      ->capture_default_str();
  cli::AddPositive(app, "--lease-timeout-ms", &opts.lease_timeout_ms,
                   "a cell lease not renewed for this long expires: another gateway fails its job");
  cli::OneOf(app.add_option("--action-source", action_source, "where actions come from (expert needs --sim)"),
             {"actor", "expert"})
      ->capture_default_str();
  app.add_option("--reset-scene-per-job", opts.reset_scene_variation,
                 "SimControl.ResetScene(VARIATION, --seed) before every job")
      ->type_name("VARIATION");
  app.add_option("--seed", opts.seed, "scene seed for --reset-scene-per-job")
      ->check(cli::NonNegative())
      ->capture_default_str();
  app.add_option("--corrections-dir", opts.corrections_dir,
                 "record expert-sourced jobs there as behact-demos/1 episodes")
      ->type_name("DIR");
  app.add_option("--record-dir", opts.record_dir,
                 "the bridge records every executed job as DIR/<job id>.mcap (the bridge needs the same --record-dir)")
      ->type_name("DIR");
  auto* db_option = app.add_option("--db", db, "SQLite job database")->type_name("PATH")->capture_default_str();
  std::string db_url;
  auto* db_url_option =
      app.add_option("--db-url", db_url, "PostgreSQL job database instead of --db (postgresql://USER@HOST:PORT/DB)")
          ->type_name("URL")
          ->envname("BEHACT_DB_URL");
  app.add_option("--token", http.token, "require 'Authorization: Bearer TOKEN' on /v1")
      ->type_name("TOKEN")
      ->envname("BEHACT_API_TOKEN");
  std::string token_file;
  app.add_option("--token-file", token_file,
                 "like --token, TOKEN read from PATH (whitespace trimmed; the file must not be readable by others)")
      ->type_name("PATH");
  bool insecure_no_token = false;
  app.add_flag("--insecure-no-token", insecure_no_token,
               "serve a non-loopback --listen address without a token (anyone who reaches it can move the arm)");
  app.add_option("--allowed-host", http.allowed_hosts,
                 "a Host name this gateway answers to, NAME or NAME:PORT, repeatable (default: localhost, 127.0.0.1, "
                 "[::1] and the --listen address)")
      ->type_name("NAME");
  app.add_option("--cors-origin", http.cors_origins,
                 "a foreign origin allowed to call the API from a browser, repeatable; '*' allows any (default: none)")
      ->type_name("ORIGIN");
  auto* tls_cert = app.add_option("--tls-cert", http.tls_cert_file, "serve HTTPS only, with this PEM certificate chain")
                       ->type_name("PATH")
                       ->check(CLI::ExistingFile);
  auto* tls_key = app.add_option("--tls-key", http.tls_key_file, "the PEM private key of --tls-cert")
                      ->type_name("PATH")
                      ->check(CLI::ExistingFile);
  tls_cert->needs(tls_key);
  tls_key->needs(tls_cert);
  behact::grpc_security::Options grpc_security;
  behact::grpc_security::AddClientFlags(app, &grpc_security);
  cli::AddPositive(app, "--queue-capacity", &opts.queue_capacity, "jobs that may wait for the arm");
  app.add_option("--web-dir", web_dir, "web client files (default gateway/web under the project root)")
      ->type_name("DIR");
  cli::AddCell(app, &cell_file,
               "cell file: its workspace and voxel grid for supervised jobs (default configs/cell.json)");
  cli::AddPositive(app, "--supervision-timeout-ms", &opts.supervision_timeout_ms,
                   "a supervised job's step not decided for this long fails the job");
  cli::AddLogLevel(app, &log_level);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  opts.action_source = ParseActionSource(action_source).value_or(ActionSource::kActor);
  const auto bad_flag = [](const std::string& message) { return cli::BadFlag("behact-gateway", message); };
  const auto [host, port] = cli::SplitHostPort(listen);
  if (opts.action_source == ActionSource::kExpert && opts.endpoints.sim.empty() && cell_endpoints.empty()) {
    return bad_flag("--action-source expert needs --sim");
  }
  for (const std::string& spec : cell_endpoints) {
    auto cell = ParseCellEndpoint(spec);
    if (!cell.ok()) return bad_flag("--cell-endpoint: " + cell.status().message());
    for (const CellEndpoint& other : opts.cells) {
      if (other.name == cell->name) return bad_flag("--cell-endpoint: cell '" + cell->name + "' is given twice");
    }
    opts.cells.push_back(*cell);
  }
  if (cells_option->count() > 0 && (app.count("--bridge") > 0 || app.count("--sim") > 0)) {
    return bad_flag("--cell-endpoint and --bridge/--sim exclude each other");
  }
  if (opts.action_source == ActionSource::kExpert && !opts.cells.empty() &&
      std::none_of(opts.cells.begin(), opts.cells.end(), [](const CellEndpoint& c) { return !c.sim.empty(); })) {
    return bad_flag("--action-source expert needs a cell with a sim");
  }
  if (opts.lease_timeout_ms < 4 * opts.poll_interval_ms) {
    return bad_flag("--lease-timeout-ms must be at least " + std::to_string(4 * opts.poll_interval_ms));
  }
  if (db_option->count() > 0 && db_url_option->count() > 0) {
    return bad_flag("--db and --db-url (or BEHACT_DB_URL) exclude each other");
  }
  if (db_url_option->count() > 0 && !IsPostgresUrl(db_url)) {
    return bad_flag("--db-url: expected a URL starting with postgresql:// or postgres://");
  }
  if (!token_file.empty() && !http.token.empty()) {
    return bad_flag("--token-file and --token (or BEHACT_API_TOKEN) exclude each other");
  }
  if (!token_file.empty()) {
    auto token = behact::ReadSecretFile(token_file);
    if (!token.ok()) return bad_flag("--token-file: " + token.status().message());
    http.token = std::move(*token);
  } else if (!http.token.empty()) {
    if (auto s = behact::CheckSecret(http.token, "the token"); !s.ok()) return bad_flag(s.message());
  }
  if (http.token.empty() && !behact::IsLoopbackAddress(host) && !insecure_no_token) {
    std::fprintf(stderr,
                 "behact-gateway: refusing to serve %s without a token: set one with --token-file PATH (or --token, "
                 "BEHACT_API_TOKEN), or pass --insecure-no-token\n",
                 listen.c_str());
    return 2;
  }
  auto grpc_credentials = behact::grpc_security::Credentials::Load(grpc_security);
  if (!grpc_credentials.ok()) return bad_flag(grpc_credentials.status().message());
  opts.grpc_credentials = *grpc_credentials;
  if (auto s = behact::log::Init("gateway", log_level); !s.ok()) return bad_flag(s.message());
  http.web_dir = behact::ResolveProjectPath(web_dir.empty() ? "gateway/web" : web_dir);
  {
    // A named cell file must load; without one, supervised jobs are refused while it is missing.
    auto cell_config = behact::LoadCellConfig(cell_file.empty() ? behact::DefaultCellConfigPath() : cell_file);
    if (cell_config.ok()) {
      opts.cell_config = std::make_shared<const behact::CellConfig>(std::move(*cell_config));
    } else if (!cell_file.empty()) {
      return bad_flag("--cell: " + cell_config.status().message());
    } else {
      behact::log::Warn("cell_file_missing", {{"error", cell_config.status().message()},
                                              {"effect", "supervised jobs are refused"}});
    }
  }

  // Signals are taken by one thread with sigwait; block them everywhere else first.
  behact::process::BlockShutdownSignals();

  const std::string db_location = db_url_option->count() > 0 ? db_url : db;
  auto store = OpenJobStore(db_location);
  if (!store.ok()) {
    std::fprintf(stderr, "behact-gateway: %s\n", store.status().message().c_str());
    return 1;
  }
  // The one gateway of an unshared database ends what its last run left; in a fleet, jobs of a
  // gateway that stopped are failed by the others when its leases expire.
  if (!(*store)->shared()) {
    auto marked = (*store)->MarkInFlightFailed("gateway restarted");
    if (!marked.ok()) {
      std::fprintf(stderr, "behact-gateway: %s\n", marked.status().message().c_str());
      return 1;
    }
    if (*marked > 0) behact::log::Warn("jobs_marked_failed", {{"count", *marked}, {"reason", "gateway restarted"}});
  }

  Metrics metrics;
  Orchestrator orch(opts, store->get(), &metrics);
  HttpApi api(&orch, &metrics, http);
  auto bound = api.Bind(host, port);
  if (!bound.ok()) {
    std::fprintf(stderr, "behact-gateway: %s\n", bound.status().message().c_str());
    return 1;
  }
  if (Status started = orch.Start(); !started.ok()) {
    std::fprintf(stderr, "behact-gateway: %s\n", started.message().c_str());
    return 1;
  }
  std::thread signal_thread([&] {
    const int sig = behact::process::WaitForShutdownSignal();
    behact::log::Info("shutdown", {{"signal", sig}});
    orch.Stop(std::chrono::milliseconds(10000));
    api.Stop();
  });
  if (http.token.empty() && !behact::IsLoopbackAddress(host)) {
    behact::log::Warn("insecure_no_token",
                      {{"address", host + ":" + std::to_string(*bound)},
                       {"message",
                        "INSECURE: serving a non-loopback address without a token; anyone who can reach "
                        "it can move the arm (--insecure-no-token)"}});
  }
  behact::log::Info("serving", {{"address", host + ":" + std::to_string(*bound)}, {"db", JobStoreName(db_location)}});
  behact::process::AnnounceListening(host, *bound);
  api.Serve();
  // Serve returned: either a signal stopped us, or the listener failed.
  if (signal_thread.joinable()) {
    pthread_kill(signal_thread.native_handle(), SIGTERM);
    signal_thread.join();
  }
  return 0;
}
