#pragma once
// Runs the Node checks of tests/node (Foxglove's MCAP reader and CDR decoder) from a C++ test:
// finds `node` on PATH and the npm packages that scripts/test installs with `npm ci`.
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "services/common/child_process.h"

namespace behact::testing_node {

/// The project root: BEHACT_ROOT, else the working directory (ctest runs tests there).
inline std::string ProjectRoot() {
  const char* r = std::getenv("BEHACT_ROOT");
  return r && *r ? r : ".";
}

/// The absolute path of `node` on PATH, or "".
inline std::string FindNode() {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "");
  for (std::string d; std::getline(dirs, d, ':');) {
    const std::string candidate = (d.empty() ? "." : d) + "/node";
    if (access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return "";
}

/// Why the Node checks cannot run here ("" when they can).
inline std::string NodeSkipReason() {
  if (FindNode().empty()) return "node is not on PATH (scripts/test runs these checks where it is)";
  const std::string modules = ProjectRoot() + "/tests/node/node_modules";
  for (const char* pkg : {"@mcap/core", "@foxglove/rosmsg", "@foxglove/rosmsg2-serialization"}) {
    if (access((modules + "/" + pkg + "/package.json").c_str(), R_OK) != 0) {
      return modules + "/" + pkg + " is missing: run `npm ci` in tests/node (scripts/test does)";
    }
  }
  return "";
}

/// Runs `node tests/node/<script> args...`; returns its exit code, its stdout and stderr in `*output`.
inline int RunNodeCheck(const std::string& script, const std::vector<std::string>& args, std::string* output) {
  std::vector<std::string> argv = {FindNode(), ProjectRoot() + "/tests/node/" + script};
  argv.insert(argv.end(), args.begin(), args.end());
  process::ChildOptions o;
  o.name = script;
  o.forward_output = false;
  o.keep_output = true;
  o.merge_stderr = true;
  process::ChildProcess child;
  if (Status s = child.Start(argv, o); !s.ok()) {
    *output = s.ToString();
    return -1;
  }
  const int code = child.Wait();
  *output = child.Output();
  return code;
}

}  // namespace behact::testing_node
