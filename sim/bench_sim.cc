// bench_sim: the simulator's real-time factor (sim seconds per wall second while the arm
// tracks trajectories, objects and contact rules included) and the render time of one
// camera frame, against a baseline measured in the same run (the ray caster with the table
// only, and one Simbody step with the arm holding still).
#include <chrono>
#include <cstdio>

#include "services/common/cell_config.h"
#include "services/common/cli.h"
#include "sim/sim_core.h"

int main(int argc, char** argv) {
  using namespace behact;
  using Clock = std::chrono::steady_clock;
  CLI::App app(
      "The simulator's real-time factor and the render time of one camera frame, each against a baseline "
      "measured in the same run; the last lines are the figures.",
      "bench_sim");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto cell = LoadCellConfig(DefaultCellConfigPath());
  auto vars = sim::LoadTaskVariations(sim::DefaultTasksPath());
  if (!cell.ok() || !vars.ok()) {
    std::fprintf(stderr, "bench_sim: cannot load configs\n");
    return 1;
  }
  auto core = sim::SimCore::Create(*cell, *vars);
  if (!core.ok()) {
    std::fprintf(stderr, "bench_sim: %s\n", core.status().ToString().c_str());
    return 1;
  }
  sim::SimCore& c = **core;
  if (!c.ResetScene("stack/green_on_pink", 3, 4).ok()) return 1;

  // Holding still.
  auto t0 = Clock::now();
  for (int i = 0; i < 2000; ++i) (void)c.Step();
  const double hold_wall = std::chrono::duration<double>(Clock::now() - t0).count();

  // Tracking back-and-forth trajectories across the workspace.
  const JointVector home = c.home_q();
  double sim_s = 0;
  t0 = Clock::now();
  for (int rep = 0; rep < 4; ++rep) {
    JointVector target = home;
    target[0] += rep % 2 ? -0.6 : 0.6;
    target[1] += 0.25;
    target[5] += 1.0;
    sim::JointTrajectory tr;
    tr.positions = {target};
    tr.time_from_start_s = {1.0};
    const double before = c.Snapshot().sim_time_s;
    (void)c.SetTrajectory(tr);
    (void)c.RunUntilSettled(3.0);
    sim_s += c.Snapshot().sim_time_s - before;
  }
  const double move_wall = std::chrono::duration<double>(Clock::now() - t0).count();

  // Rendering.
  const int frames = 50;
  t0 = Clock::now();
  for (int i = 0; i < frames; ++i) (void)c.Render(0, 0, i);
  const double render_ms = 1e3 * std::chrono::duration<double>(Clock::now() - t0).count() / frames;

  // Baseline: the same camera with the table alone (no objects, no arm).
  const sim::Renderer bare(cell->cameras[0]);
  const auto table_only = sim::ScenePrimitives(sim::World(), nullptr, {});
  RgbdFrame frame;
  t0 = Clock::now();
  for (int i = 0; i < frames; ++i) bare.Render(table_only, i, &frame);
  const double base_ms = 1e3 * std::chrono::duration<double>(Clock::now() - t0).count() / frames;

  std::printf("sim_hold_real_time_factor=%.2f (2.0 sim s in %.3f wall s)\n", 2.0 / hold_wall, hold_wall);
  std::printf("sim_real_time_factor=%.2f (%.2f sim s of tracking in %.3f wall s)\n", sim_s / move_wall, sim_s,
              move_wall);
  std::printf("render_ms_per_frame=%.2f (%dx%d, camera %s)\n", render_ms, cell->cameras[0].intrinsics.width,
              cell->cameras[0].intrinsics.height, cell->cameras[0].name.c_str());
  std::printf("render_baseline_table_only_ms=%.2f (scene/baseline = %.2fx)\n", base_ms, render_ms / base_ms);
  return 0;
}
