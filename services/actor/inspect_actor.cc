// inspect_actor: a model's prediction on every keyframe of recorded demonstrations, next to the
// recorded target and the tool's pose at the observation, one line per keyframe. For finding
// where a trained actor goes wrong (e.g. which direction "move right" takes).
//
//   inspect_actor --model runs/x/model.pt --data data/demos_seen15 [--behaviors "move left,move right"]
//                 [--condition behavior|command] [--every-episode N] [--prior]
//                 [--translation-decode local_mean|argmax]
//
// Columns: episode, behavior, target xyz (m), predicted xyz, tool xyz at the observation (forward
// kinematics of the recorded joint positions), the error in cm, target and predicted rotation bins;
// for a model with object_prior also the object it located (the anchor, m).
//
// With --prior (a model trained with tool_prior and/or object_prior), instead one line per
// instruction in the data: the mean of each Gaussian over the target's offset (from the tool tip;
// from the located object) and its per-axis width, in metres (a width near or beyond the bounds'
// half-extent means the prior is flat along that axis).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <sstream>
#include <string>

#include "services/actor/policy.h"
#include "services/actor/policy_impl.h"
#include "services/actor/tool_state.h"
#include "services/common/config.h"
#include "services/demos/demo_format.h"

using namespace behact;
using namespace behact::actor;
using behact::demos::Episode;
using behact::demos::Keyframe;

