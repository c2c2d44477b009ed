#pragma once
/// `behact eval`: measures a policy on the task variations of configs/tasks.json through the
/// whole stack, as the paper's Table I does. Starts sim, bridge, actor (loading the policy's
/// model), brain and gateway on loopback (tools/up_cli.h's Stack), then per variation and
/// episode resets the scene over SimControl.ResetScene(variation, seed), POSTs the command to
/// the gateway (BehAct: the brain decomposes it; the PerAct-style and C2FARM-style baselines:
/// `"conditioning": "command"`, the command is the actor's instruction at every step) and
/// judges the terminal job by the sim's success check. Prints a Table I-shaped table, a
/// failure summary and, as the last stdout line,
/// `seen_success=<fraction> unseen_success=<fraction> episodes=<count>`. Progress on stderr.
/// Exit 0 when the evaluation ran (whatever the success rate), 1 when it could not (missing
/// model or binary, the stack did not start, interrupted), 2 for bad flags.

namespace behact::tools {

int EvalMain(int argc, char** argv);

}  // namespace behact::tools
