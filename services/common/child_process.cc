#include "services/common/child_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <thread>

namespace behact::process {
namespace {

using Clock = std::chrono::steady_clock;
constexpr char kListening[] = "LISTENING ";

}  // namespace

struct ChildProcess::Impl {
  ChildOptions options;
  std::string name;
  pid_t pid = -1;
  int stdin_fd = -1;
  int exit_status = -1;  // waitpid status once reaped
  std::thread reader;

  mutable std::mutex mu;
  std::condition_variable cv;
  std::string address;  // guarded by mu
  std::string output;   // guarded by mu
  bool eof = false;     // guarded by mu

  void Read(int fd) {
    FILE* f = fdopen(fd, "r");
    if (f == nullptr) {
      close(fd);
      std::lock_guard<std::mutex> l(mu);
      eof = true;
      cv.notify_all();
      return;
    }
    char buf[8192];
    while (std::fgets(buf, sizeof(buf), f)) {
      std::string line(buf);
      if (!line.empty() && line.back() == '\n') line.pop_back();
      bool forward = options.forward_output;
      {
        std::lock_guard<std::mutex> l(mu);
        if (address.empty() && line.rfind(kListening, 0) == 0) {
          address = line.substr(sizeof(kListening) - 1);
          forward = false;
        }
        if (options.keep_output) output += line + "\n";
        cv.notify_all();
      }
      if (forward) std::fprintf(stderr, "[%s] %s\n", name.c_str(), line.c_str());
    }
    std::fclose(f);
    std::lock_guard<std::mutex> l(mu);
    eof = true;
    cv.notify_all();
  }

  bool Reap(bool block) {
    if (pid <= 0) return true;
    int status = 0;
    const pid_t r = waitpid(pid, &status, block ? 0 : WNOHANG);
    if (r == pid || (r < 0 && errno == ECHILD)) {
      exit_status = r == pid ? status : 0;
      pid = -1;
      return true;
    }
    return false;
  }

  void JoinReader() {
    if (reader.joinable()) reader.join();
  }
};

ChildProcess::ChildProcess() : impl_(std::make_unique<Impl>()) {}

ChildProcess::~ChildProcess() { Stop(std::chrono::seconds(5)); }

Status ChildProcess::Start(const std::vector<std::string>& argv, const ChildOptions& options) {
  Impl& m = *impl_;
  if (m.pid > 0) return FailedPreconditionError("a child is already running: " + m.name);
  if (argv.empty()) return InvalidArgumentError("no program to start");
  if (access(argv[0].c_str(), X_OK) != 0) {
    return NotFoundError(argv[0] + " is not an executable file (build it with scripts/build)");
  }
  m.JoinReader();
  m.options = options;
  m.name = options.name.empty() ? std::filesystem::path(argv[0]).filename().string() : options.name;
  {
    std::lock_guard<std::mutex> l(m.mu);
    m.address.clear();
    m.output.clear();
    m.eof = false;
  }
  m.exit_status = -1;
  int out[2];
  if (pipe2(out, O_CLOEXEC) != 0) return InternalError("pipe failed: " + std::string(std::strerror(errno)));
  int in[2] = {-1, -1};
  if (options.stdin_pipe && pipe2(in, O_CLOEXEC) != 0) {
    close(out[0]);
    close(out[1]);
    return InternalError("pipe failed: " + std::string(std::strerror(errno)));
  }
  std::vector<std::string> args = argv;
  std::vector<char*> cargv;
  for (std::string& a : args) cargv.push_back(a.data());
  cargv.push_back(nullptr);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) {
    close(out[0]);
    close(out[1]);
    if (in[0] >= 0) close(in[0]), close(in[1]);
    return InternalError("fork failed: " + std::string(std::strerror(errno)));
  }
  if (pid == 0) {
    if (options.own_process_group) setpgid(0, 0);
    if (options.die_with_parent) {
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() != parent) _exit(1);
    }
    // The parent may block signals for sigwait; the child starts with none blocked.
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    dup2(out[1], STDOUT_FILENO);
    if (options.merge_stderr) dup2(out[1], STDERR_FILENO);
    if (in[0] >= 0) dup2(in[0], STDIN_FILENO);
    execv(cargv[0], cargv.data());
    std::fprintf(stderr, "cannot exec %s: %s\n", cargv[0], std::strerror(errno));
    _exit(127);
  }
  close(out[1]);
  if (in[0] >= 0) {
    close(in[0]);
    m.stdin_fd = in[1];
  }
  m.pid = pid;
  m.reader = std::thread([&m, fd = out[0]] { m.Read(fd); });
  return Status::Ok();
}

