#include "sim/episodes.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "behact/v1/robot_bridge.grpc.pb.h"
#include "services/common/log.h"
#include "services/dds/participant.h"
#include "services/wire/wire.h"

namespace behact::sim {
namespace {

using Clock = std::chrono::steady_clock;

// The bridge as a child process: started with --listen 127.0.0.1:0, its LISTENING line read.
class BridgeChild {
 public:
  ~BridgeChild() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      for (int i = 0; i < 100 && waitpid(pid_, &status, WNOHANG) == 0; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      if (waitpid(pid_, &status, WNOHANG) == 0) {
        kill(pid_, SIGKILL);
        waitpid(pid_, &status, 0);
      }
    }
    if (reader_.joinable()) reader_.join();
  }

  Status Start(const EpisodeOptions& o) {
    if (access(o.bridge_path.c_str(), X_OK) != 0) {
      return NotFoundError("bridge binary " + o.bridge_path + " not found (build it with scripts/build)");
    }
    int fds[2];
    if (pipe(fds) != 0) return InternalError("pipe failed");
    const std::string domain = std::to_string(o.dds_domain);
    std::vector<std::string> args = {o.bridge_path, "--listen", "127.0.0.1:0", "--dds-domain", domain,
                                     "--cell", o.cell_path, "--log-level", "warn"};
    pid_ = fork();
    if (pid_ < 0) return InternalError("fork failed");
    if (pid_ == 0) {
      dup2(fds[1], STDOUT_FILENO);
      close(fds[0]);
      close(fds[1]);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(fds[1]);
    fd_ = fds[0];
    // Read lines until LISTENING (30 s), then keep draining stdout in a thread.
    std::string buf;
    const auto deadline = Clock::now() + std::chrono::seconds(30);
    while (Clock::now() < deadline) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 100) <= 0) continue;
      char c[256];
      const ssize_t n = read(fd_, c, sizeof(c));
      if (n <= 0) return UnavailableError("behact-bridge exited before listening");
      buf.append(c, n);
      size_t nl;
      while ((nl = buf.find('\n')) != std::string::npos) {
        const std::string line = buf.substr(0, nl);
        buf.erase(0, nl + 1);
        if (line.rfind("LISTENING ", 0) == 0) {
          address_ = line.substr(10);
          reader_ = std::thread([fd = fd_] {
            char d[256];
            while (read(fd, d, sizeof(d)) > 0) {
            }
            close(fd);
          });
          return Status::Ok();
        }
      }
    }
    return DeadlineExceededError("behact-bridge did not print LISTENING within 30 s");
  }

  const std::string& address() const { return address_; }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  std::string address_;
  std::thread reader_;
};

struct Keyframe {
  std::string behavior;
  Observation observation;
  ExpertKeyframe action;
};

struct EpisodeResult {
  bool success = false;
  std::string reason;
  std::vector<Keyframe> keyframes;
};

class Driver {
 public:
  Driver(SimCore* core, const EpisodeOptions& o, std::shared_ptr<grpc::Channel> ch)
      : core_(core), options_(o), stub_(v1::RobotBridge::NewStub(ch)) {}

