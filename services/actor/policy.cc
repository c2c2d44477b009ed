// The actor's policy: building and loading networks, batched prediction and its decode (LibTorch).
#include "services/actor/policy_impl.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "services/actor/checkpoint.h"

namespace behact::actor {
namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }
// Chunks of a batch per thread: more than one, so that a thread the kernel pre-empts for a while
// (gRPC's threads share the cores) leaves its next chunk to the other. 1, 2 and 4 measure alike
// in bench_actor.
constexpr int kPiecesPerThread = 2;

}  // namespace

std::string SaveModuleBytes(const torch::nn::Module& m) {
  torch::serialize::OutputArchive ar;
  m.save(ar);
  std::ostringstream os;
  ar.save_to(os);
  return os.str();
}

Status LoadModuleBytes(torch::nn::Module& m, const std::string& bytes, const std::string& what) {
  try {
    torch::serialize::InputArchive ar;
    std::istringstream is(bytes);
    ar.load_from(is);
    m.load(ar);
  } catch (const std::exception& e) {
    std::string msg = e.what();
    if (msg.size() > 300) msg.resize(300);
    return DataLossError(what + ": cannot load weights: " + msg);
  }
  return Status::Ok();
}

PolicyImpl::PolicyImpl(const ActorConfig& c, const CellConfig& cl)
    : config(c),
      cell(cl),
      actor_grid(cl.bounds, c.actor_grid_dims()),
      cell_grid(cl.grid()),
      binner(cl.rotation_resolution_deg),
      voxelizer(actor_grid) {
  if (c.c2farm()) {
    const Eigen::Vector3d half = 0.5 * c.c2f_crop_fraction * cl.bounds.extent_m();
    SceneBounds box;
    box.min_m = -half;
    box.max_m = half;
    box_grid = std::make_unique<VoxelGrid>(box, c.c2f_grid);
    box_voxelizer = std::make_unique<Voxelizer>(*box_grid);
  }
}

void PolicyImpl::BuildNet(int text_tokens, int text_dim, int vocab_size) {
  if (config.c2farm()) {
    c2f = C2FNet(config, text_tokens, text_dim, vocab_size, binner.bins_per_axis());
  } else {
    net = ActorNet(config, text_tokens, text_dim, vocab_size, binner.bins_per_axis());
  }
}

torch::nn::Module& PolicyImpl::module() const {
  if (c2f) return *c2f.ptr();
  return *net.ptr();
}

StatusOr<torch::Tensor> PolicyImpl::EncodeTexts(const std::vector<std::string>& texts) {
  std::vector<torch::Tensor> rows;
  rows.reserve(texts.size());
  for (const auto& t : texts) {
    BEHACT_ASSIGN_OR_RETURN(torch::Tensor r, text->Encode(t));
    rows.push_back(r);
  }
  return torch::stack(rows);
}

nlohmann::json PolicyImpl::Meta() const {
  return {{"format", "behact-actor/1"},
          {"architecture", config.architecture},
          {"config", config.ToJson()},
          {"text_encoder", text->ToJson()},
          {"training_steps", training_steps},
          {"trainer", trainer_state},
          {"cell_bounds_min_m", {cell.bounds.min_m.x(), cell.bounds.min_m.y(), cell.bounds.min_m.z()}},
          {"cell_bounds_max_m", {cell.bounds.max_m.x(), cell.bounds.max_m.y(), cell.bounds.max_m.z()}},
          {"rotation_resolution_deg", cell.rotation_resolution_deg}};
}

StatusOr<TranslationDecode> ParseTranslationDecode(const std::string& name) {
  if (name == "argmax") return TranslationDecode::kArgmax;
  if (name == "local_mean") return TranslationDecode::kLocalMean;
  return InvalidArgumentError("translation decode must be argmax or local_mean, not '" + name + "'");
}

const char* TranslationDecodeName(TranslationDecode d) {
  return d == TranslationDecode::kArgmax ? "argmax" : "local_mean";
}

