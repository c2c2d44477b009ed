#pragma once
/// A private PostgreSQL server for a test: initdb into a fresh temporary folder, then `postgres`
/// on a free loopback port with fsync off; the destructor stops it and removes the folder.
/// Header-only; needs the server binaries (Debian's `postgresql` package) at run time and
/// behact_common (ChildProcess) at link time.
///
///   auto server = behact::testing::PostgresServer::Start();
///   if (server.status().code() == behact::StatusCode::kNotFound) GTEST_SKIP() << server.status().message();
///   ASSERT_TRUE(server.ok()) << server.status().ToString();
///   OpenJobStore((*server)->url());  // postgresql://behact@127.0.0.1:<port>/postgres
///
/// PostgreSQL refuses to run as root: as root, initdb and the server run as the `postgres` user
/// (`nobody` where there is none) through setpriv, and the folder belongs to that user. The
/// server gets SIGINT when the thread that started it dies.
///
/// Thread safety: one thread drives the object; url() and port() may be read from any thread.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#include "services/common/child_process.h"
#include "services/common/status.h"

namespace behact::testing {
namespace postgres_server_internal {

inline bool IsExecutable(const std::string& path) { return ::access(path.c_str(), X_OK) == 0; }

inline bool HasServer(const std::string& dir) {
  return !dir.empty() && IsExecutable(dir + "/initdb") && IsExecutable(dir + "/postgres");
}

// `name`'s path in $PATH, "" when it is not there.
inline std::string FindInPath(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/bin:/bin";
  size_t begin = 0;
  while (begin <= dirs.size()) {
    size_t end = dirs.find(':', begin);
    if (end == std::string::npos) end = dirs.size();
    const std::string candidate = dirs.substr(begin, end - begin) + "/" + name;
    if (end > begin && IsExecutable(candidate)) return candidate;
    begin = end + 1;
  }
  return "";
}

// The output of `argv` run to its end (stdout and stderr), or an error naming it and its exit.
inline StatusOr<std::string> RunToEnd(const std::vector<std::string>& argv, const std::string& name) {
  process::ChildProcess child;
  process::ChildOptions options;
  options.name = name;
  options.forward_output = false;
  options.keep_output = true;
  options.merge_stderr = true;
  BEHACT_RETURN_IF_ERROR(child.Start(argv, options));
  const int code = child.Wait();
  if (code != 0) {
    return UnavailableError(name + " failed (exit code " + std::to_string(code) + "):\n" + child.Output());
  }
  return child.Output();
}

// A loopback TCP port free at the time of asking (bound to port 0, read, closed).
inline StatusOr<int> FreeLoopbackPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return InternalError("socket failed");
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof(address);
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0;
  ::close(fd);
  if (!ok) return InternalError("cannot bind a loopback port");
  return static_cast<int>(ntohs(address.sin_port));
}

}  // namespace postgres_server_internal

/// The folder holding initdb and postgres: `pg_config --bindir` when it has both (on Debian it
/// may name the client's only), else the newest /usr/lib/postgresql/<major>/bin, else $PATH.
/// NOT_FOUND, naming the package to install, when there is none.
inline StatusOr<std::string> FindPostgresBinDir() {
  namespace internal = postgres_server_internal;
  const std::string pg_config = internal::FindInPath("pg_config");
  if (!pg_config.empty()) {
    auto out = internal::RunToEnd({pg_config, "--bindir"}, "pg_config");
    if (out.ok()) {
      std::string dir = *out;
      while (!dir.empty() && (dir.back() == '\n' || dir.back() == ' ')) dir.pop_back();
      if (internal::HasServer(dir)) return dir;
    }
  }
  std::vector<std::pair<long, std::string>> majors;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/usr/lib/postgresql", ec)) {
    const std::string version = entry.path().filename().string();
    char* end = nullptr;
    const long major = std::strtol(version.c_str(), &end, 10);
    if (end != version.c_str() && *end == '\0') majors.emplace_back(major, entry.path().string() + "/bin");
  }
  std::sort(majors.rbegin(), majors.rend());
  for (const auto& [major, dir] : majors) {
    if (internal::HasServer(dir)) return dir;
  }
  const std::string initdb = internal::FindInPath("initdb");
  if (!initdb.empty()) {
    const std::string dir = std::filesystem::path(initdb).parent_path().string();
    if (internal::HasServer(dir)) return dir;
  }
  return NotFoundError(
      "PostgreSQL server binaries (initdb, postgres) not found: install the Debian package postgresql "
      "(scripts/install-deps)");
}

