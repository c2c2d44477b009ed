// Behavior-cloning training loop for the actor (LibTorch).
#include "services/actor/trainer.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <sstream>

#include "services/actor/augmentation.h"
#include "services/actor/policy_impl.h"
#include "services/charts/charts.h"
#include "services/common/config.h"
#include "services/common/log.h"
#include "services/demos/demo_format.h"

namespace behact::actor {
using demos::Episode;
using demos::Keyframe;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

struct Sample {
  PointCloud cloud;          // base frame, cropped to the bounds grown by the augmentation range
  Eigen::Vector3d target_m;  // tool position
  Eigen::Quaterniond target_q;
  bool suction_target = false;
  bool suction_state = false;
  Eigen::Isometry3d tool_pose = Eigen::Isometry3d::Identity();  // at the observation (tool_state)
  std::string instruction;
  std::string behavior;     // the keyframe's behavior (also under command conditioning)
  bool augment_yaw = true;  // false for the behaviors of augment_no_yaw
  torch::Tensor text;       // encoded instruction
  int episode = 0;
  bool correction = false;  // drawn correction_weight times as often (TrainOptions)
  bool correction_set = false;  // from RUN_DIR/corrections/: always trained on, never held out
};

struct Labels {
  int64_t flat = 0;
  Eigen::Vector3i voxel, bins;
  bool suction = false;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  // the (augmented) target
  int64_t flat2 = 0;  // c2farm: the target's voxel in the level-2 box around its level-1 voxel
};

struct Batch {
  torch::Tensor voxels, proprio, text, trans, rot, suc;
  torch::Tensor voxels2, trans2;  // c2farm: the teacher-forced level-2 boxes and their labels
  std::vector<Labels> labels;
};

std::string FormatDuration(double s) {
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof(buf), "%dh%02dm", int(s / 3600), int(std::fmod(s, 3600) / 60));
  else if (s >= 60)
    std::snprintf(buf, sizeof(buf), "%dm%02ds", int(s / 60), int(std::fmod(s, 60)));
  else
    std::snprintf(buf, sizeof(buf), "%.0fs", s);
  return buf;
}

Status CopyCorrections(const std::string& src_in, const fs::path& run_dir, std::vector<std::string>* dirs) {
  std::error_code ec;
  // A file names its directory: DIR/index.json or EPISODE/episode.json.
  const std::string src = fs::is_regular_file(src_in) ? fs::path(src_in).parent_path().string() : src_in;
  const fs::path root = run_dir / "corrections";
  fs::create_directories(root, ec);
  int n = 0;
  for (auto& e : fs::directory_iterator(root, ec)) (void)e, ++n;
  char name[32];
  std::snprintf(name, sizeof(name), "set%03d", n);
  const fs::path dst = root / name;
  if (fs::exists(fs::path(src) / "index.json")) {
    fs::copy(src, dst, fs::copy_options::recursive, ec);
  } else if (fs::exists(fs::path(src) / "episode.json")) {
    const std::string ep = fs::path(src).filename().string();
    fs::create_directories(dst, ec);
    fs::copy(src, dst / ep, fs::copy_options::recursive, ec);
    if (!ec) BEHACT_RETURN_IF_ERROR(demos::WriteIndex(dst.string(), {ep}));
  } else {
    return InvalidArgumentError("--append-corrections: " + src + " has neither index.json nor episode.json");
  }
  if (ec) return InternalError("cannot copy corrections from " + src + ": " + ec.message());
  dirs->push_back(dst.string());
  return Status::Ok();
}

// The training curve beside curve.csv: curve.png (the loss on a log axis) and
// curve_accuracy.png (validation translation accuracy). A chart that cannot be drawn is logged, not fatal.
void WritePlots(const fs::path& run, const std::vector<std::array<double, 3>>& loss_pts,
                const std::vector<std::array<double, 3>>& acc_pts) {
  charts::LineChart loss{"training loss",         "step", {{"loss", {}}}, /*fraction=*/false, /*log_y=*/true,
                         /*label_points_x=*/false};
  for (const auto& p : loss_pts) loss.series[0].points.push_back({p[0], std::max(p[1], 1e-4)});
  charts::LineChart acc{"validation translation accuracy", "step", {{"translation", {}}}, true, false, false};
  for (const auto& p : acc_pts) acc.series[0].points.push_back({p[0], std::clamp(p[1], 0.0, 1.0)});
  for (const auto& [chart, name] : {std::pair{&loss, "curve.png"}, std::pair{&acc, "curve_accuracy.png"}}) {
    if (chart->series[0].points.empty()) continue;
    const Status s = charts::WriteLineChart((run / name).string(), *chart);
    if (!s.ok()) log::Warn("actor_plot_failed", {{"error", s.message()}});
  }
}

