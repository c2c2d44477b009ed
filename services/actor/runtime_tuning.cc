// Process-wide runtime settings of the actor: thread counts and allocator behaviour, and the
// matrix-product rate they give.
#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <vector>

#include "services/actor/policy_impl.h"

extern "C" void openblas_set_num_threads(int) __attribute__((weak));

namespace behact::actor {
namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }
// The count SetThreads last set; read by every Predict.
std::atomic<int> g_forward_threads{1};

}  // namespace

int ForwardThreads() { return std::max(1, g_forward_threads.load()); }

double Policy::MeasureMatmulFlops(int n, int reps, int threads) {
  // One product per thread at a time, as a batched Predict runs one row chunk per thread: OpenBLAS
  // runs each torch::mm on one thread (SetThreads), so this is what the cores give together.
  if (threads <= 0) threads = ForwardThreads();
  RowParallel pool(threads);
  std::vector<torch::Tensor> a(static_cast<size_t>(threads)), b(static_cast<size_t>(threads));
  pool.Run(threads, [&](int i) { a[size_t(i)] = torch::randn({n, n}), b[size_t(i)] = torch::randn({n, n}); });
  // Warm up for a while first: on the development VM the first few hundred milliseconds of
  // products ran at 65-90 GFLOP/s and then settled at 105 (one thread).
  const auto warm_until = Clock::now() + std::chrono::milliseconds(400);
  while (Clock::now() < warm_until) pool.Run(threads, [&](int i) { torch::mm(a[size_t(i)], b[size_t(i)]); });
  std::vector<double> ms;
  for (int r = 0; r < std::max(1, reps); ++r) {
    const auto t0 = Clock::now();
    pool.Run(threads, [&](int i) { torch::mm(a[size_t(i)], b[size_t(i)]); });
    ms.push_back(MsSince(t0));
  }
  std::sort(ms.begin(), ms.end());
  return threads * 2.0 * n * double(n) * n / (ms[ms.size() / 2] / 1000.0);
}

void Policy::SetThreads(int threads, int blas_threads) {
  // glibc serves allocations above 32 MB with fresh mmaps, so every batched per-voxel tensor
  // would page-fault its way in (measured: 5x slower per item at batch 8 than at batch 1). Keep
  // large blocks on the heap and reuse them instead.
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_ARENA_MAX, 1);  // the batch worker's tensors come from the same (grown, reused) heap
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  if (threads > 0) torch::set_num_threads(threads), g_forward_threads = threads;
  // 1 by default: LibTorch's and RowParallel's threads call into BLAS, and OpenBLAS's own pool
  // beside them would oversubscribe the cores.
  if (openblas_set_num_threads) openblas_set_num_threads(std::max(1, blas_threads));
}

}  // namespace behact::actor
