#pragma once
/// Demonstrations on disk in the simulator's "behact-demos/1" format:
///
///   DIR/index.json            {"format": "behact-demos/1", "episodes": ["<episode dir>", ...]}
///   DIR/<episode>/episode.json  variation, task_family, command, seed, seen, success, keyframes[]
///   DIR/<episode>/kfNN_<camera>_color.png (8-bit RGB), kfNN_<camera>_depth.png (16-bit, depth_scale_m)
///
/// Each keyframe is one training sample: the observation before it, its behavior text and the
/// target action (a metric tool pose plus the suction state; the recorded cell-grid voxel and
/// rotation bins are kept for reference).

#include <string>
#include <vector>

#include "services/common/status.h"
#include "services/common/types.h"

namespace behact::actor {

struct Keyframe {
  int index = 0;
  std::string behavior;
  Observation observation;
  Action action;          ///< as recorded, on the cell grid
  ToolTarget target;      ///< metric tool pose in the base frame + suction state
};

struct Episode {
  std::string name;       ///< directory name
  std::string variation;
  std::string task_family;
  std::string command;
  int64_t seed = 0;
  bool seen = true;
  bool success = true;
  std::vector<Keyframe> keyframes;
};

/// Loads every episode listed in DIR/index.json. NOT_FOUND / INVALID_ARGUMENT name the file.
StatusOr<std::vector<Episode>> LoadDataset(const std::string& dir);
/// Loads one episode directory (DIR/<episode>/episode.json and its images).
StatusOr<Episode> LoadEpisode(const std::string& episode_dir);

/// Writes one episode under DIR/<episode.name>/ (images as PNG, depth in mm).
Status WriteEpisode(const std::string& dir, const Episode& episode);
/// Writes DIR/index.json listing `episode_names`.
Status WriteIndex(const std::string& dir, const std::vector<std::string>& episode_names);

}  // namespace behact::actor