/// Continuing a trained token encoder on instructions with words it never saw: the words are
/// appended to its vocabulary (every known word keeps its id and its trained embedding row, so
/// every instruction it already served encodes and predicts as before), each new row starting at
/// the mean of the trained rows. The new words get their meaning from the demonstrations that
/// use them. Returns the words added (none for a frozen TorchScript encoder, which takes any text).
StatusOr<std::vector<std::string>> GrowVocabulary(PolicyImpl* m, const std::vector<std::string>& texts) {
  auto* tok = dynamic_cast<TokenTextEncoder*>(m->text.get());
  if (tok == nullptr) return std::vector<std::string>{};
  std::vector<std::string> vocab = tok->vocab(), added;
  const std::set<std::string> known(vocab.begin(), vocab.end());
  for (const std::string& w : TokenTextEncoder::BuildVocab(texts)) {
    if (!known.count(w)) added.push_back(w);
  }
  if (added.empty()) return added;
  torch::nn::Embedding* embed = m->net ? &m->net->lang_embed : m->c2f ? &m->c2f->lang_embed : nullptr;
  if (embed == nullptr || !*embed) {
    return FailedPreconditionError("the network has no token embedding to grow (trained without language?)");
  }
  const torch::Tensor old = (*embed)->weight.detach();
  const int64_t old_rows = old.size(0), dim = old.size(1);
  if (old_rows != tok->vocab_size()) {
    return InternalError("token embedding has " + std::to_string(old_rows) + " rows for a vocabulary of " +
                         std::to_string(tok->vocab_size()));
  }
  vocab.insert(vocab.end(), added.begin(), added.end());
  torch::nn::Embedding grown(int64_t(vocab.size()) + 2, dim);
  {
    torch::NoGradGuard no_grad;
    grown->weight.narrow(0, 0, old_rows).copy_(old);
    // Rows 0 and 1 are <pad> and <unk>; the mean is over the trained words.
    const torch::Tensor mean = old_rows > 2 ? old.narrow(0, 2, old_rows - 2).mean(0) : torch::zeros({dim});
    grown->weight.narrow(0, old_rows, int64_t(added.size())).copy_(mean.unsqueeze(0).expand({int64_t(added.size()), dim}));
  }
  if (m->net) {
    m->net->lang_embed = m->net->replace_module("lang_embed", grown);
  } else {
    m->c2f->lang_embed = m->c2f->replace_module("lang_embed", grown);
  }
  const bool closed = tok->ToJson().value("closed", true);
  m->text = std::make_unique<TokenTextEncoder>(std::move(vocab), tok->tokens(), tok->dim(), closed);
  return added;
}

/// The preset's learning rate at `step` of a schedule `total` steps long.
double LearningRate(const TrainingConfig& t, int64_t step, int64_t total) {
  if (t.lr_schedule != "cosine") return t.learning_rate;
  if (step < t.warmup_steps) return t.learning_rate * double(step + 1) / double(t.warmup_steps + 1);
  const double span = double(std::max<int64_t>(1, total - t.warmup_steps));
  const double f = std::min(1.0, double(step - t.warmup_steps) / span);
  return t.learning_rate * (0.05 + 0.95 * 0.5 * (1.0 + std::cos(M_PI * f)));
}

class TrainerImpl {
 public:
  TrainerImpl(const TrainOptions& o, std::ostream& log) : o_(o), log_(log) {}

  /// The run's steps in order: OpenRun, ResolveConfig, PrepareSamples, RestoreOptimizer,
  /// TrainLoop, WriteReport.
  StatusOr<TrainReport> Run();

 private:
  struct StepLosses {
    double total = 0, translation = 0, rotation = 0, suction = 0;
  };
  /// RUN/curve.csv (appended to on resume) and the points of this process's plots.
  struct Curve {
    std::ofstream csv;
    std::vector<std::array<double, 3>> loss_pts, acc_pts;
  };

  /// Checks the options, creates the run directory, reads a resumed run's run.json and copies
  /// corrections in: sets cell_, run_, model_path_, resume_ and dirs_.
  Status OpenRun();
  /// The config from the checkpoint being resumed or from the preset with the options' overrides;
  /// the start and target steps; the run.json fields; the tool-state encoder.
  Status ResolveConfig();
  /// Loads the keyframes, creates a fresh policy (its vocabulary from their instructions), marks
  /// the no-yaw behaviors, encodes the instructions and splits train / validation.
  Status PrepareSamples();
  /// A resumed run's optimizer state from its checkpoint.
  Status RestoreOptimizer(torch::optim::Optimizer& opt);
  /// Steps from start_step_ to target_steps_ (or until stop_at_accuracy), validating, logging
  /// and checkpointing on the way.
  StatusOr<TrainReport> TrainLoop(torch::optim::Optimizer& opt);
  /// One optimizer step on a batch drawn for `step`.
  StepLosses TrainStep(torch::optim::Optimizer& opt, int64_t step, int64_t schedule_start);
  void AppendCurve(Curve* curve, int64_t done, const StepLosses& l, const std::array<double, 3>* acc, double elapsed);
  bool ProgressBar() const;
  /// `acc`: the last validation, if any; `val_now`: it ran at this step.
  void LogProgress(int64_t done, double ema, const std::array<double, 3>* acc, bool val_now, double elapsed);
  /// model.pt, run.json, the plots and a snapshot when one is due.
  Status SaveCheckpoint(torch::optim::Optimizer& opt, int64_t done, Curve* curve);
  /// RUN/report.json.
  void WriteReport(const TrainReport& rep) const;
  Status LoadSamples(const std::vector<std::string>& dirs);
  Labels MakeLabels(const Eigen::Vector3d& p, const Eigen::Quaterniond& q, bool suction) const;
  void BuildBatch(const std::vector<int>& idx, bool augment, std::mt19937_64& rng, Batch* b);
  std::array<double, 3> Validate();
  /// object_prior_get_loss: the weighted anchor-map loss of the batch's "get X" items (0 without any).
  torch::Tensor AnchorLoss(const std::vector<int>& idx, const Batch& b, const NetOutput& out) const;
  Status Checkpoint(torch::optim::Optimizer& opt, int64_t step);

