#include "services/demos/demo_format.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "services/common/config.h"

namespace behact::demos {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// An int field inside the readers' try blocks: throws (caught there) with the field's name.
int IntField(const json& j, const char* name) {
  int v = 0;
  if (!JsonToInt(j, &v)) throw std::out_of_range(std::string(name) + ": expected an integer in int's range");
  return v;
}

std::vector<int> IntArray(const json& j, const char* name) {
  if (!j.is_array()) throw std::invalid_argument(std::string(name) + ": expected an array of integers");
  std::vector<int> out;
  for (const json& v : j) out.push_back(IntField(v, name));
  return out;
}

StatusOr<Eigen::Isometry3d> PoseFromJson(const json& j, const std::string& where) {
  try {
    const auto& p = j.at("position_m");
    const auto& q = j.at("orientation_xyzw");
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(p.at(0).get<double>(), p.at(1).get<double>(), p.at(2).get<double>());
    Eigen::Quaterniond quat(q.at(3).get<double>(), q.at(0).get<double>(), q.at(1).get<double>(), q.at(2).get<double>());
    if (!(quat.norm() > 1e-6) || !T.translation().allFinite()) return InvalidArgumentError(where + ": invalid pose");
    T.linear() = quat.normalized().toRotationMatrix();
    return T;
  } catch (const std::exception& e) {
    return InvalidArgumentError(where + ": invalid pose: " + e.what());
  }
}

json PoseToJson(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  const Eigen::Vector3d t = T.translation();
  return {{"position_m", {t.x(), t.y(), t.z()}}, {"orientation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

StatusOr<RgbdFrame> LoadFrame(const fs::path& ep, const json& f, const std::string& where) {
  RgbdFrame frame;
  try {
    frame.camera_name = f.value("camera", "");
    const auto& in = f.at("intrinsics");
    frame.intrinsics.width = IntField(in.at("width"), "width");
    frame.intrinsics.height = IntField(in.at("height"), "height");
    frame.intrinsics.fx = in.at("fx").get<double>();
    frame.intrinsics.fy = in.at("fy").get<double>();
    frame.intrinsics.cx = in.at("cx").get<double>();
    frame.intrinsics.cy = in.at("cy").get<double>();
    BEHACT_ASSIGN_OR_RETURN(frame.T_base_camera, PoseFromJson(f.at("base_from_camera"), where));
    const double scale = f.value("depth_scale_m", 0.001);
    const fs::path color_path = ep / f.at("color").get<std::string>();
    const fs::path depth_path = ep / f.at("depth").get<std::string>();
    cv::Mat bgr = cv::imread(color_path.string(), cv::IMREAD_COLOR);
    if (bgr.empty()) return NotFoundError(where + ": cannot read " + color_path.string());
    cv::Mat depth = cv::imread(depth_path.string(), cv::IMREAD_UNCHANGED);
    if (depth.empty()) return NotFoundError(where + ": cannot read " + depth_path.string());
    const int w = frame.intrinsics.width, h = frame.intrinsics.height;
    if (bgr.cols != w || bgr.rows != h || depth.cols != w || depth.rows != h) {
      return InvalidArgumentError(where + ": image size does not match the intrinsics");
    }
    if (depth.type() != CV_16UC1) return InvalidArgumentError(where + ": depth must be a 16-bit single-channel PNG");
    cv::Mat rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    frame.rgb.assign(rgb.data, rgb.data + size_t(w) * h * 3);
    frame.depth_m.resize(size_t(w) * h);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) frame.depth_m[size_t(v) * w + u] = float(depth.at<uint16_t>(v, u) * scale);
  } catch (const std::exception& e) {
    return InvalidArgumentError(where + ": " + e.what());
  }
  return frame;
}

Status WriteTextAtomically(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return InternalError("cannot write " + tmp.string());
    out << text;
    if (!out) return InternalError("write failed: " + tmp.string());
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return InternalError("rename failed: " + path.string() + ": " + ec.message());
  return Status::Ok();
}

// Depth in millimetres as 16-bit PNG (0 = no return), colour as 8-bit PNG.
StatusOr<json> WriteFrame(const fs::path& dir, const std::string& prefix, const RgbdFrame& f) {
  const int w = f.intrinsics.width, h = f.intrinsics.height;
  if (w <= 0 || h <= 0 || f.rgb.size() != size_t(w) * h * 3 || f.depth_m.size() != size_t(w) * h) {
    return InvalidArgumentError("frame '" + f.camera_name + "': buffers do not match its intrinsics");
  }
  const std::string color = prefix + "_" + f.camera_name + "_color.png";
  const std::string depth = prefix + "_" + f.camera_name + "_depth.png";
  try {
    cv::Mat rgb(h, w, CV_8UC3, const_cast<uint8_t*>(f.rgb.data())), bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    cv::Mat d(h, w, CV_16UC1);
    for (int v = 0; v < h; ++v) {
      for (int u = 0; u < w; ++u) {
        const float z = f.depth_m[size_t(v) * w + u];
        d.at<uint16_t>(v, u) = (std::isfinite(z) && z > 0) ? uint16_t(std::min(65535.0, std::round(z * 1000.0))) : 0;
      }
    }
    if (!cv::imwrite((dir / color).string(), bgr) || !cv::imwrite((dir / depth).string(), d)) {
      return InternalError("cannot write images under " + dir.string());
    }
  } catch (const cv::Exception& e) {
    return InternalError("cannot write images under " + dir.string() + ": " + e.what());
  }
  return json{{"camera", f.camera_name},
              {"color", color},
              {"depth", depth},
              {"depth_scale_m", 0.001},
              {"intrinsics",
               {{"width", w},
                {"height", h},
                {"fx", f.intrinsics.fx},
                {"fy", f.intrinsics.fy},
                {"cx", f.intrinsics.cx},
                {"cy", f.intrinsics.cy}}},
              {"base_from_camera", PoseToJson(f.T_base_camera)}};
}

}  // namespace

StatusOr<Episode> LoadEpisode(const std::string& episode_dir) {
  const fs::path ep(episode_dir);
  const std::string file = (ep / "episode.json").string();
  BEHACT_ASSIGN_OR_RETURN(json j, LoadJsonFile(file));
  Episode e;
  e.name = ep.filename().string();
  try {
    e.variation = j.value("variation", "");
    e.task_family = j.value("task_family", "");
    e.command = j.value("command", "");
    e.seed = j.value("seed", int64_t{0});
    if (j.contains("seen") && !j["seen"].is_null()) e.seen = j["seen"].get<bool>();
    e.source = j.value("source", "");
    e.success = j.value("success", true);
    for (const json& k : j.at("keyframes")) {
      Keyframe kf;
      kf.index = k.value("index", int(e.keyframes.size()));
      kf.behavior = k.at("behavior").get<std::string>();
      const std::string where = file + ": keyframe " + std::to_string(kf.index);
      const json& o = k.at("observation");
      kf.observation.suction_on = o.value("suction_on", false);
      if (o.contains("joint_positions_rad"))
        kf.observation.joint_positions_rad = o["joint_positions_rad"].get<std::vector<double>>();
      for (const json& f : o.at("frames")) {
        BEHACT_ASSIGN_OR_RETURN(RgbdFrame frame, LoadFrame(ep, f, where));
        kf.observation.frames.push_back(std::move(frame));
      }
      const json& a = k.at("action");
      if (a.contains("voxel")) {
        const auto v = IntArray(a["voxel"], "voxel");
        if (v.size() == 3) kf.action.voxel = Eigen::Vector3i(v[0], v[1], v[2]);
      }
      if (a.contains("rotation_bins")) {
        const auto r = IntArray(a["rotation_bins"], "rotation_bins");
        if (r.size() == 3) kf.action.rotation_bins = Eigen::Vector3i(r[0], r[1], r[2]);
      }
      kf.action.suction_on = a.value("suction_on", false);
      kf.target.suction_on = kf.action.suction_on;
      BEHACT_ASSIGN_OR_RETURN(kf.target.T_base_tool, PoseFromJson(a.at("tool_pose"), where + ": tool_pose"));
      kf.correction = k.value("correction", false);
      if (k.contains("proposed") && k["proposed"].is_object()) {
        const json& p = k["proposed"];
        Action proposed;
        const auto v = IntArray(p.at("voxel"), "proposed.voxel");
        const auto r = IntArray(p.at("rotation_bins"), "proposed.rotation_bins");
        if (v.size() != 3 || r.size() != 3) return InvalidArgumentError(where + ": proposed: 3 values each");
        proposed.voxel = Eigen::Vector3i(v[0], v[1], v[2]);
        proposed.rotation_bins = Eigen::Vector3i(r[0], r[1], r[2]);
        proposed.suction_on = p.value("suction_on", false);
        kf.proposed = proposed;
      }
      e.keyframes.push_back(std::move(kf));
    }
  } catch (const std::exception& ex) {
    return InvalidArgumentError(file + ": " + ex.what());
  }
  return e;
}

StatusOr<std::vector<Episode>> LoadDataset(const std::string& dir) {
  const std::string index = (fs::path(dir) / "index.json").string();
  BEHACT_ASSIGN_OR_RETURN(json j, LoadJsonFile(index));
  if (!j.is_object() || j.value("format", "") != kFormat) {
    return InvalidArgumentError(index + ": format must be " + std::string(kFormat));
  }
  std::vector<Episode> out;
  try {
    for (const json& name : j.at("episodes")) {
      BEHACT_ASSIGN_OR_RETURN(Episode e, LoadEpisode((fs::path(dir) / name.get<std::string>()).string()));
      out.push_back(std::move(e));
    }
  } catch (const std::exception& ex) {
    return InvalidArgumentError(index + ": " + ex.what());
  }
  return out;
}

Status WriteEpisode(const std::string& dir, const Episode& e) {
  const fs::path final_dir = fs::path(dir) / e.name;
  const fs::path tmp_dir = fs::path(dir) / (".tmp-" + e.name);
  std::error_code ec;
  fs::remove_all(tmp_dir, ec);
  fs::create_directories(tmp_dir, ec);
  if (ec) return InternalError("cannot create " + tmp_dir.string() + ": " + ec.message());
  json kfs = json::array();
  for (size_t n = 0; n < e.keyframes.size(); ++n) {
    const Keyframe& k = e.keyframes[n];
    char prefix[32];
    std::snprintf(prefix, sizeof(prefix), "kf%02zu", n);
    json frames = json::array();
    for (const RgbdFrame& f : k.observation.frames) {
      auto fj = WriteFrame(tmp_dir, prefix, f);
      if (!fj.ok()) {
        fs::remove_all(tmp_dir, ec);
        return fj.status();
      }
      frames.push_back(std::move(*fj));
    }
    const Action& a = k.action;
    kfs.push_back({{"index", k.index},
                   {"behavior", k.behavior},
                   {"observation",
                    {{"suction_on", k.observation.suction_on},
                     {"joint_positions_rad", k.observation.joint_positions_rad},
                     {"frames", frames}}},
                   {"action",
                    {{"voxel", {a.voxel.x(), a.voxel.y(), a.voxel.z()}},
                     {"rotation_bins", {a.rotation_bins.x(), a.rotation_bins.y(), a.rotation_bins.z()}},
                     {"suction_on", k.target.suction_on},
                     {"tool_pose", PoseToJson(k.target.T_base_tool)}}}});
    if (k.correction) kfs.back()["correction"] = true;
    if (k.proposed) {
      const Action& p = *k.proposed;
      kfs.back()["proposed"] = {{"voxel", {p.voxel.x(), p.voxel.y(), p.voxel.z()}},
                                {"rotation_bins", {p.rotation_bins.x(), p.rotation_bins.y(), p.rotation_bins.z()}},
                                {"suction_on", p.suction_on}};
    }
  }
  json j = {{"variation", e.variation},
            {"task_family", e.task_family},
            {"command", e.command},
            {"seed", e.seed},
            {"seen", e.seen ? json(*e.seen) : json(nullptr)},
            {"success", e.success},
            {"keyframes", kfs}};
  if (!e.source.empty()) j["source"] = e.source;
  BEHACT_RETURN_IF_ERROR(WriteTextAtomically(tmp_dir / "episode.json", j.dump(1)));
  fs::remove_all(final_dir, ec);
  fs::rename(tmp_dir, final_dir, ec);
  if (ec) return InternalError("cannot rename " + tmp_dir.string() + " to " + final_dir.string() + ": " + ec.message());
  return Status::Ok();
}

Status WriteIndex(const std::string& dir, const std::vector<std::string>& names) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return InternalError("cannot create " + dir + ": " + ec.message());
  json j = {{"format", kFormat}, {"episodes", names}};
  return WriteTextAtomically(fs::path(dir) / "index.json", j.dump(1));
}

Status AddToIndex(const std::string& dir, const std::string& name) {
  const fs::path index = fs::path(dir) / "index.json";
  std::vector<std::string> names;
  if (fs::exists(index)) {
    BEHACT_ASSIGN_OR_RETURN(json j, LoadJsonFile(index.string()));
    if (!j.is_object() || j.value("format", "") != kFormat || !j.contains("episodes") || !j["episodes"].is_array()) {
      return InvalidArgumentError(index.string() + ": not a " + std::string(kFormat) + " index; not changing it");
    }
    for (const json& n : j["episodes"]) {
      if (n.is_string()) names.push_back(n.get<std::string>());
    }
  }
  if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
  return WriteIndex(dir, names);
}

std::string EpisodeName(const std::string& id, uint64_t seed) {
  std::string n = id;
  for (char& c : n) {
    if (c == '/') c = '-';
  }
  char buf[32];
  std::snprintf(buf, sizeof(buf), "_s%04llu", static_cast<unsigned long long>(seed));
  return n + buf;
}

}  // namespace behact::demos