Eigen::Vector3d DecodeTranslation(const VoxelGrid& grid, const float* logits, int64_t flat, TranslationDecode mode) {
  const Eigen::Vector3i best = grid.UnflattenIndex(flat);
  if (mode == TranslationDecode::kArgmax) return *grid.IndexToCenter(best);
  // Weights relative to the best logit (<= 1 each), so exp never overflows.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double weight_sum = 0;
  for (int dx = -1; dx <= 1; ++dx) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dz = -1; dz <= 1; ++dz) {
        const Eigen::Vector3i n = best + Eigen::Vector3i(dx, dy, dz);
        if (!grid.IsValidIndex(n)) continue;
        const double w = std::exp(double(logits[grid.FlatIndex(n)]) - double(logits[flat]));
        sum += w * *grid.IndexToCenter(n);
        weight_sum += w;
      }
    }
  }
  return sum / weight_sum;  // the best voxel itself weighs 1
}

Prediction PolicyImpl::Decode(const NetOutput& out, int64_t row) const {
  Prediction p;
  if (net) {  // c2farm's DecodeC2F fills the translation from its two levels
    const torch::Tensor logits = out.translation[row].contiguous();
    const int64_t flat = logits.argmax().item<int64_t>();
    p.translation_confidence = torch::softmax(logits, 0)[flat].item<float>();
    p.actor_voxel = actor_grid.UnflattenIndex(flat);
    p.position_m = DecodeTranslation(actor_grid, logits.data_ptr<float>(), flat, translation_decode);
    Eigen::Vector3i cell_idx;
    if (!cell_grid.TryPointToIndex(p.position_m, &cell_idx)) cell_idx = cell_grid.dims() / 2;
    p.action.voxel = cell_idx;
  }
  auto rot = torch::softmax(out.rotation[row], -1);
  auto rmax = rot.max(-1);
  auto rv = std::get<0>(rmax), ri = std::get<1>(rmax);
  p.rotation_confidence = 1.f;
  for (int a = 0; a < 3; ++a) {
    p.action.rotation_bins[a] = int(ri[a].item<int64_t>());
    p.rotation_confidence *= rv[a].item<float>();
  }
  auto su = torch::softmax(out.suction[row], -1);
  p.action.suction_on = su[1].item<float>() > su[0].item<float>();
  p.suction_confidence = std::max(su[0].item<float>(), su[1].item<float>());
  return p;
}

Policy::Policy(std::unique_ptr<PolicyImpl> impl) : impl_(std::move(impl)) {}
Policy::~Policy() = default;

StatusOr<std::unique_ptr<Policy>> Policy::Create(const ActorConfig& config, const CellConfig& cell,
                                                 const std::vector<std::string>& instructions, uint64_t seed) {
  BEHACT_RETURN_IF_ERROR(config.Validate());
  BEHACT_RETURN_IF_ERROR(cell.bounds.Validate());
  try {
    auto impl = std::make_unique<PolicyImpl>(config, cell);
    BEHACT_ASSIGN_OR_RETURN(impl->tool, ToolStateEncoder::Create(cell, config.tool_state));
    BEHACT_ASSIGN_OR_RETURN(impl->text, MakeTextEncoder(config, TokenTextEncoder::BuildVocab(instructions)));
    torch::manual_seed(seed);
    impl->BuildNet(impl->text->tokens(), impl->text->dim(), impl->text->vocab_size());
    return std::unique_ptr<Policy>(new Policy(std::move(impl)));
  } catch (const std::exception& e) {
    return InternalError(std::string("cannot build the actor network: ") + e.what());
  }
}