  TrainOptions o_;
  std::ostream& log_;
  CellConfig cell_;
  ActorConfig cfg_;
  std::unique_ptr<ToolStateEncoder> tool_;
  std::unique_ptr<Policy> policy_;
  PolicyImpl* m_ = nullptr;
  std::vector<Sample> samples_;
  std::vector<int> train_idx_, val_idx_;
  std::optional<WeightedSampler> sampler_;  // over train_idx_, corrections weighted
  fs::path run_, model_path_;
  json run_json_;
  bool resume_ = false;
  bool vocabulary_grew_ = false;  // new words appended to a trained token encoder
  std::vector<std::string> dirs_;
  int64_t start_step_ = 0, target_steps_ = 0;
  PointCloud scratch_;
  SparseVoxels sparse_;
  /// The last validation per instruction: {instruction: [translation ok, rotation ok, suction ok, n]}.
  std::map<std::string, std::array<int, 4>> val_by_instruction_;
};

Labels TrainerImpl::MakeLabels(const Eigen::Vector3d& p, const Eigen::Quaterniond& q, bool suction) const {
  Labels l;
  if (!m_->actor_grid.TryPointToIndex(p, &l.voxel)) {
    l.voxel = m_->actor_grid.dims() / 2;
  }
  l.flat = m_->actor_grid.FlatIndex(l.voxel);
  auto bins = m_->binner.QuaternionToBins(q);
  l.bins = bins.ok() ? *bins : Eigen::Vector3i::Zero();
  l.suction = suction;
  l.position_m = p;
  if (cfg_.c2farm()) {
    const Eigen::Vector3d local = p - m_->C2FBoxCentre(l.flat);
    const VoxelGrid& box = *m_->box_grid;
    Eigen::Vector3i v2;
    if (!box.TryPointToIndex(local, &v2)) {  // cannot happen for a target inside its level-1 voxel
      const Eigen::Vector3d rel = (local - box.bounds().min_m).cwiseQuotient(box.voxel_size_m());
      for (int a = 0; a < 3; ++a) v2[a] = std::clamp(int(std::floor(rel[a])), 0, box.dims()[a] - 1);
    }
    l.flat2 = box.FlatIndex(v2);
  }
  return l;
}

Status TrainerImpl::LoadSamples(const std::vector<std::string>& dirs) {
  SceneBounds crop = cell_.bounds;
  const Eigen::Vector3d grow = 0.35 * cell_.bounds.extent_m();
  crop.min_m -= grow;
  crop.max_m += grow;
  int episode_counter = 0;
  const std::string corrections_root = fs::absolute(run_ / "corrections").lexically_normal().string() + "/";
  for (const std::string& dir : dirs) {
    BEHACT_ASSIGN_OR_RETURN(std::vector<Episode> eps, demos::LoadDataset(dir));
    const bool correction_set = fs::absolute(dir).lexically_normal().string().rfind(corrections_root, 0) == 0;
    for (const Episode& e : eps) {
      // An episode that mixes accepted and corrected steps marks the corrected ones.
      const bool marked =
          std::any_of(e.keyframes.begin(), e.keyframes.end(), [](const Keyframe& k) { return k.correction; });
      for (const Keyframe& k : e.keyframes) {
        Sample s;
        for (const RgbdFrame& f : k.observation.frames) {
          auto n = BackProject(f, &crop, &s.cloud);
          if (!n.ok()) return n.status().WithContext(dir + "/" + e.name);
        }
        s.target_m = k.target.T_base_tool.translation();
        s.target_q = Eigen::Quaterniond(k.target.T_base_tool.linear());
        s.suction_target = k.target.suction_on;
        s.suction_state = k.observation.suction_on;
        auto tool = tool_->ToolPose(k.observation);
        if (!tool.ok()) {
          return tool.status().WithContext(dir + "/" + e.name + " keyframe " + std::to_string(k.index) +
                                           " (the tool-state preset needs recorded joint positions)");
        }
        s.tool_pose = *tool;
        s.instruction = o_.condition == "command" ? e.command : k.behavior;
        s.behavior = k.behavior;
        s.episode = episode_counter;
        s.correction = correction_set && (!marked || k.correction);
        s.correction_set = correction_set;
        samples_.push_back(std::move(s));
      }
      ++episode_counter;
    }
  }
  if (samples_.empty()) return InvalidArgumentError("no keyframes in the training data");
  return Status::Ok();
}

