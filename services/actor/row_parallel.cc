#include "services/actor/row_parallel.h"

#include <omp.h>

#include <utility>

#include <ATen/Parallel.h>

namespace behact::actor {
namespace {

// LibTorch (OpenMP build) and oneDNN size their parallel regions from the calling thread's
// OpenMP setting. LibTorch first resets it to the process-wide count on a thread's first op, so
// that reset is triggered here before the setting is lowered.
int UseOneIntraOpThread() {
  at::internal::lazy_init_num_threads();
  const int before = omp_get_max_threads();
  omp_set_num_threads(1);
  return before;
}

}  // namespace

RowParallel::RowParallel(int threads) {
  for (int i = 1; i < threads; ++i) helpers_.emplace_back([this] { HelperLoop(); });
}

RowParallel::~RowParallel() {
  {
    std::lock_guard<std::mutex> l(mu_);
    stop_ = true;
  }
  work_cv_.notify_all();
  for (auto& t : helpers_) t.join();
}

void RowParallel::Work(const std::function<void(int)>& piece, int n) {
  for (int i = next_.fetch_add(1); i < n; i = next_.fetch_add(1)) {
    try {
      piece(i);
    } catch (...) {
      std::lock_guard<std::mutex> l(mu_);
      if (!error_) error_ = std::current_exception();
    }
  }
}

void RowParallel::HelperLoop() {
  UseOneIntraOpThread();
  unsigned seen = 0;
  for (;;) {
    const std::function<void(int)>* piece = nullptr;
    int n = 0;
    {
      std::unique_lock<std::mutex> l(mu_);
      work_cv_.wait(l, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      piece = piece_;
      n = pieces_;
    }
    Work(*piece, n);
    std::lock_guard<std::mutex> l(mu_);
    if (--pending_ == 0) done_cv_.notify_one();
  }
}

void RowParallel::Run(int n, const std::function<void(int)>& piece) {
  if (n <= 0) return;
  if (helpers_.empty() || n == 1) {
    for (int i = 0; i < n; ++i) piece(i);
    return;
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    piece_ = &piece;
    pieces_ = n;
    pending_ = int(helpers_.size());
    error_ = nullptr;
    next_ = 0;
    ++generation_;
  }
  work_cv_.notify_all();
  const int before = UseOneIntraOpThread();
  Work(piece, n);
  omp_set_num_threads(before);
  std::unique_lock<std::mutex> l(mu_);
  done_cv_.wait(l, [&] { return pending_ == 0; });
  piece_ = nullptr;
  if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
}

}  // namespace behact::actor