  // The latest observation with frames newer than `min_stamp_ns` (polled, up to 5 s).
  StatusOr<Observation> Observe(int64_t min_stamp_ns) {
    Status last = UnavailableError("no observation");
    const auto deadline = Clock::now() + std::chrono::seconds(5);
    while (Clock::now() < deadline) {
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
      v1::ObserveRequest req;
      req.set_min_stamp_ns(min_stamp_ns);
      v1::ObserveResponse resp;
      const grpc::Status s = stub_->Observe(&ctx, req, &resp);
      if (s.ok() && resp.observation().frames_size() > 0) {
        auto obs = wire::FromProto(resp.observation());
        bool fresh = obs.ok();
        for (const auto& f : obs.ok() ? obs->frames : std::vector<RgbdFrame>{}) fresh = fresh && f.stamp_ns > min_stamp_ns;
        if (fresh) return obs;
      } else if (!s.ok()) {
        last = wire::FromGrpc(s);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return last.WithContext("Observe");
  }

  EpisodeResult Run(const TaskVariation& v, uint64_t seed, bool record) {
    EpisodeResult r;
    auto reset = core_->ResetScene(v.id, seed, options_.distractors);
    if (!reset.ok()) {
      r.reason = reset.status().ToString();
      return r;
    }
    int64_t since = dds::NowNs();
    // The bridge must have seen the homed arm before the first motion.
    if (auto o = Observe(since); !o.ok()) {
      r.reason = "bridge never saw the reset scene: " + o.status().ToString();
      return r;
    }
    for (size_t k = 0; k < v.behaviors.size(); ++k) {
      const std::string& b = v.behaviors[k];
      Keyframe kf;
      kf.behavior = b;
      if (record) {
        auto o = Observe(since);
        if (!o.ok()) {
          r.reason = "keyframe " + std::to_string(k) + ": " + o.status().ToString();
          return r;
        }
        kf.observation = std::move(*o);
      }
      auto a = core_->ExpertAction(b);
      if (!a.ok()) {
        r.reason = "expert '" + b + "': " + a.status().ToString();
        return r;
      }
      kf.action = *a;
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(static_cast<int64_t>(options_.execute_timeout_s * 1000)));
      v1::ExecuteRequest req;
      *req.mutable_action() = wire::ToProto(a->action);
      req.set_suction_on(a->suction_on);
      v1::ExecuteResponse resp;
      const grpc::Status s = stub_->Execute(&ctx, req, &resp);
      if (!s.ok()) {
        r.reason = "'" + b + "': Execute " + wire::FromGrpc(s).ToString();
        return r;
      }
      // The suction command follows the motion; wait until the sim applied it.
      const auto deadline = Clock::now() + std::chrono::seconds(2);
      while (Clock::now() < deadline) {
        const ArmSnapshot snap = core_->Snapshot();
        if (snap.suction_on == a->suction_on && !snap.moving) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
      since = dds::NowNs();
      r.keyframes.push_back(std::move(kf));
    }
    const SuccessResult s = core_->CheckSuccess();
    r.success = s.success;
    r.reason = s.reason;
    return r;
  }

 private:
  SimCore* core_;
  const EpisodeOptions& options_;
  std::unique_ptr<v1::RobotBridge::Stub> stub_;
};

std::vector<const TaskVariation*> Select(const SimCore& core, const EpisodeOptions& o, Status* error) {
  std::vector<const TaskVariation*> out;
  for (const auto& v : core.variations()) {
    if (!v.expressible || (o.seen_only && !v.seen)) continue;
    if (!o.variations.empty() && std::find(o.variations.begin(), o.variations.end(), v.id) == o.variations.end()) continue;
    out.push_back(&v);
  }
  for (const auto& id : o.variations) {
    bool found = false;
    for (const auto& v : core.variations()) found = found || v.id == id;
    if (!found) *error = InvalidArgumentError("unknown variation '" + id + "'");
  }
  return out;
}

nlohmann::json PoseJson(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  return {{"position_m", {T.translation().x(), T.translation().y(), T.translation().z()}},
          {"orientation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

Status WritePngs(const RgbdFrame& f, const std::string& dir, const std::string& stem, nlohmann::json* out) {
  const int w = f.intrinsics.width, h = f.intrinsics.height;
  cv::Mat rgb(h, w, CV_8UC3, const_cast<uint8_t*>(f.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  cv::Mat depth(h, w, CV_16UC1);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const float d = f.depth_m[static_cast<size_t>(v) * w + u];
      depth.at<uint16_t>(v, u) = std::isfinite(d) && d > 0 ? static_cast<uint16_t>(std::min(65535.0f, std::round(d * 1000.0f))) : 0;
    }
  }
  const std::string color_name = stem + "_" + f.camera_name + "_color.png";
  const std::string depth_name = stem + "_" + f.camera_name + "_depth.png";
  try {
    if (!cv::imwrite(dir + "/" + color_name, bgr) || !cv::imwrite(dir + "/" + depth_name, depth)) {
      return InternalError("cannot write PNGs in " + dir);
    }
  } catch (const std::exception& e) {
    return InternalError(std::string("imwrite: ") + e.what());
  }
  const CameraIntrinsics& K = f.intrinsics;
  *out = {{"camera", f.camera_name},
          {"color", color_name},
          {"depth", depth_name},
          {"depth_scale_m", 0.001},
          {"intrinsics", {{"width", K.width}, {"height", K.height}, {"fx", K.fx}, {"fy", K.fy}, {"cx", K.cx}, {"cy", K.cy}}},
          {"base_from_camera", PoseJson(f.T_base_camera)}};
  return Status::Ok();
}

Status WriteEpisode(const TaskVariation& v, uint64_t seed, const EpisodeResult& r, const std::string& dir) {
  std::filesystem::create_directories(dir);
  nlohmann::json kfs = nlohmann::json::array();
  for (size_t k = 0; k < r.keyframes.size(); ++k) {
    const Keyframe& kf = r.keyframes[k];
    char stem[32];
    std::snprintf(stem, sizeof(stem), "kf%02zu", k);
    nlohmann::json frames = nlohmann::json::array();
    for (const auto& f : kf.observation.frames) {
      nlohmann::json fj;
      BEHACT_RETURN_IF_ERROR(WritePngs(f, dir, stem, &fj));
      frames.push_back(fj);
    }
    const Action& a = kf.action.action;
    kfs.push_back({{"index", k},
                   {"behavior", kf.behavior},
                   {"observation",
                    {{"suction_on", kf.observation.suction_on},
                     {"joint_positions_rad", kf.observation.joint_positions_rad},
                     {"frames", frames}}},
                   {"action",
                    {{"voxel", {a.voxel.x(), a.voxel.y(), a.voxel.z()}},
                     {"rotation_bins", {a.rotation_bins.x(), a.rotation_bins.y(), a.rotation_bins.z()}},
                     {"suction_on", a.suction_on},
                     {"tool_pose", PoseJson(kf.action.T_world_tool)}}}});
  }
  nlohmann::json ep = {{"variation", v.id}, {"task_family", v.task_family}, {"command", v.command},
                       {"seed", seed},      {"seen", v.seen},               {"success", r.success},
                       {"keyframes", kfs}};
  std::ofstream f(dir + "/episode.json");
  f << ep.dump(1) << "\n";
  if (!f) return InternalError("cannot write " + dir + "/episode.json");
  return Status::Ok();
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

}  // namespace

Status RunExpertEvaluation(SimCore* core, const EpisodeOptions& o) {
  Status error;
  const auto selected = Select(*core, o, &error);
  BEHACT_RETURN_IF_ERROR(error);
  BridgeChild bridge;
  BEHACT_RETURN_IF_ERROR(bridge.Start(o));
  Driver driver(core, o, grpc::CreateChannel(bridge.address(), grpc::InsecureChannelCredentials()));
  int total = 0, ok = 0, seen_total = 0, seen_ok = 0;
  std::printf("%-28s %-7s %s\n", "variation", "split", "success");
  for (const TaskVariation* v : selected) {
    int n_ok = 0;
    std::string first_failure;
    for (int s = 0; s < o.seeds; ++s) {
      const EpisodeResult r = driver.Run(*v, o.first_seed + s, false);
      n_ok += r.success;
      if (!r.success && first_failure.empty()) first_failure = "seed " + std::to_string(o.first_seed + s) + ": " + r.reason;
    }
    total += o.seeds;
    ok += n_ok;
    if (v->seen) {
      seen_total += o.seeds;
      seen_ok += n_ok;
    }
    std::printf("%-28s %-7s %d/%d%s%s\n", v->id.c_str(), v->seen ? "seen" : "unseen", n_ok, o.seeds,
                first_failure.empty() ? "" : "  ", first_failure.c_str());
    std::fflush(stdout);
  }
  const int unseen_total = total - seen_total, unseen_ok = ok - seen_ok;
  std::printf("seen %d/%d, unseen %d/%d\n", seen_ok, seen_total, unseen_ok, unseen_total);
  std::printf("expert_success_rate=%.4f\n", total > 0 ? static_cast<double>(ok) / total : 0.0);
  std::fflush(stdout);
  return Status::Ok();
}

Status RecordDemonstrations(SimCore* core, const EpisodeOptions& o) {
  if (o.out_dir.empty()) return InvalidArgumentError("--record-demos needs --out DIR");
  Status error;
  const auto selected = Select(*core, o, &error);
  BEHACT_RETURN_IF_ERROR(error);
  std::filesystem::create_directories(o.out_dir);
  BridgeChild bridge;
  BEHACT_RETURN_IF_ERROR(bridge.Start(o));
  Driver driver(core, o, grpc::CreateChannel(bridge.address(), grpc::InsecureChannelCredentials()));
  nlohmann::json names = nlohmann::json::array();
  int ok = 0, total = 0;
  for (const TaskVariation* v : selected) {
    for (int s = 0; s < o.seeds; ++s) {
      const uint64_t seed = o.first_seed + s;
      const EpisodeResult r = driver.Run(*v, seed, true);
      ++total;
      if (r.keyframes.size() != v->behaviors.size()) {
        log::Warn("demo_incomplete", {{"variation", v->id}, {"seed", seed}, {"reason", r.reason}});
        continue;
      }
      const std::string name = EpisodeName(v->id, seed);
      BEHACT_RETURN_IF_ERROR(WriteEpisode(*v, seed, r, o.out_dir + "/" + name));
      names.push_back(name);
      ok += r.success;
      std::printf("%s %s%s\n", name.c_str(), r.success ? "success" : "failure: ", r.success ? "" : r.reason.c_str());
      std::fflush(stdout);
    }
  }
  nlohmann::json index = {{"format", "behact-demos/1"}, {"episodes", names}};
  std::ofstream f(o.out_dir + "/index.json");
  f << index.dump(1) << "\n";
  if (!f) return InternalError("cannot write " + o.out_dir + "/index.json");
  std::printf("recorded %zu episodes (%d successful of %d run) in %s\n", names.size(), ok, total, o.out_dir.c_str());
  return Status::Ok();
}

}  // namespace behact::sim
