#pragma once
/// `behact plan "<command>"`: plans a command with the default brain configuration,
/// in-process, and prints one JSON object on stdout:
///   {"behaviors": [...], "planner": "...", "context": [{"id","kind","score","text"}...], ...}
/// exit 0; or {"error": {"code": "infeasible" | "invalid_argument" | ..., "message": "..."}}
/// with exit 3 when the command cannot be planned (infeasible or bad input), 2 for a usage
/// error, 1 when the brain cannot start. Options: --kb, --db (default: in-memory), --config,
/// --planner, --top-k.

namespace behact::tools {

int PlanMain(int argc, char** argv);

}  // namespace behact::tools