StatusOr<std::unique_ptr<Policy>> Policy::Load(const std::string& path_in, const CellConfig& cell) {
  std::string path = path_in;
  if (std::filesystem::is_directory(path)) path = (std::filesystem::path(path) / "model.pt").string();
  BEHACT_ASSIGN_OR_RETURN(CheckpointContents ck, ReadCheckpointFile(path));
  try {
    if (ck.meta.value("format", "") != "behact-actor/1") return DataLossError(path + ": unknown checkpoint format");
    BEHACT_ASSIGN_OR_RETURN(ActorConfig config, ActorConfigFromJson(ck.meta.at("config"), path + ": config"));
    auto impl = std::make_unique<PolicyImpl>(config, cell);
    BEHACT_ASSIGN_OR_RETURN(impl->tool, ToolStateEncoder::Create(cell, config.tool_state));
    const auto& te = ck.meta.at("text_encoder");
    std::vector<std::string> vocab;
    if (te.value("type", "token") == "token") vocab = te.at("vocab").get<std::vector<std::string>>();
    BEHACT_ASSIGN_OR_RETURN(impl->text, MakeTextEncoder(config, vocab));
    impl->BuildNet(impl->text->tokens(), impl->text->dim(), impl->text->vocab_size());
    BEHACT_RETURN_IF_ERROR(LoadModuleBytes(impl->module(), ck.model_bytes, path));
    impl->training_steps = ck.meta.value("training_steps", int64_t{0});
    impl->trainer_state = ck.meta.value("trainer", nlohmann::json::object());
    impl->optimizer_bytes = std::move(ck.optimizer_bytes);
    return std::unique_ptr<Policy>(new Policy(std::move(impl)));
  } catch (const std::exception& e) {
    return DataLossError(path + ": bad checkpoint: " + e.what());
  }
}

StatusOr<std::unique_ptr<Policy>> Policy::LoadEnsemble(const std::vector<std::string>& paths, const CellConfig& cell) {
  if (paths.empty()) return InvalidArgumentError("an ensemble needs at least one checkpoint");
  BEHACT_ASSIGN_OR_RETURN(std::unique_ptr<Policy> first, Load(paths[0], cell));
  PolicyImpl& m = *first->impl_;
  if (paths.size() > 1 && m.config.c2farm()) {
    return InvalidArgumentError(paths[0] + ": an ensemble needs the perceiver architecture, not c2farm");
  }
  // The members must be the same network reading the same inputs: the config apart from its
  // training section, and the text encoder (its vocabulary fixes the token ids).
  auto network_of = [](const PolicyImpl& p) {
    nlohmann::json c = p.config.ToJson();
    c.erase("training");
    return c;
  };
  const nlohmann::json want_config = network_of(m), want_text = m.text->ToJson();
  for (size_t i = 1; i < paths.size(); ++i) {
    BEHACT_ASSIGN_OR_RETURN(std::unique_ptr<Policy> member, Load(paths[i], cell));
    PolicyImpl& o = *member->impl_;
    if (network_of(o) != want_config) {
      return InvalidArgumentError(paths[i] + ": its network config differs from " + paths[0] +
                                  "'s; an ensemble's checkpoints must share it (apart from training)");
    }
    if (o.text->ToJson() != want_text) {
      return InvalidArgumentError(paths[i] + ": its text encoder (vocabulary) differs from " + paths[0] + "'s");
    }
    o.net->eval();
    m.ensemble.push_back(o.net);
  }
  return first;
}

int Policy::ensemble_extra_members() const { return int(impl_->ensemble.size()); }

