#include "tools/train_cli.h"

#include <cstdio>
#include <iostream>
#include <string>

#include "services/actor/trainer.h"
#include "services/common/cli.h"
#include "services/common/log.h"

namespace behact::tools {

using actor::Train;
using actor::TrainOptions;

int TrainMain(int argc, char** argv) {
  TrainOptions o;
  std::string log_level = "info", progress;
  bool no_augment = false, no_language = false;
  CLI::App app("Trains the actor on recorded demonstrations (behact-demos/1).", "behact train");
  app.add_option("--data", o.data_dirs, "demonstrations in behact-demos/1 format (repeatable)")
      ->type_name("DIR")
      ->allow_extra_args(false);
  app.add_option("--preset", o.preset, "actor preset (configs/actor_c2farm.json: the C2FARM-BC-style baseline)")
      ->type_name("FILE")
      ->capture_default_str();
  app.add_option("--out", o.out_dir, "model.pt, curve.csv, curve.png, report.json go here")
      ->type_name("RUN_DIR")
      ->required();
  app.add_option("--steps", o.steps, "total training steps (default: the preset's)")->check(cli::NonNegative());
  app.add_option("--seed", o.seed, "seed; a fixed seed makes runs repeatable")
      ->check(cli::NonNegative())
      ->capture_default_str();
  app.add_flag("--resume", o.resume, "continue from RUN_DIR/model.pt");
  cli::OneOf(app.add_option("--condition", o.condition, "instruction = keyframe behavior or episode command"),
             {"behavior", "command"})
      ->capture_default_str();
  app.add_flag("--no-augment", no_augment, "no SE(3) augmentation");
  app.add_option("--augment-no-yaw", o.augment_no_yaw,
                 "comma-separated behaviors augmented without yaw (targets that are a direction in the base frame, "
                 "e.g. \"move left,move right\"); replaces the preset's training.augment_no_yaw")
      ->type_name("LIST")
      ->delimiter(',')
      ->allow_extra_args(false);
  app.add_flag("--no-language", no_language, "zero the language tokens (ablation)");
  cli::OneOf(app.add_option("--tool-state", o.tool_state,
                            "the tool pose (from the joint positions) as input (default: the preset's)"),
             {"on", "off"});
  app.add_option("--append-corrections", o.append_corrections,
                 "HG-DAgger and teaching: add corrected keyframes or new demonstrations (a dataset or episode "
                 "dir; repeatable) to the run's data and continue from RUN_DIR/model.pt")
      ->type_name("PATH")
      ->allow_extra_args(false);
  app.add_option("--correction-weight", o.correction_weight,
                 "a correction keyframe (RUN_DIR/corrections/; in a mixed episode the ones marked correction) is "
                 "drawn W times as often as a base keyframe")
      ->type_name("W")
      ->check(cli::Positive())
      ->capture_default_str();
  app.add_option("--extra-steps", o.extra_steps, "steps to add with --append-corrections (default preset steps / 4)")
      ->check(cli::Positive());
  app.add_option("--batch", o.batch_size, "batch size (default: the preset's)")->check(cli::Positive());
  app.add_option("--learning-rate", o.learning_rate,
                 "the schedule's peak learning rate (default: the preset's; a continued run: its checkpoint's)")
      ->type_name("LR")
      ->check(CLI::PositiveNumber);
  app.add_option("--snapshot-every", o.snapshot_every,
                 "keep RUN_DIR/snapshots/model_<step>.pt every N steps (default: the preset's)")
      ->check(cli::NonNegative());
  cli::AddPositive(app, "--threads", &o.threads, "LibTorch intra-op threads");
  app.add_flag("--validate-on-train", o.validate_on_train,
               "report accuracy on the training keyframes instead of held-out episodes");
  app.add_option("--stop-at-accuracy", o.stop_at_accuracy,
                 "stop once validation translation accuracy >= X (checked every <= 25 steps)")
      ->type_name("X");
  cli::OneOf(app.add_option("--progress", progress, "progress display (default: bar on a terminal)"), {"bar", "plain"});
  cli::AddCell(app, &o.cell);
  cli::AddLogLevel(app, &log_level);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  if (o.data_dirs.empty() && !o.resume && o.append_corrections.empty()) {
    return cli::BadFlag("behact train", "--data DIR is required");
  }
  o.augment = !no_augment;
  o.language = !no_language;
  if (!progress.empty()) o.progress = progress == "bar" ? 1 : 0;
  if (Status s = log::Init("behact-train", log_level); !s.ok()) return cli::BadFlag("behact train", s.message());
  auto r = Train(o, std::cerr);
  if (!r.ok()) {
    std::fprintf(stderr, "behact train: %s\n", r.status().ToString().c_str());
    return 1;
  }
  std::printf(
      "trained steps=%lld val_translation_acc=%.4f val_rotation_acc=%.4f val_suction_acc=%.4f "
      "train_samples=%d val_samples=%d ms_per_step=%.1f out=%s\n",
      static_cast<long long>(r->steps), r->val_translation_acc, r->val_rotation_acc, r->val_suction_acc,
      r->train_samples, r->val_samples, r->ms_per_step, o.out_dir.c_str());
  return 0;
}

}  // namespace behact::tools
