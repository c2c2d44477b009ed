// bench_voxelizer: the same point cloud (every valid-depth pixel of a 128x128 and of a 640x480
// frame of a synthetic scene, as pcl::PointXYZRGB, base frame) through our single-pass voxelizer
// and through PCL, onto the 100^3 cell grid. Ours crops to the bounds, bins and averages xyz and
// rgb in one pass; PCL's equivalent is CropBox(bounds) then VoxelGrid(leaf = one voxel,
// downsample all data). Also printed: VoxelGrid alone on the pre-cropped cloud, and VoxelGrid
// alone on the uncropped cloud.
// Ours and CropBox+VoxelGrid are timed in alternating blocks (the same load for both).
// Last line: voxelizer_speedup_vs_pcl=<the smaller of the two frame sizes' ratios vs CropBox+VoxelGrid>.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include <pcl/filters/crop_box.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "services/actor/synthetic_scene.h"
#include "services/actor/voxelizer.h"
#include "services/common/cli.h"
#include "services/common/config.h"

using namespace behact;
using namespace behact::actor;
using Clock = std::chrono::steady_clock;

template <typename F>
double MedianMs(F&& f, int reps) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = Clock::now();
    f();
    t.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

// Medians of a and b timed in alternating blocks of kBlock consecutive runs (a x10, b x10, a x10,
// ...): each is measured in its steady state, as in a benchmark loop of its own, while load
// changes on this shared machine fall on both alike.
template <typename A, typename B>
std::pair<double, double> InterleavedMedianMs(A&& a, B&& b, int reps) {
  constexpr int kBlock = 10;
  std::vector<double> ta, tb;
  auto time_block = [](auto& f, int n, std::vector<double>* t) {
    for (int i = 0; i < n; ++i) {
      const auto t0 = Clock::now();
      f();
      t->push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    }
  };
  for (int done = 0; done < reps; done += kBlock) {
    const int n = std::min(kBlock, reps - done);
    time_block(a, n, &ta);
    time_block(b, n, &tb);
  }
  std::sort(ta.begin(), ta.end());
  std::sort(tb.begin(), tb.end());
  return {ta[ta.size() / 2], tb[tb.size() / 2]};
}

