// Fuzzes the demonstration reader, LoadEpisode (services/demos/demo_format.h), on the bytes of
// an episode.json. The episode folder is written once by the real writer (WriteEpisode: two
// keyframes of one 4x4 camera), so that inputs naming its PNG frames reach the image checks.

#include <cstdint>
#include <string>

#include "fuzz/fuzz_util.h"
#include "services/demos/demo_format.h"

namespace {

behact::demos::Episode TinyEpisode() {
  behact::demos::Episode e;
  e.name = "put_in-poker_box_s0001";
  e.variation = "put_in/poker_box";
  e.task_family = "put_in";
  e.command = "put the poker in the box";
  e.seed = 1;
  e.seen = true;
  e.source = "synthetic";
  for (int k = 0; k < 2; ++k) {
    behact::demos::Keyframe kf;
    kf.index = k;
    kf.behavior = k == 0 ? "get poker" : "drop poker in box";
    behact::RgbdFrame f;
    f.camera_name = "front";
    f.intrinsics = {4, 4, 4.0, 4.0, 1.5, 1.5};
    f.rgb.assign(4 * 4 * 3, static_cast<uint8_t>(40 * k + 20));
    f.depth_m.assign(4 * 4, 0.8f);
    kf.observation.frames.push_back(f);
    kf.observation.joint_positions_rad = {0, -1.57, 1.57, -1.57, -1.57, 0};
    kf.action.voxel = {50, 40, 10};
    kf.action.rotation_bins = {0, 0, 36};
    kf.action.suction_on = kf.target.suction_on = k == 0;
    e.keyframes.push_back(kf);
  }
  return e;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string dir = [] {
    const std::string demos = (behact::fuzz::ScratchDir() / "demos").string();
    const behact::demos::Episode e = TinyEpisode();
    if (!behact::demos::WriteEpisode(demos, e).ok()) __builtin_trap();
    return demos + "/" + e.name;
  }();
  behact::fuzz::WriteScratchFile("demos/put_in-poker_box_s0001/episode.json", data, size);
  auto episode = behact::demos::LoadEpisode(dir);
  if (episode.ok()) {
    for (const auto& k : episode->keyframes) {
      for (const auto& f : k.observation.frames) {
        const size_t n = size_t(f.intrinsics.width) * f.intrinsics.height;
        if (f.depth_m.size() != n || f.rgb.size() != 3 * n) __builtin_trap();  // buffers match the intrinsics
      }
    }
  }
  return 0;
}
