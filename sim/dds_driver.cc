#include "sim/dds_driver.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "behact_msgs.h"
#include "sensor_msgs.h"
#include "services/common/log.h"
#include "services/dds/image_encoding.h"
#include "services/dds/participant.h"
#include "std_msgs.h"
#include "tf2_msgs.h"
#include "topics.h"
#include "trajectory_msgs.h"

namespace behact::sim {
namespace {

using Clock = std::chrono::steady_clock;
using dds::Entity;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// Writers are children of the participant and are deleted with it.
struct CameraWriters {
  dds_entity_t color = 0, depth = 0, info = 0;
  std::string optical_frame;
};

}  // namespace

struct DdsArmDriver::Impl {
  SimCore* core = nullptr;
  DdsDriverOptions options;
  std::string trajectory_topic;
  bool std_bool = false;  // suction as std_msgs/Bool
  dds::SampleDrops drops{"sim"};
  Entity participant;
  std::vector<Entity> topics;
  dds_entity_t traj_reader = 0, suction_reader = 0;
  dds_entity_t joint_writer = 0, suction_writer = 0, tf_writer = 0;
  std::vector<CameraWriters> cameras;
  std::vector<std::string> joint_names;
  std::vector<char*> joint_name_ptrs;
  char base_frame[16] = "base_link";
  char empty[1] = "";

  StatusOr<dds_entity_t> Topic(const dds_topic_descriptor_t* desc, const std::string& name) {
    Entity t(dds_create_topic(participant.get(), desc, name.c_str(), nullptr, nullptr));
    if (!t) return UnavailableError("dds_create_topic " + name + " failed");
    const dds_entity_t e = t.get();
    topics.push_back(std::move(t));
    return e;
  }
  StatusOr<dds_entity_t> Writer(const dds_topic_descriptor_t* desc, const std::string& name, dds_qos_t* qos) {
    BEHACT_ASSIGN_OR_RETURN(dds_entity_t t, Topic(desc, name));
    const dds_entity_t w = dds_create_writer(participant.get(), t, qos, nullptr);
    dds_delete_qos(qos);
    if (w < 0) return UnavailableError("dds_create_writer " + name + " failed");
    return w;
  }
  StatusOr<dds_entity_t> Reader(const dds_topic_descriptor_t* desc, const std::string& name, dds_qos_t* qos) {
    BEHACT_ASSIGN_OR_RETURN(dds_entity_t t, Topic(desc, name));
    const dds_entity_t r = dds_create_reader(participant.get(), t, qos, nullptr);
    dds_delete_qos(qos);
    if (r < 0) return UnavailableError("dds_create_reader " + name + " failed");
    return r;
  }

