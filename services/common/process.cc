#include "services/common/process.h"

#include <pthread.h>
#include <sched.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <ctime>

namespace behact::process {
namespace {

sigset_t ShutdownSet() {
  sigset_t s;
  sigemptyset(&s);
  sigaddset(&s, SIGINT);
  sigaddset(&s, SIGTERM);
  return s;
}

// The signal a thread that does not block them caught (one a library started before main, such
// as OpenBLAS's workers); 0 for none. A lock-free atomic is safe to write from a handler.
std::atomic<int> caught{0};
static_assert(std::atomic<int>::is_always_lock_free);

void OnShutdownSignal(int sig) { caught.store(sig); }

// A signal caught by a handler, or one pending for sigtimedwait within `ms`; 0 for none.
int TakeSignal(int ms) {
  if (const int sig = caught.exchange(0); sig != 0) return sig;
  const sigset_t s = ShutdownSet();
  const timespec t{ms / 1000, (ms % 1000) * 1000L * 1000L};
  const int sig = sigtimedwait(&s, nullptr, &t);
  if (sig == SIGINT || sig == SIGTERM) return sig;
  return caught.exchange(0);
}

}  // namespace

sigset_t BlockShutdownSignals(int extra) {
  // A handler rather than the default action: a thread that was started before this call (and so
  // does not block them) takes the signal into `caught` instead of ending the process.
  struct sigaction action {};
  action.sa_handler = OnShutdownSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  sigset_t s = ShutdownSet();
  if (extra != 0) sigaddset(&s, extra);
  pthread_sigmask(SIG_BLOCK, &s, nullptr);
  return s;
}

int WaitForShutdownSignal() {
  for (;;) {
    if (const int sig = TakeSignal(100); sig != 0) return sig;
  }
}

bool ShutdownSignalWithin(int ms) { return TakeSignal(ms) != 0; }

void AnnounceListening(const std::string& host, int port) {
  std::printf("LISTENING %s:%d\n", host.c_str(), port);
  std::fflush(stdout);
}

int UsableCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return 1;
  return CPU_COUNT(&set) > 0 ? CPU_COUNT(&set) : 1;
}

}  // namespace behact::process