std::vector<StatusOr<Prediction>> Policy::Predict(const std::vector<PredictInput>& inputs, PredictTiming* timing) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  PolicyImpl& m = *impl_;
  std::vector<StatusOr<Prediction>> results(inputs.size(), Status(StatusCode::kInternal, "not computed"));
  const auto t0 = Clock::now();
  const int64_t N = m.actor_grid.num_voxels();
  try {
    torch::NoGradGuard no_grad;
    auto voxels = torch::empty({int64_t(inputs.size()), N, kVoxelFeatures});
    const int P = m.tool->inputs();
    std::vector<float> proprio;  // [rows, P]
    std::vector<torch::Tensor> texts;
    std::vector<size_t> ok_items;
    // c2farm: each item's point cloud (the level-2 box is voxelized from it after level 1),
    // cropped to the bounds grown by half a box.
    const bool c2farm = m.config.c2farm();
    std::vector<PointCloud> clouds(c2farm ? inputs.size() : 0);
    SceneBounds crop = m.cell.bounds;
    if (c2farm) crop.min_m += m.box_grid->bounds().min_m, crop.max_m += m.box_grid->bounds().max_m;
    SparseVoxels sparse;
    for (size_t i = 0; i < inputs.size(); ++i) {
      if (!inputs[i].observation) {
        results[i] = InvalidArgumentError("missing observation");
        continue;
      }
      const int64_t row = int64_t(ok_items.size());
      auto tool_pose = m.tool->ToolPose(*inputs[i].observation);
      if (!tool_pose.ok()) {
        results[i] = tool_pose.status();
        continue;
      }
      Status s;
      if (c2farm) {
        PointCloud& cloud = clouds[size_t(row)];
        cloud.clear();
        if (inputs[i].observation->frames.empty()) s = InvalidArgumentError("observation has no camera frames");
        for (const RgbdFrame& f : inputs[i].observation->frames) {
          if (!s.ok()) break;
          auto n = BackProject(f, &crop, &cloud);
          if (!n.ok()) s = n.status();
        }
        if (s.ok() && m.voxelizer.Voxelize(ViewOf(cloud), &sparse) == 0) {
          s = InvalidArgumentError("no valid depth inside the workspace bounds (empty or all-invalid depth)");
        }
        if (s.ok()) m.voxelizer.ToDense(sparse, voxels[row].data_ptr<float>());
      } else {
        s = m.voxelizer.VoxelizeFrames(inputs[i].observation->frames, voxels[row].data_ptr<float>());
      }
      if (!s.ok()) {
        results[i] = s;
        continue;
      }
      auto text = m.text->Encode(inputs[i].instruction);
      if (!text.ok()) {
        results[i] = text.status();
        continue;
      }
      texts.push_back(*text);
      proprio.resize(proprio.size() + size_t(P));
      m.tool->Features(inputs[i].observation->suction_on, *tool_pose, proprio.data() + proprio.size() - size_t(P));
      ok_items.push_back(i);
    }
    if (timing) timing->preprocess_ms = MsSince(t0), timing->batch = int(ok_items.size());
    if (ok_items.empty()) return results;
    const int64_t B = int64_t(ok_items.size());
    const auto t1 = Clock::now();
    m.module().eval();
    if (c2farm) {
      std::vector<const PointCloud*> cl;
      for (int64_t r = 0; r < B; ++r) cl.push_back(&clouds[size_t(r)]);
      std::vector<Eigen::Vector3d> centres;
      torch::Tensor q1;
      auto out = m.C2FInfer(voxels.narrow(0, 0, B), cl, torch::from_blob(proprio.data(), {B, P}).clone(),
                            torch::stack(texts), &centres, &q1);
      const double model_ms = MsSince(t1);  // includes the level-2 voxelization (about 1%)
      if (timing) timing->model_ms = model_ms;
      m.stats.items += B, m.stats.batches += 1, m.stats.model_ms += model_ms;
      for (int64_t r = 0; r < B; ++r) results[ok_items[size_t(r)]] = m.DecodeC2F(out, q1, centres[size_t(r)], r);
      return results;
    }
    const torch::Tensor in_voxels = voxels.narrow(0, 0, B),
                        in_proprio = torch::from_blob(proprio.data(), {B, P}).clone(), in_text = torch::stack(texts);
    // Rows [r0, r0 + n): the forward (each member's, for an ensemble) and the decode.
    auto run_rows = [&](int64_t r0, int64_t n) {
      const torch::Tensor v = in_voxels.narrow(0, r0, n), pr = in_proprio.narrow(0, r0, n),
                          tx = in_text.narrow(0, r0, n);
      auto out = m.net->forward(v, pr, tx);
      if (!m.ensemble.empty()) {
        // The members' mean log-probabilities (a normalised geometric mean of their distributions).
        torch::Tensor t = torch::log_softmax(out.translation, 1), r = torch::log_softmax(out.rotation, -1),
                      su = torch::log_softmax(out.suction, -1);
        for (ActorNet& e : m.ensemble) {
          const NetOutput o = e->forward(v, pr, tx);
          t += torch::log_softmax(o.translation, 1);
          r += torch::log_softmax(o.rotation, -1);
          su += torch::log_softmax(o.suction, -1);
        }
        const double k = double(m.ensemble.size() + 1);
        out.translation = t / k, out.rotation = r / k, out.suction = su / k;
      }
      for (int64_t r = 0; r < n; ++r) results[ok_items[size_t(r0 + r)]] = m.Decode(out, r);
    };
    // A batch's rows are split over the cores (RowParallel), in up to kPiecesPerThread chunks per
    // thread, claimed by whichever thread is free; one item keeps LibTorch's intra-op threads.
    // keep_anchor (inspection) writes the network's state, so it stays on one thread.
    const int threads = m.net->keep_anchor ? 1 : ForwardThreads();
    if (threads <= 1 || B == 1) {
      run_rows(0, B);
    } else {
      if (!m.rows || m.rows->threads() != threads) m.rows = std::make_unique<RowParallel>(threads);
      const int pieces = int(std::min<int64_t>(int64_t(kPiecesPerThread) * threads, B));
      m.rows->Run(pieces, [&](int i) {
        torch::NoGradGuard no_grad_here;  // grad mode is per thread
        const int64_t r0 = B * i / pieces, r1 = B * (i + 1) / pieces;
        run_rows(r0, r1 - r0);
      });
    }
    const double model_ms = MsSince(t1);
    if (timing) timing->model_ms = model_ms;
    m.stats.items += B, m.stats.batches += 1, m.stats.model_ms += model_ms;
  } catch (const std::exception& e) {
    std::string msg = e.what();
    if (msg.size() > 300) msg.resize(300);
    for (auto& r : results)
      if (!r.ok() && r.status().code() == StatusCode::kInternal) r = InternalError("actor forward failed: " + msg);
  }
  return results;
}

