#pragma once
/// A child process whose stdout this process reads line by line: the one way the project starts
/// another of its binaries (`behact up`, the recorder, the tests, the benchmarks). The child's
/// `LISTENING <host>:<port>` line (process::AnnounceListening) is caught and handed to
/// WaitForListening; every other line is forwarded to our stderr as "[name] line" and/or kept.
///
/// Thread safety: one thread drives the object; the reader thread is internal.

#include <sys/types.h>

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::process {

struct ChildOptions {
  std::string name;                ///< prefix of forwarded lines and of error messages; argv[0] when empty
  bool forward_output = true;      ///< copy stdout lines (LISTENING excepted) to our stderr as "[name] line"
  bool keep_output = false;        ///< keep every stdout line (LISTENING included) for Output()
  bool merge_stderr = false;       ///< the child's stderr goes to the same pipe as its stdout
  bool own_process_group = false;  ///< a terminal's Ctrl-C then reaches only the parent
  bool die_with_parent = true;     ///< the child gets SIGTERM when this process dies
  bool stdin_pipe = false;         ///< give the child a pipe on stdin (CloseStdin() ends it)
};

class ChildProcess {
 public:
  ChildProcess();
  ~ChildProcess();  ///< Stop(5 s) when still running
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  /// Starts argv[0] (a path) with arguments argv[1..]. NOT_FOUND when it is not executable,
  /// INTERNAL when pipe/fork fails. A running child must be stopped first.
  Status Start(const std::vector<std::string>& argv, const ChildOptions& options = {});

  /// Waits for the LISTENING line and returns "<host>:<port>". UNAVAILABLE when the child exits
  /// first (naming how), DEADLINE_EXCEEDED after `timeout`, CANCELLED when `interrupted` (polled
  /// every 20 ms) returns true.
  StatusOr<std::string> WaitForListening(std::chrono::milliseconds timeout,
                                         const std::function<bool()>& interrupted = nullptr);

  /// Waits for a kept line (needs keep_output) for which `match` is true, and returns it;
  /// errors as WaitForListening.
  StatusOr<std::string> WaitForLine(const std::function<bool(const std::string&)>& match,
                                    std::chrono::milliseconds timeout,
                                    const std::function<bool()>& interrupted = nullptr);

  /// Every kept line so far, each ending in '\n'.
  std::string Output() const;

  /// True while the child runs; reaps it once it has exited (then `how` says "exit code N" or
  /// "signal N").
  bool Running(std::string* how = nullptr);

  /// Waits until the child exits; its exit code, or 128 + the signal that ended it.
  int Wait();

  /// Sends `sig` to the running child; false when there is none.
  bool Signal(int sig);

  /// SIGTERM, then SIGKILL when it has not exited within `grace`. Returns the seconds it took
  /// (0 when nothing ran). Joins the reader.
  double Stop(std::chrono::milliseconds grace);

  /// Closes the child's stdin pipe (stdin_pipe): the child reads end of file.
  void CloseStdin();

  pid_t pid() const;
  /// The address of the LISTENING line, "" before it.
  std::string address() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The folder of the running binary (/proc/self/exe), or `fallback` when it cannot be read.
std::string SelfDir(const std::string& fallback = ".");

/// "exit code N" / "signal N" for a waitpid status.
std::string DescribeExit(int wait_status);

}  // namespace behact::process
