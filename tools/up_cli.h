#pragma once
/// `behact up`: the whole stack on loopback in one command. Starts behact-sim,
/// behact-bridge, behact-actor, behact-brain and behact-gateway (from the directory of
/// the running binary) as child processes, each on `--listen 127.0.0.1:0` (the gateway on
/// `--http-port`), reads the `LISTENING 127.0.0.1:<port>` line each prints, waits until
/// each is healthy (grpc.health.v1 Check; the gateway's /healthz), and prints
/// `ready http://127.0.0.1:<port>`. Every gRPC call in the stack carries a shared token: a new
/// random one in a private run folder (mode 0600, removed at exit) unless --grpc-token-file
/// names one. A child that dies is restarted on its old port
/// (unless --no-restart). SIGINT/SIGTERM drain and stop all of them (gateway first), exit 0.
/// A missing binary is named and the exit code is 1; bad flags exit 2.
///
/// The start/health/stop part is `Stack`, also used by `behact eval`.

#include <memory>
#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::tools {

int UpMain(int argc, char** argv);

/// What `Stack` starts. Every service listens on 127.0.0.1 (port 0, the gateway on `http_port`).
struct StackOptions {
  /// Where behact-sim, -bridge, -actor, -brain and -gateway are; empty = next to the running binary.
  std::string bin_dir;
  /// The gateway's HTTP port; 0 = ephemeral.
  int http_port = 8080;
  /// DDS domain shared by sim and bridge.
  int dds_domain = 0;
  /// Per service: LISTENING line plus health.
  int startup_timeout_s = 180;
  /// Passed to sim, bridge, actor and brain (e.g. --cell, --log-level).
  std::vector<std::string> common_args;
  /// A token file (services/common/secrets.h) given to every service and to the gateway as
  /// --grpc-token-file, so that every gRPC call in the stack carries it; empty: no token.
  std::string grpc_token_file;
  /// Extra arguments per service (the gateway also gets --brain/--actor/--bridge/--sim).
  std::vector<std::string> sim_args, bridge_args, actor_args, brain_args, gateway_args;
};

/// The options of a stack a tool starts for one run (`behact eval`, `behact soak`): ephemeral ports,
/// DDS domain `dds_domain` (negative: 200 + pid % 30), `--cell` when given and `--log-level` for
/// sim, bridge, actor and brain.
StackOptions ToolStackOptions(const std::string& bin_dir, int dds_domain, int startup_timeout_s,
                              const std::string& cell, const std::string& log_level);

/// "127.0.0.1:<port>" of each running service.
struct StackAddresses {
  std::string sim, bridge, actor, brain, gateway;
};

/// The five services as supervised child processes. Each child gets SIGTERM when the
/// thread that started it exits (PR_SET_PDEATHSIG), so create, start and stop a Stack from
/// one long-lived thread (normally the main thread). Call `BlockStopSignals()` first, before
/// any other thread exists, so that SIGINT/SIGTERM interrupt the waits instead of killing
/// the process. Not thread-safe.
class Stack {
 public:
  explicit Stack(StackOptions options);
  ~Stack();  ///< Stop()
  Stack(const Stack&) = delete;
  Stack& operator=(const Stack&) = delete;

  /// Starts sim, bridge, actor, brain (each healthy before the next), then the gateway.
  /// NOT_FOUND naming every missing binary; CANCELLED when SIGINT/SIGTERM arrived while
  /// waiting; UNAVAILABLE naming the service that exited or never became healthy. On any
  /// error what was started is stopped again.
  Status Start();
  /// Reaps children that exited (logging each to stderr) and, when `restart`, restarts them on
  /// their old port (at most 20 times each). Returns false when SIGINT/SIGTERM arrived while
  /// waiting for a restarted child. Returns at once when nothing exited.
  bool Supervise(bool restart);
  /// Stops the gateway first (it drains its running job), then brain, actor, bridge, sim;
  /// SIGKILL after 15 s each. Idempotent.
  void Stop();
  const StackAddresses& addresses() const;
  /// The process id of service `name` ("behact-sim", ..., "behact-gateway"); 0 when it is not running.
  int Pid(const std::string& name) const;
  /// Sends `signal` to service `name` (fault injection: Supervise() restarts it). False when
  /// no such service runs.
  bool Kill(const std::string& name, int signal);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Restores the default SIGINT/SIGTERM dispositions and blocks them (and SIGCHLD) in the
/// calling thread; threads created afterwards inherit the mask.
void BlockStopSignals();
/// Waits up to `ms` milliseconds; true (the signal consumed) when SIGINT or SIGTERM is pending.
/// Needs BlockStopSignals().
bool StopSignalWithin(int ms);

}  // namespace behact::tools