StatusOr<std::string> ChildProcess::WaitForListening(std::chrono::milliseconds timeout,
                                                     const std::function<bool()>& interrupted) {
  Impl& m = *impl_;
  const auto deadline = Clock::now() + timeout;
  while (true) {
    {
      std::unique_lock<std::mutex> l(m.mu);
      m.cv.wait_for(l, std::chrono::milliseconds(20), [&] { return !m.address.empty() || m.eof; });
      if (!m.address.empty()) return m.address;
    }
    std::string how;
    if (!Running(&how)) return UnavailableError(m.name + " exited before listening (" + how + ")");
    if (Clock::now() > deadline) return DeadlineExceededError(m.name + " printed no LISTENING line in time");
    if (interrupted && interrupted()) return CancelledError("interrupted while waiting for " + m.name);
  }
}

StatusOr<std::string> ChildProcess::WaitForLine(const std::function<bool(const std::string&)>& match,
                                                std::chrono::milliseconds timeout,
                                                const std::function<bool()>& interrupted) {
  Impl& m = *impl_;
  if (!m.options.keep_output) return FailedPreconditionError("WaitForLine needs keep_output");
  const auto deadline = Clock::now() + timeout;
  size_t scanned = 0;
  while (true) {
    bool eof = false;
    {
      std::unique_lock<std::mutex> l(m.mu);
      m.cv.wait_for(l, std::chrono::milliseconds(20), [&] { return m.output.size() > scanned || m.eof; });
      size_t nl;
      while ((nl = m.output.find('\n', scanned)) != std::string::npos) {
        std::string line = m.output.substr(scanned, nl - scanned);
        scanned = nl + 1;
        if (match(line)) return line;
      }
      eof = m.eof;
    }
    std::string how;
    if (eof && !Running(&how)) return UnavailableError(m.name + " exited (" + how + ")");
    if (Clock::now() > deadline) return DeadlineExceededError(m.name + ": the expected line did not come in time");
    if (interrupted && interrupted()) return CancelledError("interrupted while waiting for " + m.name);
  }
}

std::string ChildProcess::Output() const {
  std::lock_guard<std::mutex> l(impl_->mu);
  return impl_->output;
}

bool ChildProcess::Running(std::string* how) {
  Impl& m = *impl_;
  if (m.pid > 0 && !m.Reap(false)) return true;
  if (how) *how = m.exit_status >= 0 ? DescribeExit(m.exit_status) : "not started";
  return false;
}

int ChildProcess::Wait() {
  Impl& m = *impl_;
  m.Reap(true);
  m.JoinReader();
  const int s = m.exit_status;
  if (s < 0) return -1;
  return WIFEXITED(s) ? WEXITSTATUS(s) : 128 + WTERMSIG(s);
}

bool ChildProcess::Signal(int sig) {
  Impl& m = *impl_;
  if (!Running()) return false;
  return kill(m.pid, sig) == 0;
}

double ChildProcess::Stop(std::chrono::milliseconds grace) {
  Impl& m = *impl_;
  CloseStdin();
  if (!Running()) {
    m.JoinReader();
    return 0;
  }
  const auto t0 = Clock::now();
  kill(m.pid, SIGTERM);
  const auto deadline = t0 + grace;
  while (!m.Reap(false)) {
    if (Clock::now() > deadline) {
      kill(m.pid, SIGKILL);
      m.Reap(true);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  m.JoinReader();
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void ChildProcess::CloseStdin() {
  if (impl_->stdin_fd >= 0) {
    close(impl_->stdin_fd);
    impl_->stdin_fd = -1;
  }
}

pid_t ChildProcess::pid() const { return impl_->pid; }

std::string ChildProcess::address() const {
  std::lock_guard<std::mutex> l(impl_->mu);
  return impl_->address;
}

std::string SelfDir(const std::string& fallback) {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? fallback : p.parent_path().string();
}

std::string DescribeExit(int wait_status) {
  if (WIFEXITED(wait_status)) return "exit code " + std::to_string(WEXITSTATUS(wait_status));
  if (WIFSIGNALED(wait_status)) return "signal " + std::to_string(WTERMSIG(wait_status));
  return "unknown status";
}

}  // namespace behact::process