void TrainerImpl::BuildBatch(const std::vector<int>& idx, bool augment, std::mt19937_64& rng, Batch* b) {
  const int64_t B = int64_t(idx.size()), N = m_->actor_grid.num_voxels();
  b->voxels = torch::empty({B, N, kVoxelFeatures});
  b->proprio = torch::empty({B, tool_->inputs()});
  b->trans = torch::empty({B}, torch::kInt64);
  b->rot = torch::empty({B, 3}, torch::kInt64);
  b->suc = torch::empty({B}, torch::kInt64);
  b->labels.clear();
  const bool c2farm = cfg_.c2farm();
  if (c2farm) {
    b->voxels2 = torch::empty({B, m_->box_grid->num_voxels(), kVoxelFeatures});
    b->trans2 = torch::empty({B}, torch::kInt64);
  }
  std::vector<torch::Tensor> texts;
  AugmentationOptions ao;
  ao.translation_fraction = cfg_.training.augment_translation_fraction;
  ao.max_yaw_deg = cfg_.training.augment_yaw_deg;
  ao.rotation_resolution_deg = cell_.rotation_resolution_deg;
  AugmentationOptions no_yaw = ao;
  no_yaw.max_yaw_deg = 0;
  for (int64_t r = 0; r < B; ++r) {
    const Sample& s = samples_[size_t(idx[size_t(r)])];
    const Eigen::Isometry3d T = augment ? SampleAugmentation(cell_.bounds, s.target_m, s.augment_yaw ? ao : no_yaw, rng)
                                        : Eigen::Isometry3d::Identity();
    scratch_ = s.cloud;
    if (!T.isApprox(Eigen::Isometry3d::Identity())) TransformCloud(T, &scratch_);
    m_->voxelizer.Voxelize(ViewOf(scratch_), &sparse_);
    m_->voxelizer.ToDense(sparse_, b->voxels[r].data_ptr<float>());
    const Labels l = MakeLabels(T * s.target_m, Eigen::Quaterniond(T.linear()) * s.target_q, s.suction_target);
    tool_->Features(s.suction_state, T * s.tool_pose, b->proprio[r].data_ptr<float>());
    b->trans[r] = l.flat;
    if (c2farm) {
      // Teacher forcing: the level-2 box is centred on the label's level-1 voxel.
      m_->C2FBoxVoxelize(scratch_, m_->C2FBoxCentre(l.flat), b->voxels2[r].data_ptr<float>());
      b->trans2[r] = l.flat2;
    }
    for (int a = 0; a < 3; ++a) b->rot[r][a] = int64_t(l.bins[a]);
    b->suc[r] = l.suction ? 1 : 0;
    b->labels.push_back(l);
    texts.push_back(s.text);
  }
  b->text = torch::stack(texts);
}

torch::Tensor TrainerImpl::AnchorLoss(const std::vector<int>& idx, const Batch& b, const NetOutput& out) const {
  std::vector<int64_t> rows;
  for (size_t r = 0; r < idx.size(); ++r) {
    if (samples_[size_t(idx[r])].instruction.rfind("get ", 0) == 0) rows.push_back(int64_t(r));
  }
  if (rows.empty() || !out.anchor_logits.defined()) return torch::zeros({});
  const auto sel = torch::tensor(rows, torch::kInt64);
  const auto target = b.trans.index_select(0, sel);
  // The target's voxel stays eligible: "get X" puts the tool 2 mm over X's top, which can be in the
  // empty voxel above the surface. Logged within translation_loss.
  const auto seen = b.voxels.index_select(0, sel).select(2, kVoxelFeatures - 1).scatter(1, target.unsqueeze(1), 1.0);
  return torch::nn::functional::cross_entropy(MaskToSeen(out.anchor_logits.index_select(0, sel), seen), target) *
         cfg_.object_prior_get_loss;
}

std::array<double, 3> TrainerImpl::Validate() {
  torch::NoGradGuard no_grad;
  m_->module().eval();
  std::mt19937_64 rng(0);
  int t_ok = 0, r_ok = 0, s_ok = 0, n = 0;
  val_by_instruction_.clear();
  const int bs = std::max(1, cfg_.training.batch_size);
  for (size_t i = 0; i < val_idx_.size(); i += size_t(bs)) {
    std::vector<int> idx(val_idx_.begin() + long(i),
                         val_idx_.begin() + long(std::min(val_idx_.size(), i + size_t(bs))));
    Batch b;
    BuildBatch(idx, false, rng, &b);
    NetOutput out;
    std::vector<Eigen::Vector3d> centres;
    if (cfg_.c2farm()) {
      // As at inference: the level-1 argmax chooses the box (validation is never augmented).
      std::vector<const PointCloud*> clouds;
      for (int k : idx) clouds.push_back(&samples_[size_t(k)].cloud);
      out = m_->C2FInfer(b.voxels, clouds, b.proprio, b.text, &centres, nullptr);
    } else {
      out = m_->net->forward(b.voxels, b.proprio, b.text);
    }
    auto tr = out.translation.argmax(1);
    auto rot = out.rotation.argmax(2);
    auto su = out.suction.argmax(1);
    for (size_t r = 0; r < idx.size(); ++r) {
      const Labels& l = b.labels[r];
      const int t_before = t_ok;
      if (cfg_.c2farm()) {
        // The final (level-2) position within one level-1 voxel of the target, per axis.
        const Eigen::Vector3d pos =
            (centres[r] + *m_->box_grid->IndexToCenter(m_->box_grid->UnflattenIndex(tr[long(r)].item<int64_t>())))
                .cwiseMax(cell_.bounds.min_m)
                .cwiseMin(cell_.bounds.max_m);
        const Eigen::Vector3d err = (pos - l.position_m).cwiseAbs();
        t_ok += (err.array() <= m_->actor_grid.voxel_size_m().array()).all();
      } else {
        const Eigen::Vector3i pv = m_->actor_grid.UnflattenIndex(tr[long(r)].item<int64_t>());
        t_ok += (pv - l.voxel).cwiseAbs().maxCoeff() <= 1;
      }
      bool rr = true;
      for (int a = 0; a < 3; ++a) rr = rr && rot[long(r)][a].item<int64_t>() == l.bins[a];
      r_ok += rr;
      const bool ss = su[long(r)].item<int64_t>() == (l.suction ? 1 : 0);
      s_ok += ss;
      ++n;
      auto& per = val_by_instruction_[samples_[size_t(idx[r])].instruction];
      per[0] += t_ok - t_before, per[1] += rr, per[2] += ss, per[3] += 1;
    }
  }
  m_->module().train();
  if (n == 0) return {0, 0, 0};
  return {double(t_ok) / n, double(r_ok) / n, double(s_ok) / n};
}

