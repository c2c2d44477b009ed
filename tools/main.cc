// `behact`: the project's command-line tool. Each subcommand composes service libraries; this
// file only dispatches.
#include "services/common/cli.h"
#include "tools/episodes.h"
#include "tools/eval_cli.h"
#include "tools/plan_cli.h"
#include "tools/probe.h"
#include "tools/reload_cli.h"
#include "tools/report_cli.h"
#include "tools/soak_cli.h"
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
    {"record-demos", "record the scripted expert's demonstrations through the bridge", behact::tools::RecordDemosMain},
    {"expert-eval", "the scripted expert on every expressible variation through the bridge",
     behact::tools::ExpertEvalMain},
    {"soak", "the whole stack under load while services are killed; checks that no job is lost",
     behact::tools::SoakMain},
    {"reload-actor", "load a checkpoint into a running behact-actor, swapped in between batches",
     behact::tools::ReloadActorMain},
    {"probe", "health probe: grpc://HOST:PORT or http://HOST:PORT/PATH (exit 0 = healthy)", behact::tools::ProbeMain},
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("The project's command-line tool.", "behact");
  for (const Subcommand& s : kSubcommands) {
    // Each subcommand parses its own flags (and its own --help) from argv + 1.
    app.add_subcommand(s.name, s.help)->prefix_command()->allow_extras()->set_help_flag();
  }
  app.footer("`behact <command> --help` describes a command's options.");
  if (auto code = behact::cli::Parse(app, argc, argv)) return *code;
  // Nothing but --help may come before the command, so the command is argv[1].
  for (const Subcommand& s : kSubcommands) {
    if (app.got_subcommand(s.name)) return s.main(argc - 1, argv + 1);
  }
  return behact::cli::BadFlag("behact", "no command given");
}
