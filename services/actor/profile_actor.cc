// profile_actor (developer tool): where the actor's time goes, by batch size and op.
//  1. Predict at batch 1, 2, 3, 4, 6, 8 and 16 (random weights, a synthetic 128x128 frame): time per
//     call and per item.
//  2. One training step (forward, loss, backward) of the network at the preset's batch size.
//  With --trace DIR (created if missing), both are also run under the LibTorch profiler and written
//  as Chrome traces (DIR/trace_b<batch>.json for each batch size, trace_train.json; open in
//  chrome://tracing, or sum each op name's "dur"). The profiler inflates some kernels (LibTorch's
//  native convolution most), so compare traces with each other, and take times from the untraced
//  lines.
//  --no-onednn turns oneDNN off for the whole process (LibTorch's native kernels), for comparison.
//  --blas-threads N gives OpenBLAS N threads (Policy::SetThreads; 1 otherwise), to compare
//  where one item's matmuls run (with --threads 1, N = 2 does not oversubscribe the cores).
// Usage: profile_actor [--preset configs/actor_cpu.json] [--threads N] [--blas-threads N] [--reps N]
//                      [--trace DIR] [--no-onednn]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include "services/actor/policy.h"
#include "services/actor/policy_impl.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/config.h"

using namespace behact;
using namespace behact::actor;

namespace {

template <typename F>
double MeanMs(F&& f, int reps) {
  const auto t0 = std::chrono::steady_clock::now();
  for (int r = 0; r < reps; ++r) f();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / reps;
}

template <typename F>
void Trace(const std::string& path, F&& f, int reps) {
  torch::autograd::profiler::RecordProfile guard(path);
  for (int r = 0; r < reps; ++r) f();
}

}  // namespace

int main(int argc, char** argv) {
  std::string preset = "configs/actor_cpu.json", trace_dir;
  int threads = 1, reps = 5, blas_threads = 1;
  bool onednn = true;
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    if (!std::strcmp(argv[i], "--preset") && has_value)
      preset = argv[++i];
    else if (!std::strcmp(argv[i], "--threads") && has_value)
      threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--reps") && has_value)
      reps = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--blas-threads") && has_value)
      blas_threads = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--trace") && has_value)
      trace_dir = argv[++i];
    else if (!std::strcmp(argv[i], "--no-onednn"))
      onednn = false;
    else {
      std::fprintf(stderr,
                   "usage: profile_actor [--preset PATH] [--threads N] [--blas-threads N] [--reps N] [--trace DIR] "
                   "[--no-onednn]\n");
      return 2;
    }
  }
  if (!trace_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(trace_dir, ec);
    if (ec || !std::filesystem::is_directory(trace_dir)) {
      std::fprintf(stderr, "profile_actor: cannot create the trace folder %s: %s\n", trace_dir.c_str(),
                   ec ? ec.message().c_str() : "not a directory");
      return 1;
    }
  }
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto cfg = LoadActorConfig(ResolveProjectPath(preset));
  if (!cell.ok() || !cfg.ok()) {
    std::fprintf(stderr, "profile_actor: %s %s\n", cell.status().ToString().c_str(), cfg.status().ToString().c_str());
    return 1;
  }
  Policy::SetThreads(threads, blas_threads);
  if (!onednn) at::globalContext().setUserEnabledMkldnn(false);
  auto policy = Policy::Create(*cfg, *cell, {"get red box", "get green box", "get blue box"}, 1);
  if (!policy.ok()) {
    std::fprintf(stderr, "profile_actor: %s\n", policy.status().ToString().c_str());
    return 1;
  }
  std::printf("preset %s, %d thread(s), OpenBLAS %d thread(s), oneDNN %s, %d reps\n", cfg->name.c_str(), threads,
              blas_threads, onednn ? "on" : "off", reps);

  std::vector<Eigen::Vector3d> tops;
  const Observation obs = RenderSyntheticScene(*cell, SyntheticOptions{}, 9, &tops);
  for (int batch : {1, 2, 3, 4, 6, 8, 16}) {
    const std::vector<PredictInput> in(static_cast<size_t>(batch), PredictInput{&obs, "get red box"});
    const auto predict = [&] { (*policy)->Predict(in); };
    predict();  // warm-up
    const double ms = MeanMs(predict, reps);
    std::printf("predict batch %2d: %.1f ms per call, %.2f ms per item\n", batch, ms, ms / batch);
    if (!trace_dir.empty()) {
      Trace(trace_dir + "/trace_b" + std::to_string(batch) + ".json", predict, reps);
    }
  }

  const int64_t B = cfg->training.batch_size, N = int64_t(cfg->grid_dims) * cfg->grid_dims * cfg->grid_dims;
  torch::manual_seed(1);
  ActorNet net(*cfg, cfg->text.tokens, cfg->text.dim, /*vocab=*/16, /*bins=*/72);
  const auto voxels = torch::rand({B, N, 10});
  const auto suction = torch::rand({B, cfg->proprio_inputs()});  // proprio vector (tool_state.h)
  const auto text = torch::randint(0, 16, {B, cfg->text.tokens}, torch::kInt64);
  const auto target = torch::randint(0, N, {B}, torch::kInt64);
  const auto step = [&] {
    NetOutput o = net->forward(voxels, suction, text, target);
    auto loss = torch::nn::functional::cross_entropy(o.translation, target) + o.rotation.mean() + o.suction.mean();
    net->zero_grad();
    loss.backward();
  };
  step();  // warm-up
  std::printf("training step (forward + backward), batch %lld: %.1f ms\n", static_cast<long long>(B),
              MeanMs(step, reps));
  if (!trace_dir.empty()) Trace(trace_dir + "/trace_train.json", step, reps);
  return 0;
}