Status TrainerImpl::Checkpoint(torch::optim::Optimizer& opt, int64_t step) {
  m_->training_steps = step;
  m_->trainer_state = {{"step", step}, {"seed", o_.seed}};
  torch::serialize::OutputArchive ar;
  opt.save(ar);
  std::ostringstream os;
  ar.save_to(os);
  m_->optimizer_bytes = os.str();
  BEHACT_RETURN_IF_ERROR(policy_->Save((run_ / "model.pt").string()));
  std::ofstream(run_ / "run.json.tmp") << run_json_.dump(1);
  std::error_code ec;
  fs::rename(run_ / "run.json.tmp", run_ / "run.json", ec);
  return Status::Ok();
}

StatusOr<TrainReport> TrainerImpl::Run() {
  BEHACT_RETURN_IF_ERROR(OpenRun());
  BEHACT_RETURN_IF_ERROR(ResolveConfig());
  BEHACT_RETURN_IF_ERROR(PrepareSamples());
  torch::optim::AdamW opt(
      m_->module().parameters(),
      torch::optim::AdamWOptions(cfg_.training.learning_rate).weight_decay(cfg_.training.weight_decay));
  BEHACT_RETURN_IF_ERROR(RestoreOptimizer(opt));
  log::Info("actor_train_start", {{"samples", int64_t(samples_.size())},
                                  {"train", int64_t(train_idx_.size())},
                                  {"val", int64_t(val_idx_.size())},
                                  {"from_step", start_step_},
                                  {"to_step", target_steps_},
                                  {"params", policy_->parameter_count()}});
  BEHACT_ASSIGN_OR_RETURN(TrainReport rep, TrainLoop(opt));
  WriteReport(rep);
  return rep;
}

Status TrainerImpl::OpenRun() {
  if (o_.out_dir.empty()) return InvalidArgumentError("--out RUN_DIR is required");
  if (o_.condition != "behavior" && o_.condition != "command") {
    return InvalidArgumentError("--condition must be behavior or command");
  }
  if (!(o_.correction_weight > 0) || !std::isfinite(o_.correction_weight)) {
    return InvalidArgumentError("--correction-weight must be a finite number > 0, got " +
                                std::to_string(o_.correction_weight));
  }
  run_ = o_.out_dir;
  std::error_code ec;
  fs::create_directories(run_, ec);
  if (ec) return InternalError("cannot create " + run_.string() + ": " + ec.message());
  BEHACT_ASSIGN_OR_RETURN(cell_, LoadCellConfig(ResolveProjectPath(o_.cell)));
  model_path_ = run_ / "model.pt";
  resume_ = o_.resume || !o_.append_corrections.empty();
  dirs_ = o_.data_dirs;
  if (resume_ && fs::exists(run_ / "run.json")) {
    // A resumed run keeps its data, conditioning and no-yaw list unless the options name them.
    BEHACT_ASSIGN_OR_RETURN(run_json_, LoadJsonFile((run_ / "run.json").string()));
    if (dirs_.empty()) dirs_ = run_json_.value("data", std::vector<std::string>{});
    o_.condition = run_json_.value("condition", o_.condition);
    if (o_.augment_no_yaw.empty()) o_.augment_no_yaw = run_json_.value("augment_no_yaw", std::vector<std::string>{});
  }
  if (!o_.append_corrections.empty()) {
    if (!fs::exists(model_path_)) return FailedPreconditionError("--append-corrections needs " + model_path_.string());
    for (const std::string& src : o_.append_corrections) BEHACT_RETURN_IF_ERROR(CopyCorrections(src, run_, &dirs_));
  }
  if (dirs_.empty()) return InvalidArgumentError("--data DIR is required");
  for (auto& d : dirs_) d = fs::absolute(d).string();
  return Status::Ok();
}

