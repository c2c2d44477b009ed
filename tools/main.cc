// `behact`: the project's command-line tool. Each subcommand composes service libraries; this
// file only dispatches.
#include <cstdio>
#include <cstring>

#include "tools/episodes.h"
#include "tools/eval_cli.h"
#include "tools/plan_cli.h"
#include "tools/probe.h"
#include "tools/report_cli.h"
#include "tools/train_cli.h"
#include "tools/up_cli.h"

namespace {

struct Subcommand {
  const char* name;
  const char* help;
  int (*main)(int argc, char** argv);
};

constexpr Subcommand kSubcommands[] = {
    {"plan", "plan a command into behaviors with the default brain, print JSON", behact::tools::PlanMain},
    {"train", "train the actor on recorded demonstrations", behact::tools::TrainMain},
    {"up", "start sim, bridge, actor, brain and gateway on loopback", behact::tools::UpMain},
    {"eval", "evaluate a policy on every seen and unseen variation", behact::tools::EvalMain},
    {"report", "Table I (markdown, CSV, PNG) and the Fig. 3 curve from `behact eval` results",
     behact::tools::ReportMain},
    {"record-demos", "record the scripted expert's demonstrations through the bridge",
     behact::tools::RecordDemosMain},
    {"expert-eval", "the scripted expert on every expressible variation through the bridge",
     behact::tools::ExpertEvalMain},
    {"probe", "health probe: grpc://HOST:PORT or http://HOST:PORT/PATH (exit 0 = healthy)",
     behact::tools::ProbeMain},
};

void Usage(FILE* out) {
  std::fprintf(out, "usage: behact <command> [options]\n\ncommands:\n");
  for (const Subcommand& s : kSubcommands) std::fprintf(out, "  %-13s %s\n", s.name, s.help);
  std::fprintf(out, "\n`behact <command> --help` describes a command's options.\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    Usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  for (const Subcommand& s : kSubcommands) {
    if (!std::strcmp(argv[1], s.name)) return s.main(argc - 1, argv + 1);
  }
  std::fprintf(stderr, "behact: unknown command '%s'\n", argv[1]);
  Usage(stderr);
  return 2;
}
