#include "services/actor/row_parallel.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace behact::actor {
namespace {

TEST(RowParallelTest, RunsEachPieceOnceAndReturnsWhenAllAreDone) {
  RowParallel rows(3);
  EXPECT_EQ(rows.threads(), 3);
  for (int n : {1, 2, 3, 7, 16}) {
    for (int round = 0; round < 20; ++round) {  // the helpers are reused across calls
      std::vector<std::atomic<int>> calls(static_cast<size_t>(n));
      rows.Run(n, [&](int i) {
        if (i % 3 == 1) std::this_thread::sleep_for(std::chrono::microseconds(200));
        calls[size_t(i)]++;
      });
      for (int i = 0; i < n; ++i) EXPECT_EQ(calls[size_t(i)].load(), 1) << "piece " << i << " of " << n;
    }
  }
}

// Two pieces that each wait for the other to start can only finish if they run at the same time.
TEST(RowParallelTest, PiecesRunConcurrently) {
  RowParallel rows(2);
  std::mutex mu;
  std::condition_variable cv;
  int started = 0;
  std::set<std::thread::id> threads;
  bool all_met = true;
  rows.Run(2, [&](int) {
    std::unique_lock<std::mutex> l(mu);
    ++started;
    threads.insert(std::this_thread::get_id());
    cv.notify_all();
    if (!cv.wait_for(l, std::chrono::seconds(10), [&] { return started == 2; })) all_met = false;
  });
  EXPECT_TRUE(all_met);
  EXPECT_EQ(threads.size(), 2u);
}

TEST(RowParallelTest, OneThreadRunsEverythingOnTheCaller) {
  RowParallel single(1);
  EXPECT_EQ(single.threads(), 1);
  std::set<std::thread::id> threads;
  single.Run(3, [&](int) { threads.insert(std::this_thread::get_id()); });
  EXPECT_EQ(threads, (std::set<std::thread::id>{std::this_thread::get_id()}));
}

TEST(RowParallelTest, RethrowsAPiecesExceptionAfterAllPiecesFinish) {
  RowParallel rows(2);
  std::atomic<int> finished{0};
  EXPECT_THROW(rows.Run(4,
                        [&](int i) {
                          if (i == 1) throw std::runtime_error("piece 1 failed");
                          std::this_thread::sleep_for(std::chrono::milliseconds(5));
                          finished++;
                        }),
               std::runtime_error);
  EXPECT_EQ(finished.load(), 3);
  // Still usable afterwards, and an error does not stick to the next call.
  rows.Run(2, [&](int) { finished++; });
  EXPECT_EQ(finished.load(), 5);
}

}  // namespace
}  // namespace behact::actor