namespace {

int PrintPriors(Policy& policy, const std::vector<Episode>& episodes, const std::set<std::string>& only,
                bool by_command, const CellConfig& cell) {
  PolicyImpl& m = *policy.impl();
  if (!m.net || !(m.config.tool_prior || m.config.object_prior)) {
    std::fprintf(stderr, "inspect_actor: --prior needs a model trained with tool_prior or object_prior\n");
    return 1;
  }
  std::set<std::string> instructions;
  for (const Episode& ep : episodes) {
    for (const Keyframe& k : ep.keyframes) {
      if (only.empty() || only.count(k.behavior)) instructions.insert(by_command ? ep.command : k.behavior);
    }
  }
  // Normalised coordinates span [-1, 1] over the bounds: one unit is half the extent.
  const Eigen::Vector3d half = 0.5 * cell.bounds.extent_m();
  torch::NoGradGuard no_grad;
  std::printf("instruction%s%s\n", m.config.tool_prior ? " tool_mean_xyz_m tool_sigma_xyz_m" : "",
              m.config.object_prior ? " object_mean_xyz_m object_sigma_xyz_m" : "");
  auto print = [&](const std::pair<torch::Tensor, torch::Tensor>& g) {
    double mu[3], sigma[3];
    for (int a = 0; a < 3; ++a) {
      mu[a] = g.first[0][a].item<double>() * half[a];
      sigma[a] = half[a] / g.second[0][a].item<double>();
    }
    std::printf(" %.3f,%.3f,%.3f %.3f,%.3f,%.3f", mu[0], mu[1], mu[2], sigma[0], sigma[1], sigma[2]);
  };
  for (const std::string& s : instructions) {
    auto text = m.EncodeTexts({s});
    if (!text.ok()) {
      std::printf("\"%s\" error: %s\n", s.c_str(), text.status().ToString().c_str());
      continue;
    }
    const auto pooled = m.net->Instruction(*text).mean(1);
    std::printf("\"%s\"", s.c_str());
    if (m.config.tool_prior) print(m.net->ToolPriorGaussian(pooled));
    if (m.config.object_prior) print(m.net->ObjectPriorGaussian(pooled));
    std::printf("\n");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string model, data, behaviors, condition = "behavior";
  int every = 1;
  bool prior = false;
  TranslationDecode decode = TranslationDecode::kLocalMean;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    const char* v = nullptr;
    if (a == "--model" && (v = value()))
      model = v;
    else if (a == "--data" && (v = value()))
      data = v;
    else if (a == "--behaviors" && (v = value()))
      behaviors = v;
    else if (a == "--condition" && (v = value()))
      condition = v;
    else if (a == "--every-episode" && (v = value()))
      every = std::max(1, std::atoi(v));
    else if (a == "--prior")
      prior = true;
    else if (a == "--translation-decode" && (v = value())) {
      auto d = ParseTranslationDecode(v);
      if (!d.ok()) {
        std::fprintf(stderr, "inspect_actor: %s\n", d.status().message().c_str());
        return 2;
      }
      decode = *d;
    } else {
      std::fprintf(stderr,
                   "usage: inspect_actor --model PATH --data DIR [--behaviors LIST] [--condition behavior|command] "
                   "[--every-episode N] [--prior] [--translation-decode local_mean|argmax]\n");
      return 2;
    }
  }
  if (model.empty() || data.empty()) {
    std::fprintf(stderr, "inspect_actor: --model and --data are required\n");
    return 2;
  }
  std::set<std::string> only;
  std::stringstream ss(behaviors);
  for (std::string b; std::getline(ss, b, ',');) only.insert(b);
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  auto tool_state =
      cell.ok() ? ToolStateEncoder::Create(*cell, true) : StatusOr<std::unique_ptr<ToolStateEncoder>>(cell.status());
  if (!tool_state.ok()) {
    std::fprintf(stderr, "inspect_actor: %s\n", tool_state.status().ToString().c_str());
    return 1;
  }
  Policy::SetThreads(1);
  auto policy = Policy::Load(model, *cell);
  auto episodes = demos::LoadDataset(data);
  if (!policy.ok() || !episodes.ok()) {
    std::fprintf(stderr, "inspect_actor: %s\n",
                 (!policy.ok() ? policy.status() : episodes.status()).ToString().c_str());
    return 1;
  }
  (*policy)->set_translation_decode(decode);
  if (prior) return PrintPriors(**policy, *episodes, only, condition == "command", *cell);
  PolicyImpl& impl = *(*policy)->impl();
  const bool anchors = impl.net && impl.config.object_prior;
  if (anchors) impl.net->keep_anchor = true;
  std::printf("episode behavior target_xyz predicted_xyz tool_xyz error_cm target_bins predicted_bins%s\n",
              anchors ? " anchor_xyz" : "");
  for (size_t e = 0; e < episodes->size(); e += size_t(every)) {
    const Episode& ep = (*episodes)[e];
    for (const Keyframe& k : ep.keyframes) {
      if (!only.empty() && !only.count(k.behavior)) continue;
      const std::string instruction = condition == "command" ? ep.command : k.behavior;
      auto r = (*policy)->Predict({{&k.observation, instruction}});
      if (!r[0].ok()) {
        std::printf("%s %s error: %s\n", ep.name.c_str(), k.behavior.c_str(), r[0].status().ToString().c_str());
        continue;
      }
      const auto pose = (*tool_state)->ToolPose(k.observation);
      const Eigen::Vector3d tool =
          pose.ok() ? Eigen::Vector3d(pose->translation()) : Eigen::Vector3d::Constant(std::nan(""));
      const Eigen::Vector3d t = k.target.T_base_tool.translation(), p = r[0]->position_m;
      const Eigen::Vector3i tb = k.action.rotation_bins, pb = r[0]->action.rotation_bins;
      std::printf("%s \"%s\" %.3f,%.3f,%.3f %.3f,%.3f,%.3f %.3f,%.3f,%.3f %.1f %d,%d,%d %d,%d,%d", ep.name.c_str(),
                  k.behavior.c_str(), t.x(), t.y(), t.z(), p.x(), p.y(), p.z(), tool.x(), tool.y(), tool.z(),
                  100 * (p - t).norm(), tb.x(), tb.y(), tb.z(), pb.x(), pb.y(), pb.z());
      if (anchors && impl.net->last_anchor.defined()) {
        const Eigen::Vector3d a = impl.net->LastAnchorM(0, cell->bounds);
        std::printf(" %.3f,%.3f,%.3f", a.x(), a.y(), a.z());
      }
      std::printf("\n");
    }
  }
  return 0;
}