Status TrainerImpl::ResolveConfig() {
  target_steps_ = o_.steps;
  if (resume_ && fs::exists(model_path_)) {
    BEHACT_ASSIGN_OR_RETURN(policy_, Policy::Load(model_path_.string(), cell_));
    cfg_ = policy_->config();
    start_step_ = policy_->training_steps();
    if (!o_.append_corrections.empty()) {
      const int extra = o_.extra_steps > 0 ? o_.extra_steps : std::max(1, cfg_.training.steps / 4);
      target_steps_ = start_step_ + extra;
    }
  } else {
    if (!o_.append_corrections.empty()) return FailedPreconditionError("no checkpoint to continue from");
    BEHACT_ASSIGN_OR_RETURN(cfg_, LoadActorConfig(o_.preset));
    if (!o_.language) cfg_.use_language = false;
    if (!o_.augment) cfg_.training.augment = false;
    if (o_.batch_size > 0) cfg_.training.batch_size = o_.batch_size;
    if (!o_.tool_state.empty()) cfg_.tool_state = o_.tool_state == "on";
  }
  if (o_.snapshot_every >= 0) cfg_.training.snapshot_every = o_.snapshot_every;
  if (o_.learning_rate > 0) cfg_.training.learning_rate = o_.learning_rate;
  // The flag (or a resumed run's run.json) replaces the preset's list; the checkpoint records it.
  if (o_.augment_no_yaw.empty()) o_.augment_no_yaw = cfg_.training.augment_no_yaw;
  cfg_.training.augment_no_yaw = o_.augment_no_yaw;
  if (target_steps_ < 0) target_steps_ = cfg_.training.steps;
  Policy::SetThreads(o_.threads);
  run_json_["data"] = dirs_;
  run_json_["condition"] = o_.condition;
  if (!o_.augment_no_yaw.empty()) run_json_["augment_no_yaw"] = o_.augment_no_yaw;
  run_json_["preset"] = o_.preset;
  run_json_["seed"] = o_.seed;
  run_json_["correction_weight"] = o_.correction_weight;
  run_json_["learning_rate"] = cfg_.training.learning_rate;
  BEHACT_ASSIGN_OR_RETURN(tool_, ToolStateEncoder::Create(cell_, cfg_.tool_state));
  return Status::Ok();
}

Status TrainerImpl::PrepareSamples() {
  // Instructions first: a fresh policy's vocabulary comes from them.
  BEHACT_RETURN_IF_ERROR(LoadSamples(dirs_));
  if (!policy_) {
    std::vector<std::string> texts;
    for (auto& s : samples_) texts.push_back(s.instruction);
    BEHACT_ASSIGN_OR_RETURN(policy_, Policy::Create(cfg_, cell_, texts, o_.seed));
  }
  m_ = policy_->impl();
  for (const auto& b : o_.augment_no_yaw) {
    int64_t n = 0;
    for (auto& s : samples_) {
      if (s.behavior != b) continue;
      s.augment_yaw = false;
      ++n;
    }
    if (n == 0) {
      log::Warn("actor_train_augment_no_yaw_unmatched", {{"behavior", b}});  // a typo, or not in this data
    } else {
      log::Info("actor_train_augment_no_yaw", {{"behavior", b}, {"keyframes", n}});
    }
  }
  if (start_step_ > 0) {
    std::vector<std::string> texts;
    for (auto& s : samples_) texts.push_back(s.instruction);
    BEHACT_ASSIGN_OR_RETURN(const std::vector<std::string> added, GrowVocabulary(m_, texts));
    if (!added.empty()) {
      vocabulary_grew_ = true;
      std::string words;
      for (const auto& w : added) words += (words.empty() ? "" : ",") + w;
      log::Info("actor_train_vocabulary_grown", {{"words", words}, {"vocabulary", m_->text->vocab_size() - 2}});
    }
  }
  for (auto& s : samples_) {
    auto t = m_->text->Encode(s.instruction);
    if (!t.ok()) return t.status();
    s.text = *t;
  }
  // Held-out episodes: every k-th episode, k from val_fraction. Corrections and taught
  // demonstrations are few and are what a continued run is for, so they are all trained on; the
  // base data's split is the same with or without them.
  const int episodes = samples_.back().episode + 1;
  const double vf = cfg_.training.val_fraction;
  const int every = (vf > 0 && episodes > 1) ? std::max(2, int(std::round(1.0 / vf))) : 0;
  for (size_t i = 0; i < samples_.size(); ++i) {
    const bool held = !o_.validate_on_train && every > 0 && !samples_[i].correction_set &&
                      (samples_[i].episode % every) == every - 1;
    (held ? val_idx_ : train_idx_).push_back(int(i));
  }
  if (o_.validate_on_train || val_idx_.empty()) val_idx_ = train_idx_;
  std::vector<double> weights;
  int64_t corrections = 0;
  for (int i : train_idx_) {
    const bool c = samples_[size_t(i)].correction;
    corrections += c ? 1 : 0;
    weights.push_back(c ? o_.correction_weight : 1.0);
  }
  BEHACT_ASSIGN_OR_RETURN(sampler_, WeightedSampler::Create(std::move(weights)));
  const int64_t base = int64_t(train_idx_.size()) - corrections;
  if (corrections > 0 || o_.correction_weight != 1.0) {
    const double mass = o_.correction_weight * double(corrections);
    log::Info("actor_train_corrections", {{"correction_keyframes", corrections},
                                          {"base_keyframes", base},
                                          {"correction_weight", o_.correction_weight},
                                          {"correction_draw_share", mass / (mass + double(base))}});
  }
  if (corrections == 0 && o_.correction_weight != 1.0) {
    log::Warn("actor_train_correction_weight_unused", {{"reason", "no correction keyframes in the training split"}});
  }
  return Status::Ok();
}

Status TrainerImpl::RestoreOptimizer(torch::optim::Optimizer& opt) {
  if (start_step_ == 0 || m_->optimizer_bytes.empty()) return Status::Ok();
  if (vocabulary_grew_) {
    // The saved moments are shaped for the old embedding: start the optimizer afresh.
    log::Info("actor_train_optimizer_reset", {{"reason", "the vocabulary grew"}});
    return Status::Ok();
  }
  try {
    torch::serialize::InputArchive ar;
    std::istringstream is(m_->optimizer_bytes);
    ar.load_from(is);
    opt.load(ar);
  } catch (const std::exception& e) {
    return DataLossError(model_path_.string() + ": cannot load optimizer state: " + e.what());
  }
  return Status::Ok();
}

