#include "gateway/corrections.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "services/common/config.h"

namespace behact::gateway {
namespace {

namespace fs = std::filesystem;

nlohmann::json PoseJson(const Eigen::Isometry3d& T) {
  Eigen::Quaterniond q(T.rotation());
  return {{"position_m", {T.translation().x(), T.translation().y(), T.translation().z()}},
          {"orientation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

Status WriteText(const fs::path& path, const std::string& text) {
  fs::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    if (!out.good()) return InternalError("corrections: cannot write " + tmp.string());
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return InternalError("corrections: cannot rename " + tmp.string() + ": " + ec.message());
  return Status::Ok();
}

Status WriteFrame(const fs::path& dir, const std::string& stem, const RgbdFrame& f, nlohmann::json* out) {
  const int w = f.intrinsics.width, h = f.intrinsics.height;
  if (w <= 0 || h <= 0 || f.rgb.size() != static_cast<size_t>(w) * h * 3 || f.depth_m.size() != static_cast<size_t>(w) * h) {
    return InvalidArgumentError("corrections: frame '" + f.camera_name + "' has inconsistent sizes");
  }
  try {
    cv::Mat rgb(h, w, CV_8UC3, const_cast<uint8_t*>(f.rgb.data()));
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    cv::Mat depth(h, w, CV_16UC1);
    for (int i = 0; i < w * h; ++i) {
      float d = f.depth_m[i];
      depth.at<uint16_t>(i / w, i % w) =
          std::isfinite(d) && d > 0 ? static_cast<uint16_t>(std::min(65535.0f, std::round(d * 1000.0f))) : 0;
    }
    const std::string color = stem + "_" + f.camera_name + "_color.png";
    const std::string depth_name = stem + "_" + f.camera_name + "_depth.png";
    if (!cv::imwrite((dir / color).string(), bgr) || !cv::imwrite((dir / depth_name).string(), depth)) {
      return InternalError("corrections: cannot write images in " + dir.string());
    }
    *out = {{"camera", f.camera_name},
            {"color", color},
            {"depth", depth_name},
            {"depth_scale_m", 0.001},
            {"intrinsics",
             {{"width", w}, {"height", h}, {"fx", f.intrinsics.fx}, {"fy", f.intrinsics.fy},
              {"cx", f.intrinsics.cx}, {"cy", f.intrinsics.cy}}},
            {"base_from_camera", PoseJson(f.T_base_camera)}};
  } catch (const cv::Exception& e) {
    return InternalError(std::string("corrections: ") + e.what());
  }
  return Status::Ok();
}

}  // namespace

Status WriteCorrectionEpisode(const std::string& dir, const CorrectionEpisode& episode) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return InternalError("corrections: cannot create " + dir + ": " + ec.message());
  const fs::path final_dir = fs::path(dir) / episode.name;
  const fs::path tmp_dir = fs::path(dir) / (".tmp-" + episode.name);
  fs::remove_all(tmp_dir, ec);
  fs::create_directories(tmp_dir, ec);
  if (ec) return InternalError("corrections: cannot create " + tmp_dir.string() + ": " + ec.message());

  nlohmann::json keyframes = nlohmann::json::array();
  for (size_t k = 0; k < episode.steps.size(); ++k) {
    const CorrectionStep& s = episode.steps[k];
    char stem[16];
    std::snprintf(stem, sizeof(stem), "kf%02zu", k);
    nlohmann::json frames = nlohmann::json::array();
    for (const RgbdFrame& f : s.observation.frames) {
      nlohmann::json fj;
      BEHACT_RETURN_IF_ERROR(WriteFrame(tmp_dir, stem, f, &fj));
      frames.push_back(std::move(fj));
    }
    keyframes.push_back(
        {{"index", k},
         {"behavior", s.behavior},
         {"observation",
          {{"suction_on", s.observation.suction_on},
           {"joint_positions_rad", s.observation.joint_positions_rad},
           {"frames", frames}}},
         {"action",
          {{"voxel", {s.action.voxel.x(), s.action.voxel.y(), s.action.voxel.z()}},
           {"rotation_bins", {s.action.rotation_bins.x(), s.action.rotation_bins.y(), s.action.rotation_bins.z()}},
           {"suction_on", s.action.suction_on},
           {"tool_pose", PoseJson(s.T_base_tool)}}}});
  }
  nlohmann::json ep = {{"variation", episode.variation},
                       {"task_family", ""},
                       {"command", episode.command},
                       {"seed", episode.seed},
                       {"seen", nullptr},
                       {"success", episode.success},
                       {"source", "gateway-corrections"},
                       {"keyframes", keyframes}};
  BEHACT_RETURN_IF_ERROR(WriteText(tmp_dir / "episode.json", ep.dump(1)));
  fs::remove_all(final_dir, ec);
  fs::rename(tmp_dir, final_dir, ec);
  if (ec) return InternalError("corrections: cannot rename " + tmp_dir.string() + ": " + ec.message());

  const fs::path index = fs::path(dir) / "index.json";
  nlohmann::json idx = {{"format", "behact-demos/1"}, {"episodes", nlohmann::json::array()}};
  if (fs::exists(index)) {
    auto loaded = LoadJsonFile(index.string());
    if (loaded.ok() && loaded->is_object() && (*loaded)["episodes"].is_array()) idx = *loaded;
  }
  auto& list = idx["episodes"];
  if (std::find(list.begin(), list.end(), episode.name) == list.end()) list.push_back(episode.name);
  return WriteText(index, idx.dump(1));
}

}  // namespace behact::gateway
