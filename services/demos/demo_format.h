#pragma once
/// Demonstrations on disk, format "behact-demos/1": the one reader and writer, used by the
/// recorder (`behact record-demos`), the gateway's HG-DAgger corrections and the trainer.
///
///   DIR/index.json               {"format": "behact-demos/1", "episodes": ["<episode dir>", ...]}
///   DIR/<episode>/episode.json   variation, task_family, command, seed, seen, success, source,
///                                keyframes[]
///   DIR/<episode>/kfNN_<camera>_color.png  8-bit RGB
///   DIR/<episode>/kfNN_<camera>_depth.png  16-bit, depth_scale_m metres per unit (0.001)
///
/// Each keyframe is one training sample: the observation before it, its behavior text and the
/// target: the tool's pose in the robot base frame (`tool_pose`) and the suction state; the
/// cell-grid voxel and rotation bins it maps to are kept beside it for reference.
/// Writes are atomic: an episode is written into a temporary folder and renamed into place, and
/// index.json is replaced by rename, so a crash never leaves half an episode or a torn index.
/// Thread-compatible: callers serialise writes to one DIR.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "services/common/status.h"
#include "services/common/types.h"

namespace behact::demos {

inline constexpr char kFormat[] = "behact-demos/1";

struct Keyframe {
  int index = 0;
  std::string behavior;
  Observation observation;  ///< what the cameras and joints read before the keyframe
  Action action;            ///< on the cell grid, for reference
  ToolTarget target;        ///< T_base_tool (robot base frame) + suction state: what is learned
  /// An operator's correction (HG-DAgger): `action` replaced the policy's `proposed` action.
  /// Written as "correction": true and "proposed" {voxel, rotation_bins, suction_on}; files
  /// without them read as false and none.
  bool correction = false;
  std::optional<Action> proposed;
};

struct Episode {
  std::string name;  ///< folder name under DIR
  std::string variation;
  std::string task_family;
  std::string command;
  int64_t seed = 0;
  std::optional<bool> seen;  ///< the variation's split; unknown (null) for corrections
  bool success = true;
  std::string source;  ///< who wrote it: "recorder", "gateway-corrections", "synthetic"
  std::vector<Keyframe> keyframes;
};

/// Loads every episode listed in DIR/index.json. NOT_FOUND / INVALID_ARGUMENT name the file.
StatusOr<std::vector<Episode>> LoadDataset(const std::string& dir);

/// Loads one episode folder (its episode.json and images).
StatusOr<Episode> LoadEpisode(const std::string& episode_dir);

/// Writes DIR/<episode.name>/ (created or replaced whole). INVALID_ARGUMENT for a frame whose
/// buffers do not match its intrinsics, INTERNAL naming the path when a write fails.
Status WriteEpisode(const std::string& dir, const Episode& episode);

/// Writes DIR/index.json listing `episode_names`.
Status WriteIndex(const std::string& dir, const std::vector<std::string>& episode_names);

/// Adds `episode_name` to DIR/index.json (created when missing; kept once).
Status AddToIndex(const std::string& dir, const std::string& episode_name);

/// A folder name for variation `id` ("put_in/poker_box") and `seed`: "put_in-poker_box_s0042".
std::string EpisodeName(const std::string& id, uint64_t seed);

}  // namespace behact::demos
