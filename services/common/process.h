#pragma once
/// What every service's main does the same way: take SIGINT/SIGTERM synchronously (blocked in all
/// threads, waited for by one) and announce its address on stdout for `behact up` and the tests.

#include <signal.h>

#include <string>

namespace behact::process {

/// Blocks SIGINT and SIGTERM (plus `extra`, e.g. SIGCHLD; 0 for none) in the calling thread, and
/// so in every thread started after it: call it in main before any thread of ours starts. They get
/// a handler first (a shell starts background jobs with SIGINT ignored, and an ignored signal never
/// becomes pending): a thread a library started earlier, which does not block them, takes the
/// signal in the handler, and the waiters below see it as well. Returns the blocked set.
sigset_t BlockShutdownSignals(int extra = 0);

/// Waits until SIGINT or SIGTERM arrives; returns it.
int WaitForShutdownSignal();

/// True when SIGINT or SIGTERM arrived within `ms` (they must be blocked).
bool ShutdownSignalWithin(int ms);

/// Prints "LISTENING <host>:<port>" on stdout and flushes: the line `behact up` and the tests read.
void AnnounceListening(const std::string& host, int port);

/// The CPUs this process may run on (its affinity mask: `taskset`, a container's cpuset), at
/// least 1. A CPU quota without a cpuset is not seen; pass a thread count explicitly there.
int UsableCpus();

}  // namespace behact::process
