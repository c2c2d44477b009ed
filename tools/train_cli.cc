#include "tools/train_cli.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <sstream>
#include <string>

#include "services/actor/trainer.h"
#include "services/common/log.h"

namespace behact::tools {
namespace {

const char kUsage[] =
    "usage: behact train --data DIR --out RUN_DIR [options]\n"
    "  --data DIR                demonstrations in behact-demos/1 format (repeatable)\n"
    "  --preset FILE             actor preset (default configs/actor_cpu.json;\n"
    "                            configs/actor_c2farm.json: the C2FARM-BC-style baseline)\n"
    "  --out RUN_DIR             model.pt, curve.csv, curve.png, report.json go here\n"
    "  --steps N                 total training steps (default: the preset's)\n"
    "  --seed S                  seed (default 1); a fixed seed makes runs repeatable\n"
    "  --resume                  continue from RUN_DIR/model.pt\n"
    "  --condition behavior|command  instruction = keyframe behavior (default) or episode command\n"
    "  --no-augment              no SE(3) augmentation\n"
    "  --augment-no-yaw LIST     comma-separated behaviors augmented without yaw (targets that are a\n"
    "                            direction in the base frame, e.g. \"move left,move right\"); replaces the\n"
    "                            preset's training.augment_no_yaw\n"
    "  --no-language             zero the language tokens (ablation)\n"
    "  --tool-state on|off       the tool pose (from the joint positions) as input (default: the preset's)\n"
    "  --append-corrections P    HG-DAgger: add corrected keyframes (dataset or episode dir), continue\n"
    "  --extra-steps N           steps to add with --append-corrections (default preset steps / 4)\n"
    "  --batch N                 batch size (default: the preset's)\n"
    "  --snapshot-every N        keep RUN_DIR/snapshots/model_<step>.pt every N steps (default: the preset's)\n"
    "  --threads N               LibTorch intra-op threads (default 2)\n"
    "  --validate-on-train       report accuracy on the training keyframes instead of held-out episodes\n"
    "  --stop-at-accuracy X      stop once validation translation accuracy >= X (checked every <= 25 steps)\n"
    "  --progress bar|plain      progress display (default: bar on a terminal)\n"
    "  --cell FILE               cell config (default configs/cell.json)\n"
    "  --log-level LEVEL         debug|info|warn|error\n";

bool ParseInt(const char* s, long long* out) {
  char* end = nullptr;
  *out = std::strtoll(s, &end, 10);
  return end && *end == '\0' && end != s;
}

}  // namespace

int TrainMain(int argc, char** argv) {
  TrainOptions o;
  std::string log_level = "info";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* flag) -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "behact train: %s needs a value\n", flag);
        return nullptr;
      }
      return argv[++i];
    };
    auto int_value = [&](const char* flag, long long lo, long long* out) {
      const char* v = value(flag);
      if (!v) return false;
      if (!ParseInt(v, out) || *out < lo) {
        std::fprintf(stderr, "behact train: %s expects an integer >= %lld, got '%s'\n", flag, lo, v);
        return false;
      }
      return true;
    };
    long long n = 0;
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--data") {
      const char* v = value("--data");
      if (!v) return 2;
      o.data_dirs.push_back(v);
    } else if (a == "--preset") {
      const char* v = value("--preset");
      if (!v) return 2;
      o.preset = v;
    } else if (a == "--out") {
      const char* v = value("--out");
      if (!v) return 2;
      o.out_dir = v;
    } else if (a == "--cell") {
      const char* v = value("--cell");
      if (!v) return 2;
      o.cell = v;
    } else if (a == "--steps") {
      if (!int_value("--steps", 0, &n)) return 2;
      o.steps = int(n);
    } else if (a == "--extra-steps") {
      if (!int_value("--extra-steps", 1, &n)) return 2;
      o.extra_steps = int(n);
    } else if (a == "--batch") {
      if (!int_value("--batch", 1, &n)) return 2;
      o.batch_size = int(n);
    } else if (a == "--snapshot-every") {
      if (!int_value("--snapshot-every", 0, &n)) return 2;
      o.snapshot_every = int(n);
    } else if (a == "--threads") {
      if (!int_value("--threads", 1, &n)) return 2;
      o.threads = int(n);
    } else if (a == "--seed") {
      if (!int_value("--seed", 0, &n)) return 2;
      o.seed = uint64_t(n);
    } else if (a == "--stop-at-accuracy") {
      const char* v = value("--stop-at-accuracy");
      if (!v) return 2;
      o.stop_at_accuracy = std::atof(v);
    } else if (a == "--resume") {
      o.resume = true;
    } else if (a == "--condition") {
      const char* v = value("--condition");
      if (!v) return 2;
      o.condition = v;
      if (o.condition != "behavior" && o.condition != "command") {
        std::fprintf(stderr, "behact train: --condition must be behavior or command, got '%s'\n", v);
        return 2;
      }
    } else if (a == "--no-augment") {
      o.augment = false;
    } else if (a == "--augment-no-yaw") {
      const char* v = value("--augment-no-yaw");
      if (!v) return 2;
      std::stringstream ss(v);
      for (std::string b; std::getline(ss, b, ',');) {
        if (!b.empty()) o.augment_no_yaw.push_back(b);
      }
    } else if (a == "--no-language") {
      o.language = false;
    } else if (a == "--tool-state") {
      const char* v = value("--tool-state");
      if (!v) return 2;
      o.tool_state = v;
      if (o.tool_state != "on" && o.tool_state != "off") {
        std::fprintf(stderr, "behact train: --tool-state must be on or off, got '%s'\n", v);
        return 2;
      }
    } else if (a == "--validate-on-train") {
      o.validate_on_train = true;
    } else if (a == "--append-corrections") {
      const char* v = value("--append-corrections");
      if (!v) return 2;
      o.append_corrections = v;
    } else if (a == "--progress") {
      const char* v = value("--progress");
      if (!v) return 2;
      const std::string p = v;
      if (p != "bar" && p != "plain") {
        std::fprintf(stderr, "behact train: --progress must be bar or plain\n");
        return 2;
      }
      o.progress = p == "bar" ? 1 : 0;
    } else if (a == "--log-level") {
      const char* v = value("--log-level");
      if (!v) return 2;
      log_level = v;
    } else {
      std::fprintf(stderr, "behact train: unknown flag '%s' (see --help)\n", a.c_str());
      return 2;
    }
  }
  if (o.out_dir.empty()) {
    std::fprintf(stderr, "behact train: --out RUN_DIR is required (see --help)\n");
    return 2;
  }
  if (o.data_dirs.empty() && !o.resume && o.append_corrections.empty()) {
    std::fprintf(stderr, "behact train: --data DIR is required (see --help)\n");
    return 2;
  }
  Status ls = log::Init("behact-train", log_level);
  if (!ls.ok()) {
    std::fprintf(stderr, "behact train: %s\n", ls.message().c_str());
    return 2;
  }
  auto r = Train(o, std::cerr);
  if (!r.ok()) {
    std::fprintf(stderr, "behact train: %s\n", r.status().ToString().c_str());
    return 1;
  }
  std::printf("trained steps=%lld val_translation_acc=%.4f val_rotation_acc=%.4f val_suction_acc=%.4f "
              "train_samples=%d val_samples=%d ms_per_step=%.1f out=%s\n",
              static_cast<long long>(r->steps), r->val_translation_acc, r->val_rotation_acc, r->val_suction_acc,
              r->train_samples, r->val_samples, r->ms_per_step, o.out_dir.c_str());
  return 0;
}

}  // namespace behact::tools
