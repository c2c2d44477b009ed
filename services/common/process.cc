#include "services/common/process.h"

#include <pthread.h>
#include <sched.h>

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

}  // namespace

sigset_t BlockShutdownSignals(int extra) {
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  sigset_t s = ShutdownSet();
  if (extra != 0) sigaddset(&s, extra);
  pthread_sigmask(SIG_BLOCK, &s, nullptr);
  return s;
}

int WaitForShutdownSignal() {
  const sigset_t s = ShutdownSet();
  int sig = 0;
  while (sigwait(&s, &sig) != 0) {
  }
  return sig;
}

bool ShutdownSignalWithin(int ms) {
  const sigset_t s = ShutdownSet();
  const timespec t{ms / 1000, (ms % 1000) * 1000L * 1000L};
  const int sig = sigtimedwait(&s, nullptr, &t);
  return sig == SIGINT || sig == SIGTERM;
}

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