StatusOr<TrainReport> TrainerImpl::TrainLoop(torch::optim::Optimizer& opt) {
  const fs::path csv_path = run_ / "curve.csv";
  const bool new_csv = start_step_ == 0 || !fs::exists(csv_path);
  Curve curve;
  curve.csv.open(csv_path, new_csv ? std::ios::trunc : std::ios::app);
  if (new_csv) {
    curve.csv << "step,loss,translation_loss,rotation_loss,suction_loss,val_translation_acc,val_rotation_acc,"
                 "val_suction_acc,elapsed_s\n";
  }
  TrainReport rep;
  rep.train_samples = int(train_idx_.size());
  rep.val_samples = int(val_idx_.size());
  const auto t0 = Clock::now();
  m_->module().train();
  double ema = -1;
  std::array<double, 3> acc = {0, 0, 0};
  bool have_acc = false;
  // Corrections restart the schedule (warm-up, decay) over their extra steps.
  const int64_t schedule_start = o_.append_corrections.empty() ? 0 : start_step_;
  const int val_every =
      o_.stop_at_accuracy > 0 ? std::min(25, std::max(1, cfg_.training.validate_every)) : cfg_.training.validate_every;
  for (int64_t step = start_step_; step < target_steps_; ++step) {
    const StepLosses l = TrainStep(opt, step, schedule_start);
    ema = ema < 0 ? l.total : 0.9 * ema + 0.1 * l.total;
    const int64_t done = step + 1;
    const double elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
    const bool val_now = (val_every > 0 && done % val_every == 0) || done == target_steps_;
    if (val_now) acc = Validate(), have_acc = true;
    const bool early = val_now && o_.stop_at_accuracy > 0 && acc[0] >= o_.stop_at_accuracy;
    AppendCurve(&curve, done, l, val_now ? &acc : nullptr, elapsed);
    LogProgress(done, ema, have_acc ? &acc : nullptr, val_now, elapsed);
    if ((cfg_.training.checkpoint_every > 0 && done % cfg_.training.checkpoint_every == 0) || done == target_steps_ ||
        early) {
      BEHACT_RETURN_IF_ERROR(SaveCheckpoint(opt, done, &curve));
    }
    rep.final_loss = l.total;
    rep.steps = done;
    if (early) {
      if (ProgressBar()) log_ << '\n';
      log_ << "reached val_translation_acc " << acc[0] << " at step " << done << "; stopping\n";
      break;
    }
  }
  if (target_steps_ <= start_step_) {
    acc = Validate();
    BEHACT_RETURN_IF_ERROR(Checkpoint(opt, start_step_));
    rep.steps = start_step_;
  }
  rep.val_translation_acc = acc[0];
  rep.val_rotation_acc = acc[1];
  rep.val_suction_acc = acc[2];
  rep.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  rep.ms_per_step = rep.steps > start_step_ ? 1000.0 * rep.seconds / double(rep.steps - start_step_) : 0;
  return rep;
}

TrainerImpl::StepLosses TrainerImpl::TrainStep(torch::optim::Optimizer& opt, int64_t step, int64_t schedule_start) {
  // The step's RNG depends on the seed and the step only, so that a resumed run repeats a straight one.
  std::mt19937_64 rng(o_.seed * 0x9E3779B97F4A7C15ull + uint64_t(step) * 0xBF58476D1CE4E5B9ull);
  std::vector<int> idx;
  for (int b = 0; b < cfg_.training.batch_size; ++b) idx.push_back(train_idx_[sampler_->Draw(rng)]);
  Batch b;
  BuildBatch(idx, cfg_.training.augment, rng, &b);
  const double lr_now = LearningRate(cfg_.training, step - schedule_start, target_steps_ - schedule_start);
  for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr_now);
  NetOutput out;
  torch::Tensor lt;
  if (cfg_.c2farm()) {
    // Level 1 over the cell bounds, level 2 over the box around the label's level-1 voxel.
    auto l1 = m_->c2f->Level1(b.voxels, b.proprio, b.text, b.trans);
    out = m_->c2f->Level2(b.voxels2, l1, b.trans2);
    lt = torch::nn::functional::cross_entropy(l1.q, b.trans) +
         torch::nn::functional::cross_entropy(out.translation, b.trans2);
  } else {
    out = m_->net->forward(b.voxels, b.proprio, b.text, b.trans);
    lt = torch::nn::functional::cross_entropy(out.translation, b.trans);
    if (cfg_.object_prior && cfg_.object_prior_get_loss > 0) lt = lt + AnchorLoss(idx, b, out);
  }
  auto lr =
      torch::nn::functional::cross_entropy(out.rotation.reshape({-1, out.rotation.size(2)}), b.rot.reshape({-1})) * 3.0;
  auto ls = torch::nn::functional::cross_entropy(out.suction, b.suc);
  auto loss = lt + lr + ls;
  opt.zero_grad();
  loss.backward();
  opt.step();
  return {loss.item<double>(), lt.item<double>(), lr.item<double>(), ls.item<double>()};
}

