// `behact`: the project's command-line tool. Each subcommand lives in the library of the
// part it belongs to; this file only dispatches.
#include <cstdio>
#include <cstring>
#include <string>

#include "services/cli/probe.h"

#ifdef BEHACT_HAVE_BRAIN_CLI
#include "services/brain/plan_cli.h"
#endif
#ifdef BEHACT_HAVE_ACTOR_CLI
#include "services/actor/train_cli.h"
#endif
#ifdef BEHACT_HAVE_GATEWAY_CLI
#include "gateway/up_cli.h"
#endif
#ifdef BEHACT_HAVE_EVAL_CLI
#include "gateway/eval_cli.h"
#endif
#ifdef BEHACT_HAVE_REPORT_CLI
#include "gateway/report_cli.h"
#endif

namespace {

struct Subcommand {
  const char* name;
  const char* help;
  int (*main)(int argc, char** argv);
};

const Subcommand kSubcommands[] = {
#ifdef BEHACT_HAVE_BRAIN_CLI
    {"plan", "plan a command into behaviors with the default brain, print JSON", behact::brain::PlanMain},
#endif
#ifdef BEHACT_HAVE_ACTOR_CLI
    {"train", "train the actor on recorded demonstrations", behact::actor::TrainMain},
#endif
#ifdef BEHACT_HAVE_GATEWAY_CLI
    {"up", "start sim, bridge, actor, brain and gateway on loopback", behact::gateway::UpMain},
#endif
#ifdef BEHACT_HAVE_EVAL_CLI
    {"eval", "evaluate a policy on every seen and unseen variation", behact::gateway::EvalMain},
#endif
#ifdef BEHACT_HAVE_REPORT_CLI
    {"report", "Table I (markdown, CSV, PNG) and the Fig. 3 curve from `behact eval` results", behact::gateway::ReportMain},
#endif
    {"probe", "health probe: grpc://HOST:PORT or http://HOST:PORT/PATH (exit 0 = healthy)",
     behact::cli::ProbeMain},
    {nullptr, nullptr, nullptr},
};

void Usage(FILE* out) {
  std::fprintf(out, "usage: behact <command> [options]\n\ncommands:\n");
  for (const Subcommand* s = kSubcommands; s->name; ++s) std::fprintf(out, "  %-8s %s\n", s->name, s->help);
  std::fprintf(out, "\n`behact <command> --help` describes a command's options.\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    Usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  for (const Subcommand* s = kSubcommands; s->name; ++s) {
    if (!std::strcmp(argv[1], s->name)) return s->main(argc - 1, argv + 1);
  }
  std::fprintf(stderr, "behact: unknown command '%s'\n", argv[1]);
  Usage(stderr);
  return 2;
}
