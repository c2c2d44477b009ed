#pragma once
/// `behact train`: trains the actor on recorded demonstrations (see trainer.h).

namespace behact::tools {

/// `behact train --data DIR [--data DIR2] --preset configs/actor_cpu.json --out RUN_DIR [--steps N]
/// [--seed S] [--resume] [--condition behavior|command] [--no-augment] [--no-language]
/// [--append-corrections FILE_OR_DIR] [--extra-steps N] [--batch N] [--threads N]
/// [--validate-on-train] [--progress bar|plain] [--cell configs/cell.json]`.
/// Exit 0 on success, 1 on a training error, 2 on bad flags.
int TrainMain(int argc, char** argv);

}  // namespace behact::tools