  void TakeCommands();
  void PublishJointState(const ArmSnapshot& s, int64_t stamp_ns);
  void PublishSuction(const ArmSnapshot& s, int64_t stamp_ns);
  void PublishImages(int64_t stamp_ns, uint64_t seed);
  void PublishTf(int64_t stamp_ns);
};

namespace {

std::string JoinNames(const char* const* names, uint32_t n) {
  std::string out;
  for (uint32_t k = 0; k < n; ++k) out += (k ? ", " : "") + std::string(names[k] ? names[k] : "");
  return out;
}

}  // namespace

void DdsArmDriver::Impl::TakeCommands() {
  void* samples[4] = {nullptr, nullptr, nullptr, nullptr};
  dds_sample_info_t infos[4];
  int n = dds_take(traj_reader, samples, infos, 4, 4);
  // Only the newest trajectory matters: each one pre-empts the previous.
  for (int i = 0; i < n; ++i) {
    if (!infos[i].valid_data) continue;
    const auto& m = *static_cast<const trajectory_msgs_msg_dds__JointTrajectory_*>(samples[i]);
    // Joint k of the message is joint index[k] of the arm; every arm joint exactly once.
    std::vector<int> index(joint_names.size(), -1);
    std::string refusal, reason = "joint_names_mismatch";
    if (m.joint_names._length == 0) {
      for (size_t k = 0; k < index.size(); ++k) index[k] = static_cast<int>(k);
    } else {
      std::vector<bool> used(joint_names.size(), false);
      bool ok = m.joint_names._length == joint_names.size();
      for (uint32_t k = 0; ok && k < m.joint_names._length; ++k) {
        for (size_t j = 0; j < joint_names.size(); ++j) {
          if (!used[j] && m.joint_names._buffer[k] && joint_names[j] == m.joint_names._buffer[k]) {
            index[k] = static_cast<int>(j);
            used[j] = true;
            break;
          }
        }
        ok = index[k] >= 0;
      }
      if (!ok) {
        refusal = "names joints [" + JoinNames(m.joint_names._buffer, m.joint_names._length) + "]; the arm's are [" +
                  JoinNames(joint_name_ptrs.data(), static_cast<uint32_t>(joint_name_ptrs.size())) + "]";
      }
    }
    JointTrajectory tr;
    for (uint32_t p = 0; refusal.empty() && p < m.points._length; ++p) {
      const auto& pt = m.points._buffer[p];
      if (pt.positions._length != index.size() ||
          (pt.velocities._length != 0 && pt.velocities._length != index.size())) {
        reason = "size_mismatch";
        refusal = "point " + std::to_string(p) + " has " + std::to_string(pt.positions._length) + " positions and " +
                  std::to_string(pt.velocities._length) + " velocities for " + std::to_string(index.size()) + " joints";
        break;
      }
      JointVector q, v;
      for (size_t k = 0; k < index.size(); ++k) q[index[k]] = pt.positions._buffer[k];
      const double t = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9;
      if (!q.allFinite() || !std::isfinite(t)) {
        reason = "non_finite";
        refusal = "point " + std::to_string(p) + " has a position or time that is NaN or infinite";
        break;
      }
      tr.positions.push_back(q);
      if (pt.velocities._length == index.size()) {
        for (size_t k = 0; k < index.size(); ++k) v[index[k]] = pt.velocities._buffer[k];
        tr.velocities.push_back(v);
      }
      tr.time_from_start_s.push_back(t);
    }
    if (tr.velocities.size() != tr.positions.size()) tr.velocities.clear();
    if (!refusal.empty()) {
      drops.Count(trajectory_topic, reason, refusal);
      continue;
    }
    const Status s = core->SetTrajectory(tr);
    if (!s.ok()) drops.Count(trajectory_topic, "rejected", s.message());
  }
  if (n > 0) dds_return_loan(traj_reader, samples, n);
  n = dds_take(suction_reader, samples, infos, 4, 4);
  for (int i = 0; i < n; ++i) {
    if (!infos[i].valid_data) continue;
    core->SetSuction(std_bool ? static_cast<const std_msgs_msg_dds__Bool_*>(samples[i])->data
                              : static_cast<const behact_msgs_msg_dds__SuctionCommand_*>(samples[i])->on);
  }
  if (n > 0) dds_return_loan(suction_reader, samples, n);
}

void DdsArmDriver::Impl::PublishJointState(const ArmSnapshot& s, int64_t stamp_ns) {
  double pos[kArmDof], vel[kArmDof], eff[kArmDof];
  for (int i = 0; i < kArmDof; ++i) {
    pos[i] = s.q[i];
    vel[i] = s.qd[i];
    eff[i] = s.effort[i];
  }
  sensor_msgs_msg_dds__JointState_ m{};
  m.header.stamp = dds::ToRosTime(stamp_ns);
  m.header.frame_id = base_frame;
  m.name = {kArmDof, kArmDof, joint_name_ptrs.data(), false};
  m.position = {kArmDof, kArmDof, pos, false};
  m.velocity = {kArmDof, kArmDof, vel, false};
  m.effort = {kArmDof, kArmDof, eff, false};
  dds_write(joint_writer, &m);
}

void DdsArmDriver::Impl::PublishSuction(const ArmSnapshot& s, int64_t stamp_ns) {
  if (std_bool) {
    std_msgs_msg_dds__Bool_ b{};
    b.data = s.holding;
    dds_write(suction_writer, &b);
    return;
  }
  behact_msgs_msg_dds__SuctionState_ m{};
  m.header.stamp = dds::ToRosTime(stamp_ns);
  m.header.frame_id = base_frame;
  m.on = s.suction_on;
  m.holding = s.holding;
  std::string held = s.held_object;
  m.held_object = held.data();
  dds_write(suction_writer, &m);
}

void DdsArmDriver::Impl::PublishImages(int64_t stamp_ns, uint64_t seed) {
  for (size_t c = 0; c < cameras.size(); ++c) {
    auto f = core->Render(static_cast<int>(c), stamp_ns, seed + c);
    if (!f.ok()) continue;
    const CameraIntrinsics& K = f->intrinsics;
    // The encodings were checked in Create; a frame that does not match its intrinsics is skipped.
    StatusOr<dds::EncodedImage> color = dds::EncodeColorImage(f->rgb, K.width, K.height, options.color_encoding);
    StatusOr<dds::EncodedImage> depth = dds::EncodeDepthImage(f->depth_m, K.width, K.height, options.depth_encoding);
    if (!color.ok() || !depth.ok()) continue;
    std::string frame = cameras[c].optical_frame;
    std::string color_encoding = options.color_encoding, depth_encoding = options.depth_encoding;
    char plumb[] = "plumb_bob";
    sensor_msgs_msg_dds__Image_ img{};
    img.header.stamp = dds::ToRosTime(stamp_ns);
    img.header.frame_id = frame.data();
    img.height = K.height;
    img.width = K.width;
    img.encoding = color_encoding.data();
    img.is_bigendian = 0;
    img.step = color->step;
    img.data = {static_cast<uint32_t>(color->data.size()), static_cast<uint32_t>(color->data.size()),
                color->data.data(), false};
    dds_write(cameras[c].color, &img);
    img.encoding = depth_encoding.data();
    img.is_bigendian = depth->is_bigendian ? 1 : 0;
    img.step = depth->step;
    img.data = {static_cast<uint32_t>(depth->data.size()), static_cast<uint32_t>(depth->data.size()),
                depth->data.data(), false};
    dds_write(cameras[c].depth, &img);
    sensor_msgs_msg_dds__CameraInfo_ info{};
    info.header = img.header;
    info.height = K.height;
    info.width = K.width;
    info.distortion_model = plumb;
    double d[5] = {0, 0, 0, 0, 0};
    info.d = {5, 5, d, false};
    const double k[9] = {K.fx, 0, K.cx, 0, K.fy, K.cy, 0, 0, 1};
    const double r[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    const double p[12] = {K.fx, 0, K.cx, 0, 0, K.fy, K.cy, 0, 0, 0, 1, 0};
    std::memcpy(info.k, k, sizeof(k));
    std::memcpy(info.r, r, sizeof(r));
    std::memcpy(info.p, p, sizeof(p));
    dds_write(cameras[c].info, &info);
  }
}

void DdsArmDriver::Impl::PublishTf(int64_t stamp_ns) {
  std::vector<geometry_msgs_msg_dds__TransformStamped_> ts(cameras.size());
  for (size_t c = 0; c < cameras.size(); ++c) {
    const Eigen::Isometry3d& T = core->cell().cameras[c].T_base_camera;
    const Eigen::Quaterniond q(T.linear());
    ts[c].header.stamp = dds::ToRosTime(stamp_ns);
    ts[c].header.frame_id = base_frame;
    ts[c].child_frame_id = cameras[c].optical_frame.data();
    ts[c].transform.translation = {T.translation().x(), T.translation().y(), T.translation().z()};
    ts[c].transform.rotation = {q.x(), q.y(), q.z(), q.w()};
  }
  tf2_msgs_msg_dds__TFMessage_ m{};
  m.transforms = {static_cast<uint32_t>(ts.size()), static_cast<uint32_t>(ts.size()), ts.data(), false};
  dds_write(tf_writer, &m);
}

DdsArmDriver::DdsArmDriver(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

DdsArmDriver::~DdsArmDriver() { Stop(); }

StatusOr<std::unique_ptr<DdsArmDriver>> DdsArmDriver::Create(SimCore* core, DdsDriverOptions options) {
  auto impl = std::make_unique<Impl>();
  impl->core = core;
  impl->options = options;
  BEHACT_ASSIGN_OR_RETURN(impl->participant, dds::CreateParticipant(options.domain_id));
  impl->joint_names = core->joint_names();
  for (auto& n : impl->joint_names) impl->joint_name_ptrs.push_back(n.data());
  // Refuse unknown encodings here rather than skip every frame later.
  BEHACT_RETURN_IF_ERROR(dds::EncodeColorImage(std::vector<uint8_t>(3), 1, 1, options.color_encoding).status());
  BEHACT_RETURN_IF_ERROR(dds::EncodeDepthImage(std::vector<float>(1), 1, 1, options.depth_encoding).status());
  using namespace dds_topics;
  const dds::RosInterface& ros = impl->options.ros;
  impl->std_bool = ros.suction == dds::SuctionInterface::kStdBool;
  impl->trajectory_topic = ros.DdsTopic(ros.joint_trajectory);
  BEHACT_ASSIGN_OR_RETURN(impl->traj_reader,
                          impl->Reader(&trajectory_msgs_msg_dds__JointTrajectory__desc, impl->trajectory_topic,
                                       dds::CreateCommandQos(kCommandHistoryDepth)));
  BEHACT_ASSIGN_OR_RETURN(
      impl->suction_reader,
      impl->Reader(impl->std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionCommand__desc,
                   ros.DdsTopic(ros.suction_command), dds::CreateCommandQos(kCommandHistoryDepth)));
  BEHACT_ASSIGN_OR_RETURN(impl->joint_writer,
                          impl->Writer(&sensor_msgs_msg_dds__JointState__desc, ros.DdsTopic(ros.joint_states),
                                       dds::CreateStateQos(kStateHistoryDepth)));
  BEHACT_ASSIGN_OR_RETURN(
      impl->suction_writer,
      impl->Writer(impl->std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionState__desc,
                   ros.DdsTopic(ros.suction_state), dds::CreateStateQos(kStateHistoryDepth)));
  dds_qos_t* latched = dds::CreateCommandQos(1);
  dds_qset_durability(latched, DDS_DURABILITY_TRANSIENT_LOCAL);
  BEHACT_ASSIGN_OR_RETURN(impl->tf_writer,
                          impl->Writer(&tf2_msgs_msg_dds__TFMessage__desc, ros.DdsTopic(ros.tf_static), latched));
  for (const auto& cam : core->cell().cameras) {
    CameraWriters w;
    w.optical_frame = cam.name + "_optical_frame";
    const dds::CameraTopics* listed = ros.Camera(cam.name);
    const dds::CameraTopics t = listed ? *listed : dds::DefaultRosInterface({cam.name}).cameras[0];
    BEHACT_ASSIGN_OR_RETURN(dds_entity_t c, impl->Writer(&sensor_msgs_msg_dds__Image__desc, ros.DdsTopic(t.color),
                                                         dds::CreateStateQos(kStateHistoryDepth)));
    BEHACT_ASSIGN_OR_RETURN(dds_entity_t d, impl->Writer(&sensor_msgs_msg_dds__Image__desc, ros.DdsTopic(t.depth),
                                                         dds::CreateStateQos(kStateHistoryDepth)));
    BEHACT_ASSIGN_OR_RETURN(dds_entity_t i,
                            impl->Writer(&sensor_msgs_msg_dds__CameraInfo__desc, ros.DdsTopic(t.camera_info),
                                         dds::CreateStateQos(kStateHistoryDepth)));
    w.color = c;
    w.depth = d;
    w.info = i;
    impl->cameras.push_back(std::move(w));
  }
  return std::unique_ptr<DdsArmDriver>(new DdsArmDriver(std::move(impl)));
}

std::vector<dds::SampleDropCount> DdsArmDriver::SampleDrops() const { return impl_->drops.Counts(); }

void DdsArmDriver::Start() {
  if (running_.exchange(true)) return;
  thread_ = std::thread([this] { Run(); });
}

void DdsArmDriver::Stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
}

void DdsArmDriver::Run() {
  Impl& d = *impl_;
  SimCore& core = *d.core;
  auto anchor_wall = Clock::now();
  double anchor_sim = core.Snapshot().sim_time_s;
  auto last_js_wall = Clock::now() - std::chrono::seconds(1);
  auto last_suction_wall = last_js_wall, last_image_wall = last_js_wall, last_tf_wall = last_js_wall;
  double last_js_sim = -1.0;
  bool was_moving = false, paced = true;
  uint64_t last_version = ~0ull;
  bool last_on = false, last_holding = false;
  uint64_t frame_count = 0;
  while (running_) {
    d.TakeCommands();
    ArmSnapshot s = core.Snapshot();
    const bool pace = d.options.realtime || !s.moving;
    if (pace != paced) {
      anchor_wall = Clock::now();
      anchor_sim = s.sim_time_s;
      paced = pace;
    }
    int steps = 0;
    if (pace) {
      const double target = anchor_sim + Seconds(Clock::now() - anchor_wall);
      while (s.sim_time_s + 1e-9 < target && steps < 20) {
        if (!core.Step().ok()) break;
        s.sim_time_s += 1e-3;
        ++steps;
      }
    } else {
      for (; steps < 10; ++steps) {
        if (!core.Step().ok()) break;
      }
    }
    s = core.Snapshot();
    sim_seconds_ = s.sim_time_s;
    const auto now = Clock::now();
    const int64_t stamp = dds::NowNs();
    if (s.sim_time_s - last_js_sim >= 0.01 - 1e-9 || Seconds(now - last_js_wall) >= 0.01) {
      d.PublishJointState(s, stamp);
      last_js_sim = s.sim_time_s;
      last_js_wall = now;
    }
    if (s.suction_on != last_on || s.holding != last_holding || Seconds(now - last_suction_wall) >= 0.02) {
      d.PublishSuction(s, stamp);
      last_on = s.suction_on;
      last_holding = s.holding;
      last_suction_wall = now;
    }
    const bool settled_now = was_moving && !s.moving;
    if (settled_now || s.scene_version != last_version || Seconds(now - last_image_wall) >= d.options.image_period_s) {
      d.PublishImages(stamp, d.options.noise_seed + frame_count++);
      last_version = s.scene_version;
      last_image_wall = now;
    }
    if (Seconds(now - last_tf_wall) >= 1.0) {
      d.PublishTf(stamp);
      last_tf_wall = now;
    }
    was_moving = s.moving;
    if (pace && steps == 0) std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
}

}  // namespace behact::sim