int main(int argc, char** argv) {
  long loop_ours = 0;
  CLI::App app(
      "The same point clouds through our single-pass voxelizer and through PCL (CropBox + VoxelGrid) onto "
      "the 100^3 cell grid; the last line is voxelizer_speedup_vs_pcl=<x>.",
      "bench_voxelizer");
  app.add_option("--loop-ours", loop_ours,
                 "only our voxelizer on the 128x128 cloud, N times, for a profiler or a `time` comparison of two "
                 "builds")
      ->type_name("N")
      ->check(cli::Positive());
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  auto cell = LoadCellConfig(ResolveProjectPath("configs/cell.json"));
  if (!cell.ok()) {
    std::fprintf(stderr, "%s\n", cell.status().ToString().c_str());
    return 1;
  }
  const VoxelGrid grid(cell->bounds, 100);
  Voxelizer vox(grid);
  double worst = 1e9;
  const int sizes[2][2] = {{128, 128}, {640, 480}};
  for (const auto& wh : sizes) {
    SyntheticOptions so;
    so.width = wh[0];
    so.height = wh[1];
    so.floor_height_m = 0.02;  // inside the bounds (z from 0.005), like a tabletop in PerAct's bounds
    std::vector<Eigen::Vector3d> tops;
    const Observation obs = RenderSyntheticScene(*cell, so, 42, &tops);
    const RgbdFrame& f = obs.frames[0];
    PointCloud all;
    if (!BackProject(f, nullptr, &all).ok()) return 1;
    pcl::PointCloud<pcl::PointXYZRGB>::Ptr raw(new pcl::PointCloud<pcl::PointXYZRGB>);
    raw->resize(all.size());
    for (size_t i = 0; i < all.size(); ++i) {
      auto& p = (*raw)[i];
      p.x = all.xyz[3 * i], p.y = all.xyz[3 * i + 1], p.z = all.xyz[3 * i + 2];
      p.r = all.rgb[3 * i], p.g = all.rgb[3 * i + 1], p.b = all.rgb[3 * i + 2];
    }
    pcl::PointCloud<pcl::PointXYZRGB>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZRGB>);
    pcl::CropBox<pcl::PointXYZRGB> crop;
    crop.setMin(Eigen::Vector4f(float(grid.bounds().min_m.x()), float(grid.bounds().min_m.y()),
                                float(grid.bounds().min_m.z()), 1.f));
    crop.setMax(Eigen::Vector4f(float(grid.bounds().max_m.x()), float(grid.bounds().max_m.y()),
                                float(grid.bounds().max_m.z()), 1.f));
    crop.setInputCloud(raw);
    crop.filter(*cloud);

    auto view_of = [](const pcl::PointCloud<pcl::PointXYZRGB>& c) {
      PointView v;
      v.x = &c[0].x, v.y = &c[0].y, v.z = &c[0].z;
      v.r = &c[0].r, v.g = &c[0].g, v.b = &c[0].b;
      v.stride_bytes = sizeof(pcl::PointXYZRGB);
      v.count = c.size();
      return v;
    };
    const PointView raw_view = view_of(*raw);
    SparseVoxels sparse;
    if (loop_ours > 0) {
      for (long k = 0; k < loop_ours; ++k) vox.Voxelize(raw_view, &sparse);
      std::printf("%zu voxels\n", sparse.size());
      return 0;
    }
    size_t ours_voxels = 0;
    const int reps = wh[0] > 200 ? 31 : 201;
    const PointView cropped_view = view_of(*cloud);
    const double ours_cropped = MedianMs([&] { vox.Voxelize(cropped_view, &sparse); }, reps);

    const Eigen::Vector3d leaf = grid.voxel_size_m();
    pcl::PointCloud<pcl::PointXYZRGB>::Ptr cropped(new pcl::PointCloud<pcl::PointXYZRGB>);
    pcl::PointCloud<pcl::PointXYZRGB> out;
    pcl::VoxelGrid<pcl::PointXYZRGB> vg;
    vg.setLeafSize(float(leaf.x()), float(leaf.y()), float(leaf.z()));
    vg.setDownsampleAllData(true);
    const auto [ours, pcl_ms] = InterleavedMedianMs(
        [&] {
          vox.Voxelize(raw_view, &sparse);
          ours_voxels = sparse.size();
        },
        [&] {
          crop.setInputCloud(raw);
          crop.filter(*cropped);
          vg.setInputCloud(cropped);
          vg.filter(out);
        },
        reps);
    const size_t pcl_voxels = out.size();
    vg.setInputCloud(cloud);
    const double vg_cropped_ms = MedianMs([&] { vg.filter(out); }, reps);
    vg.setInputCloud(raw);
    const double vg_raw_ms = MedianMs([&] { vg.filter(out); }, reps);

    // For reference: the full path from the RGB-D frame (back-projection + crop in the same pass)
    // to the dense 100^3 x 10 feature grid the network takes.
    std::vector<float> dense(size_t(grid.num_voxels()) * kVoxelFeatures);
    const double frame_ms =
        MedianMs([&] { (void)vox.VoxelizeFrames(obs.frames, dense.data()); }, std::max(5, reps / 5));

    const double speedup = pcl_ms / ours;
    worst = std::min(worst, speedup);
    std::printf(
        "frame %dx%d: %zu valid points, %zu in bounds -> ours %zu voxels %.4f ms | pcl CropBox+VoxelGrid "
        "%zu voxels %.4f ms | speedup %.2fx | (VoxelGrid alone: pre-cropped %.4f ms = %.2fx, uncropped %.4f ms "
        "= %.2fx) | ours on the pre-cropped cloud %.4f ms | ours frame->dense 100^3x10 features %.2f ms\n",
        wh[0], wh[1], raw->size(), cloud->size(), ours_voxels, ours, pcl_voxels, pcl_ms, speedup, vg_cropped_ms,
        vg_cropped_ms / ours, vg_raw_ms, vg_raw_ms / ours, ours_cropped, frame_ms);
  }
  std::printf("voxelizer_speedup_vs_pcl=%.2f\n", worst);
  return 0;
}
