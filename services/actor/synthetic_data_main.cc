// `actor_synthetic_data --out DIR [--episodes N] [--seed S] [--cell FILE]`: writes a small
// synthetic behact-demos/1 dataset (coloured boxes, "get <colour> box") for trying the actor
// without the simulator.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "services/actor/synthetic_scene.h"
#include "services/common/config.h"

int main(int argc, char** argv) {
  std::string out, cell_path = "configs/cell.json";
  behact::actor::SyntheticOptions opt;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help") {
      std::puts("usage: actor_synthetic_data --out DIR [--episodes N] [--seed S] [--cell FILE]");
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "actor_synthetic_data: %s needs a value\n", a.c_str());
      return 2;
    }
    const char* v = argv[++i];
    if (a == "--out") out = v;
    else if (a == "--episodes") opt.episodes = std::atoi(v);
    else if (a == "--seed") opt.seed = std::strtoull(v, nullptr, 10);
    else if (a == "--cell") cell_path = v;
    else {
      std::fprintf(stderr, "actor_synthetic_data: unknown flag '%s'\n", a.c_str());
      return 2;
    }
  }
  if (out.empty() || opt.episodes < 1) {
    std::fprintf(stderr, "actor_synthetic_data: --out DIR and --episodes >= 1 are required\n");
    return 2;
  }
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