void TrainerImpl::AppendCurve(Curve* curve, int64_t done, const StepLosses& l, const std::array<double, 3>* acc,
                              double elapsed) {
  curve->csv << done << ',' << l.total << ',' << l.translation << ',' << l.rotation << ',' << l.suction << ',';
  if (acc) {
    curve->csv << (*acc)[0] << ',' << (*acc)[1] << ',' << (*acc)[2];
  } else {
    curve->csv << ",,";
  }
  curve->csv << ',' << elapsed << '\n';
  curve->loss_pts.push_back({double(done), l.total, 0});
  if (acc) curve->acc_pts.push_back({double(done), (*acc)[0], 0});
}

bool TrainerImpl::ProgressBar() const { return o_.progress == 1 || (o_.progress < 0 && ::isatty(STDERR_FILENO)); }

void TrainerImpl::LogProgress(int64_t done, double ema, const std::array<double, 3>* acc, bool val_now,
                              double elapsed) {
  const double eta = elapsed / double(done - start_step_) * double(target_steps_ - done);
  if (ProgressBar()) {
    const int width = 30, fill = int(width * double(done) / double(target_steps_));
    log_ << "\r[" << std::string(size_t(fill), '#') << std::string(size_t(width - fill), '-') << "] " << done << '/'
         << target_steps_ << " loss " << std::fixed << std::setprecision(3) << ema;
    if (acc) log_ << " val_t " << std::setprecision(2) << (*acc)[0];
    log_ << " ETA " << FormatDuration(eta) << "   " << std::flush;
    if (done == target_steps_) log_ << '\n';
    return;
  }
  const int plain_every = int(std::max<int64_t>(1, (target_steps_ - start_step_) / 20));
  if (done % plain_every == 0 || done == target_steps_ || val_now) {
    log_ << "step " << done << '/' << target_steps_ << " loss " << std::fixed << std::setprecision(4) << ema;
    if (val_now) {
      log_ << " val_translation_acc " << (*acc)[0] << " val_rotation_acc " << (*acc)[1] << " val_suction_acc "
           << (*acc)[2];
    }
    log_ << " elapsed " << FormatDuration(elapsed) << " eta " << FormatDuration(eta) << '\n' << std::flush;
  }
}

Status TrainerImpl::SaveCheckpoint(torch::optim::Optimizer& opt, int64_t done, Curve* curve) {
  curve->csv.flush();
  BEHACT_RETURN_IF_ERROR(Checkpoint(opt, done));
  WritePlots(run_, curve->loss_pts, curve->acc_pts);
  const int snap = cfg_.training.snapshot_every;
  if (snap > 0 && done % snap == 0) {
    std::error_code ec;
    fs::create_directories(run_ / "snapshots", ec);
    fs::copy_file(model_path_, run_ / "snapshots" / ("model_" + std::to_string(done) + ".pt"),
                  fs::copy_options::overwrite_existing, ec);
    if (ec) log::Warn("actor_snapshot_failed", {{"step", done}, {"error", ec.message()}});
  }
  return Status::Ok();
}

void TrainerImpl::WriteReport(const TrainReport& rep) const {
  json report = {{"steps", rep.steps},
                 {"final_loss", rep.final_loss},
                 {"val_translation_acc", rep.val_translation_acc},
                 {"val_rotation_acc", rep.val_rotation_acc},
                 {"val_suction_acc", rep.val_suction_acc},
                 {"train_samples", rep.train_samples},
                 {"val_samples", rep.val_samples},
                 {"seconds", rep.seconds},
                 {"ms_per_step", rep.ms_per_step}};
  // Where the held-out accuracy is lost: the last validation, per instruction.
  json per = json::object();
  for (const auto& [text, c] : val_by_instruction_) {
    per[text] = {{"translation_acc", double(c[0]) / c[3]},
                 {"rotation_acc", double(c[1]) / c[3]},
                 {"suction_acc", double(c[2]) / c[3]},
                 {"keyframes", c[3]}};
  }
  report["val_by_instruction"] = per;
  std::ofstream(run_ / "report.json") << report.dump(1) << '\n';
}

}  // namespace

StatusOr<WeightedSampler> WeightedSampler::Create(std::vector<double> weights) {
  if (weights.empty()) return InvalidArgumentError("nothing to sample from");
  WeightedSampler w;
  double sum = 0;
  for (double x : weights) {
    if (!(x > 0) || !std::isfinite(x)) return InvalidArgumentError("sampling weights must be finite and > 0");
    w.uniform_ = w.uniform_ && x == weights.front();
    sum += x;
    w.cumulative_.push_back(sum);
  }
  return w;
}

size_t WeightedSampler::Draw(std::mt19937_64& rng) const {
  const size_t n = cumulative_.size();
  if (uniform_) return std::uniform_int_distribution<size_t>(0, n - 1)(rng);
  const double u = std::uniform_real_distribution<double>(0.0, cumulative_.back())(rng);
  const size_t i = size_t(std::upper_bound(cumulative_.begin(), cumulative_.end(), u) - cumulative_.begin());
  return std::min(i, n - 1);
}

StatusOr<TrainReport> Train(const TrainOptions& options, std::ostream& log) {
  try {
    TrainerImpl t(options, log);
    return t.Run();
  } catch (const std::exception& e) {
    std::string msg = e.what();
    if (msg.size() > 400) msg.resize(400);
    return InternalError(std::string("training failed: ") + msg);
  }
}

}  // namespace behact::actor
