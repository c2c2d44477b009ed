#include "services/common/process.h"

#include <sched.h>

#include <thread>

#include <gtest/gtest.h>

namespace behact::process {
namespace {

// UsableCpus follows the affinity mask, so a thread pinned to one CPU sees one.
TEST(ProcessTest, UsableCpusFollowsTheAffinityMask) {
  const int all = UsableCpus();
  EXPECT_GE(all, 1);
  int pinned = 0;
  std::thread t([&] {
    cpu_set_t set;
    CPU_ZERO(&set);
    ASSERT_EQ(sched_getaffinity(0, sizeof(set), &set), 0);
    int first = 0;
    while (!CPU_ISSET(first, &set)) ++first;
    CPU_ZERO(&set);
    CPU_SET(first, &set);
    ASSERT_EQ(sched_setaffinity(0, sizeof(set), &set), 0);
    pinned = UsableCpus();
  });
  t.join();
  EXPECT_EQ(pinned, 1);
  EXPECT_EQ(UsableCpus(), all);  // the pin was the other thread's alone
}

}  // namespace
}  // namespace behact::process
