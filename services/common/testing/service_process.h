#pragma once
/// A service binary of the build started by a cross-process test: on an ephemeral loopback port
/// (`--listen 127.0.0.1:0`, `--log-level warn`), its output kept, its address read from its
/// LISTENING line. BEHACT_BIN names the binaries' folder (ctest sets it; default build/bin) and
/// BEHACT_ROOT the project (default "."). Header-only; needs behact_common (ChildProcess).

#include <chrono>
#include <cstdlib>
#include <string>
#include <vector>

#include "services/common/child_process.h"

namespace behact::testing {

inline std::string BinDir() {
  const char* b = std::getenv("BEHACT_BIN");
  return b ? b : "build/bin";
}

inline std::string ProjectRoot() {
  const char* r = std::getenv("BEHACT_ROOT");
  return r ? r : ".";
}

struct ServiceProcess {
  std::string name = {};  ///< in error messages; the binary's name when empty
  process::ChildProcess process = {};
  std::string address = {};  ///< HOST:PORT from its LISTENING line

  /// Starts BinDir()/`binary` with `args`; false with `*why` (and its output) when it does not
  /// announce its address within `timeout`.
  bool Start(const std::string& binary, const std::vector<std::string>& args, std::string* why,
             std::chrono::seconds timeout = std::chrono::seconds(60)) {
    std::vector<std::string> argv = {BinDir() + "/" + binary, "--listen", "127.0.0.1:0", "--log-level", "warn"};
    argv.insert(argv.end(), args.begin(), args.end());
    process::ChildOptions o;
    o.name = name.empty() ? binary : name;
    o.forward_output = false;
    o.keep_output = true;
    o.merge_stderr = true;
    if (auto s = process.Start(argv, o); !s.ok()) {
      *why = o.name + ": " + s.ToString();
      return false;
    }
    auto listening = process.WaitForListening(timeout);
    if (!listening.ok()) {
      *why = o.name + ": " + listening.status().ToString() + "\n" + process.Output();
      return false;
    }
    address = *listening;
    return true;
  }
  int port() const { return std::atoi(address.c_str() + address.rfind(':') + 1); }
};

}  // namespace behact::testing