class PostgresServer {
 public:
  /// Creates the cluster (superuser `behact`, trust authentication, UTF8) and starts the server,
  /// waiting up to `timeout` for it to accept connections. NOT_FOUND when the binaries are
  /// missing (skip the test then); UNAVAILABLE, with the server's log, when it does not come up.
  static StatusOr<std::unique_ptr<PostgresServer>> Start(std::chrono::milliseconds timeout = std::chrono::seconds(30)) {
    namespace internal = postgres_server_internal;
    BEHACT_ASSIGN_OR_RETURN(std::string bin_dir, FindPostgresBinDir());
    std::unique_ptr<PostgresServer> server(new PostgresServer(std::move(bin_dir)));
    BEHACT_RETURN_IF_ERROR(server->MakeFolder());
    BEHACT_RETURN_IF_ERROR(
        internal::RunToEnd(server->AsServerUser({server->bin_dir_ + "/initdb", "-D", server->data_dir(), "-U", "behact",
                                                 "--auth=trust", "-E", "UTF8", "--no-locale", "--no-sync"}),
                           "initdb")
            .status());
    // The port is free when asked for but may be taken before postgres binds it: ask again.
    Status launched = UnavailableError("postgres was not started");
    for (int attempt = 0; attempt < 5; ++attempt) {
      BEHACT_ASSIGN_OR_RETURN(int port, internal::FreeLoopbackPort());
      launched = server->Launch(port, timeout);
      if (launched.ok() || server->Log().find("could not bind") == std::string::npos) break;
    }
    BEHACT_RETURN_IF_ERROR(launched);
    return server;
  }

  /// Stops the server and removes its folder.
  ~PostgresServer() {
    Stop();
    std::error_code ec;
    if (!dir_.empty()) std::filesystem::remove_all(dir_, ec);
  }
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  /// postgresql://behact@127.0.0.1:<port>/postgres
  std::string url() const { return url("postgres"); }
  /// The URL of database `dbname` on this server.
  std::string url(const std::string& dbname) const {
    return "postgresql://behact@127.0.0.1:" + std::to_string(port_) + "/" + dbname;
  }
  int port() const { return port_; }

  /// Stops the server, keeping its data for Restart: SIGINT (PostgreSQL's fast shutdown, which
  /// ends open sessions; SIGTERM would wait for them to leave), SIGKILL after 10 s.
  void Stop() {
    if (!child_) return;
    if (child_->Running()) {
      child_->Signal(SIGINT);
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (child_->Running() && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
    child_->Stop(std::chrono::milliseconds(0));  // SIGKILL if it is still there; joins the log reader
  }

  /// Starts the stopped server again, on the same port and data.
  Status Restart(std::chrono::milliseconds timeout = std::chrono::seconds(30)) { return Launch(port_, timeout); }

  /// The running (or last) server's log.
  std::string Log() const { return child_ ? child_->Output() : std::string(); }

  /// The cluster's folder (under it: data/, the socket).
  const std::string& dir() const { return dir_; }

 private:
  explicit PostgresServer(std::string bin_dir) : bin_dir_(std::move(bin_dir)) {}

  std::string data_dir() const { return dir_ + "/data"; }

  Status MakeFolder() {
    std::error_code ec;
    std::filesystem::path tmp = std::filesystem::temp_directory_path(ec);
    if (ec) tmp = "/tmp";
    std::string pattern = (tmp / "behact_pg_XXXXXX").string();
    if (::mkdtemp(pattern.data()) == nullptr) return InternalError("mkdtemp " + pattern + " failed");
    dir_ = pattern;
    if (::geteuid() != 0) return Status::Ok();
    const passwd* user = ::getpwnam("postgres");
    if (user == nullptr) user = ::getpwnam("nobody");
    if (user == nullptr) return FailedPreconditionError("running as root, and neither user postgres nor nobody exists");
    setpriv_ = postgres_server_internal::FindInPath("setpriv");
    if (setpriv_.empty())
      return FailedPreconditionError("running as root needs setpriv (util-linux) to drop to " +
                                     std::string(user->pw_name));
    uid_ = user->pw_uid;
    gid_ = user->pw_gid;
    if (::chown(dir_.c_str(), uid_, gid_) != 0) return InternalError("chown " + dir_ + " failed");
    return Status::Ok();
  }

  // `argv` as the user the server runs as: unchanged unless we are root.
  std::vector<std::string> AsServerUser(std::vector<std::string> argv) const {
    if (setpriv_.empty()) return argv;
    std::vector<std::string> wrapped = {setpriv_,
                                        "--reuid=" + std::to_string(uid_),
                                        "--regid=" + std::to_string(gid_),
                                        "--clear-groups",
                                        "--pdeathsig",
                                        "INT",
                                        "--"};
    wrapped.insert(wrapped.end(), argv.begin(), argv.end());
    return wrapped;
  }

  Status Launch(int port, std::chrono::milliseconds timeout) {
    Stop();
    port_ = port;
    child_ = std::make_unique<process::ChildProcess>();
    process::ChildOptions options;
    options.name = "postgres";
    options.forward_output = false;
    options.keep_output = true;
    options.merge_stderr = true;
    BEHACT_RETURN_IF_ERROR(
        child_->Start(AsServerUser({bin_dir_ + "/postgres", "-D", data_dir(), "-k", dir_, "-c",
                                    "listen_addresses=127.0.0.1", "-p", std::to_string(port), "-c", "fsync=off"}),
                      options));
    auto ready = child_->WaitForLine(
        [](const std::string& line) {
          return line.find("database system is ready to accept connections") != std::string::npos;
        },
        timeout);
    if (ready.ok()) return Status::Ok();
    Stop();
    return UnavailableError("postgres on port " + std::to_string(port) + " did not start: " + ready.status().message() +
                            "; its log:\n" + Log());
  }

  std::string bin_dir_;
  std::string dir_;
  std::string setpriv_;  // set when running as root
  uid_t uid_ = 0;
  gid_t gid_ = 0;
  int port_ = 0;
  std::unique_ptr<process::ChildProcess> child_;
};

}  // namespace behact::testing
