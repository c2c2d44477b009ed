#pragma once
/// Runs the pieces of one computation on several cores: the row chunks of a batched forward.
///
/// On a small CPU one item's forward barely gains from LibTorch's intra-op threads (its matmuls
/// are single-threaded BLAS calls, its per-voxel ops are short), while independent rows of a
/// batch can each keep a core busy. Each helper thread therefore runs LibTorch with one intra-op
/// thread; the caller works too, also with one intra-op thread, and gets its own setting back
/// afterwards. n threads use n cores without oversubscribing them.
///
/// Pieces are claimed one at a time by whichever thread is free, so a thread that the kernel
/// pre-empts (gRPC's threads share the cores) delays the call by one piece, not by its share.
///
/// Thread safety: one Run at a time (the Policy calls it under its lock).

#include <atomic>
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace behact::actor {

class RowParallel {
 public:
  /// `threads` - 1 helper threads (none for threads <= 1).
  explicit RowParallel(int threads);
  ~RowParallel();
  RowParallel(const RowParallel&) = delete;
  RowParallel& operator=(const RowParallel&) = delete;

  int threads() const { return int(helpers_.size()) + 1; }

  /// Calls piece(i) once for every i in [0, n), on the calling thread and the helpers, and
  /// returns when all have returned. Rethrows the first exception a piece threw (the pieces not
  /// yet started then still run).
  void Run(int n, const std::function<void(int)>& piece);

 private:
  void HelperLoop();
  /// Runs unclaimed pieces until none is left; the first exception goes to error_.
  void Work(const std::function<void(int)>& piece, int n);

  std::mutex mu_;
  std::condition_variable work_cv_, done_cv_;
  std::atomic<int> next_{0};                         // the next unclaimed piece
  const std::function<void(int)>* piece_ = nullptr;  // guarded by mu_
  int pieces_ = 0;                                   // guarded by mu_
  int pending_ = 0;                                  // helpers still working; guarded by mu_
  unsigned generation_ = 0;                          // guarded by mu_
  bool stop_ = false;                                // guarded by mu_
  std::exception_ptr error_;                         // guarded by mu_
  std::vector<std::thread> helpers_;
};

}  // namespace behact::actor
