// profile_actor (developer tool): the cpu preset's Predict at batch 1 and batch 16 under the
// LibTorch profiler; writes one Chrome trace per batch size (chrome://tracing, or aggregate the
// "dur" of each op name) so that batched and unbatched costs can be compared op by op.
// Usage: profile_actor [--preset configs/actor_cpu.json] [--out DIR] [--threads N] [--reps N]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include "services/actor/model_internal.h"
#include "services/actor/policy.h"
#include "services/actor/synthetic_scene.h"
#include "services/common/config.h"

using namespace behact;
using namespace behact::actor;

int main(int argc, char** argv) {
  std::string preset = "configs/actor_cpu.json", out = ".";
  int threads = 1, reps = 5;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--preset")) preset = argv[i + 1];
    else if (!std::strcmp(argv[i], "--out")) out = argv[i + 1];
    else if (!std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--reps")) reps = std::atoi(argv[i + 1]);
  }
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto cfg = LoadActorConfig(ResolveProjectPath(preset));
  if (!cell.ok() || !cfg.ok()) {
    std::fprintf(stderr, "profile_actor: %s %s\n", cell.status().ToString().c_str(), cfg.status().ToString().c_str());
    return 1;
  }
  Policy::SetThreads(threads);
  auto policy = Policy::Create(*cfg, *cell, {"get red box", "get green box", "get blue box"}, 1);
  if (!policy.ok()) {
    std::fprintf(stderr, "profile_actor: %s\n", policy.status().ToString().c_str());
    return 1;
  }
  std::vector<Eigen::Vector3d> tops;
  const Observation obs = RenderSyntheticScene(*cell, SyntheticOptions{}, 9, &tops);
  for (int batch : {1, 2, 3, 4, 6, 8, 16}) {
    std::vector<PredictInput> in(static_cast<size_t>(batch), PredictInput{&obs, "get red box"});
    (*policy)->Predict(in);
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < reps; ++r) (*policy)->Predict(in);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / reps;
    std::printf("batch %2d: %.1f ms per Predict (%.2f ms per item)\n", batch, ms, ms / batch);
  }
  {
    // One training step's forward and backward at the preset's batch size, timed and traced.
    const int64_t B = cfg->training.batch_size, N = int64_t(cfg->grid_dims) * cfg->grid_dims * cfg->grid_dims;
    torch::manual_seed(1);
    ActorNet net(*cfg, cfg->text.tokens, cfg->text.dim, /*vocab=*/16, /*bins=*/72);
    auto voxels = torch::rand({B, N, 10});
    auto suction = torch::rand({B, 1});
    auto text = torch::randint(0, 16, {B, cfg->text.tokens}, torch::kInt64);
    auto target = torch::randint(0, N, {B}, torch::kInt64);
    auto step = [&] {
      NetOutput o = net->forward(voxels, suction, text, target);
      auto loss = torch::nn::functional::cross_entropy(o.translation, target) + o.rotation.mean() + o.suction.mean();
      net->zero_grad();
      loss.backward();
    };
    if (std::getenv("PROFILE_NO_MKLDNN") != nullptr) at::globalContext().setUserEnabledMkldnn(false);
    step();
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < reps; ++r) step();
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / reps;
    std::printf("training step (forward + backward), batch %lld: %.1f ms\n", static_cast<long long>(B), ms);
    if (std::getenv("PROFILE_TRACE") != nullptr) {
      torch::autograd::profiler::RecordProfile guard(out + "/trace_train.json");
      for (int r = 0; r < reps; ++r) step();
    }
  }
  if (std::getenv("PROFILE_TRACE") == nullptr) return 0;
  for (int batch : {1, 16}) {
    std::vector<PredictInput> in(static_cast<size_t>(batch), PredictInput{&obs, "get red box"});
    (*policy)->Predict(in);  // warm-up
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < reps; ++r) (*policy)->Predict(in);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / reps;
    std::printf("batch %d: %.1f ms per Predict untraced (%.2f ms per item)\n", batch, ms, ms / batch);
    {
      torch::autograd::profiler::RecordProfile guard(out + "/trace_b" + std::to_string(batch) + ".json");
      for (int r = 0; r < reps; ++r) (*policy)->Predict(in);
    }
    std::printf("batch %d: %d reps traced\n", batch, reps);
  }
  return 0;
}
