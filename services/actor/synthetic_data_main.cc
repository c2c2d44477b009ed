// `actor_synthetic_data --out DIR [--episodes N] [--seed S] [--cell FILE]`: writes a small
// synthetic behact-demos/1 dataset (coloured boxes, "get <colour> box") for trying the actor
// without the simulator.
#include <cstdio>
#include <string>

#include "services/actor/synthetic_scene.h"
#include "services/common/cli.h"
#include "services/common/config.h"

int main(int argc, char** argv) {
  namespace cli = behact::cli;
  std::string out, cell_path = "configs/cell.json";
  behact::actor::SyntheticOptions opt;
  CLI::App app(
      "Writes a small synthetic behact-demos/1 dataset (coloured boxes, \"get <colour> box\") for trying "
      "the actor without the simulator.",
      "actor_synthetic_data");
  app.add_option("--out", out, "output folder")->type_name("DIR")->required();
  cli::AddPositive(app, "--episodes", &opt.episodes, "episodes to write");
  app.add_option("--seed", opt.seed, "scene seed")->check(cli::NonNegative())->capture_default_str();
  cli::AddCell(app, &cell_path);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto cell = behact::LoadCellConfig(behact::ResolveProjectPath(cell_path));
  if (!cell.ok()) {
    std::fprintf(stderr, "actor_synthetic_data: %s\n", cell.status().ToString().c_str());
    return 1;
  }
  behact::Status s = behact::actor::WriteSyntheticDataset(out, *cell, opt);
  if (!s.ok()) {
    std::fprintf(stderr, "actor_synthetic_data: %s\n", s.ToString().c_str());
    return 1;
  }
  std::printf("wrote %d episodes to %s\n", opt.episodes, out.c_str());
  return 0;
}
