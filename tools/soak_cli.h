#pragma once
/// `behact soak`: the whole stack under load with faults, for a bounded time or number of jobs.
/// Several clients submit commands through the gateway while a fault injector kills a random
/// backend service (sim, bridge, actor, brain) with SIGKILL at a fixed period; the supervisor
/// (`Stack`, as `behact up`) restarts it, and once the gateway is ready again a recovery job (the scripted expert
/// acting, so that its outcome measures the stack rather than the policy) must succeed. At the end every submitted job
/// must be terminal with a reason, the job database must hold each job exactly once, and the gateway's resident memory,
/// open file descriptors and database size are reported (first quarter against last quarter of the run). Exit 0 when
/// every check holds, 1 when one fails, 2 for bad flags.

namespace behact::tools {

int SoakMain(int argc, char** argv);

}  // namespace behact::tools
