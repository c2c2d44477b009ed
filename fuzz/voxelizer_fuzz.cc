// Fuzzes the voxelizer's inputs (services/actor/voxelizer.h): RGB-D frames with any image
// size, intrinsics, camera pose and depth values (NaN, inf, negative, huge), through
// VoxelizeFrames, the call the actor makes per observation. The grid is the shipped cell's
// bounds at 16^3 (the voxel count does not change the code paths, only the time per run).
//
// Input: byte 0 = flags (bit 0: a second frame; bit 1: depth as uint16 millimetres, else
// float32 metres; bit 2: keep the buffer sizes the data gives, else fit them to the
// intrinsics), uint8 width, uint8 height, float32 fx, fy, cx, cy, 12 float32 of the 3x4 pose
// (row-major), then depth values, then the colour bytes.

#include <cstdint>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "services/actor/voxelizer.h"
#include "services/common/cell_config.h"

namespace {

behact::RgbdFrame ReadFrame(behact::fuzz::ByteReader* in, uint8_t flags) {
  behact::RgbdFrame f;
  f.camera_name = "front";
  f.intrinsics.width = in->Take<uint8_t>();
  f.intrinsics.height = in->Take<uint8_t>();
  f.intrinsics.fx = in->Take<float>();
  f.intrinsics.fy = in->Take<float>();
  f.intrinsics.cx = in->Take<float>();
  f.intrinsics.cy = in->Take<float>();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) f.T_base_camera.matrix()(r, c) = in->Take<float>();
  const size_t n = size_t(f.intrinsics.width) * f.intrinsics.height;
  const bool keep = flags & 4;
  const size_t values = keep ? in->Take<uint16_t>() % (2 * n + 2) : n;
  f.depth_m.resize(values);
  for (float& z : f.depth_m) z = (flags & 2) ? in->Take<uint16_t>() * 0.001f : in->Take<float>();
  f.rgb.resize(keep ? 3 * values : 3 * n);
  for (uint8_t& c : f.rgb) c = in->Take<uint8_t>();
  return f;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const behact::VoxelGrid grid = [] {
    auto cell = behact::LoadCellConfig(behact::DefaultCellConfigPath());
    if (!cell.ok()) __builtin_trap();
    return behact::VoxelGrid(cell->bounds, 16);
  }();
  static behact::actor::Voxelizer voxelizer(grid);
  static std::vector<float> dense(grid.num_voxels() * behact::actor::kVoxelFeatures);
  behact::fuzz::ByteReader in(data, size);
  const uint8_t flags = in.Take<uint8_t>();
  std::vector<behact::RgbdFrame> frames;
  frames.push_back(ReadFrame(&in, flags));
  if (flags & 1) frames.push_back(ReadFrame(&in, flags));
  (void)voxelizer.VoxelizeFrames(frames, dense.data());
  return 0;
}