Status Policy::Save(const std::string& path) const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  if (!impl_->ensemble.empty()) {
    return FailedPreconditionError("an ensemble of " + std::to_string(impl_->ensemble.size() + 1) +
                                   " checkpoints cannot be saved as one; its members are the checkpoints");
  }
  try {
    return WriteCheckpointFile(path, impl_->Meta(), SaveModuleBytes(impl_->module()), impl_->optimizer_bytes);
  } catch (const std::exception& e) {
    return InternalError(std::string("cannot serialise the actor: ") + e.what());
  }
}

const ActorConfig& Policy::config() const { return impl_->config; }
const CellConfig& Policy::cell() const { return impl_->cell; }
std::string Policy::text_encoder_name() const { return impl_->text->name(); }
int64_t Policy::parameter_count() const {
  int64_t n = 0;
  for (const auto& p : impl_->module().parameters()) n += p.numel();
  return n * int64_t(impl_->ensemble.size() + 1);
}
int64_t Policy::training_steps() const { return impl_->training_steps; }
double Policy::forward_flops_per_sample() const {
  return impl_->c2f ? impl_->c2f->FlopsPerSample() : impl_->net->FlopsPerSample() * double(impl_->ensemble.size() + 1);
}
Policy::ForwardStats Policy::forward_stats() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->stats;
}

void Policy::set_translation_decode(TranslationDecode d) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->translation_decode = d;
}

TranslationDecode Policy::translation_decode() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->translation_decode;
}

void Policy::ResetForwardStats() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->stats = ForwardStats{};
}

}  // namespace behact::actor
