#include "robot_bridge/dds_arm_client.h"

#include <atomic>
#include <cmath>
#include <cstring>
#include <thread>

#include "behact_msgs.h"
#include "sensor_msgs.h"
#include "services/dds/image_encoding.h"
#include "services/dds/participant.h"
#include "services/dds/sample_drops.h"
#include "std_msgs.h"
#include "tf2_msgs.h"
#include "topics.h"
#include "trajectory_msgs.h"

namespace behact::bridge {

using dds::Entity;

namespace {

enum class Kind { kJointState, kSuctionState, kSuctionBool, kTf, kColor, kDepth, kInfo };

// Drop reasons of joint states (images use those of services/dds/image_encoding.h).
constexpr char kMissingJoints[] = "missing_joints";
constexpr char kNonFinite[] = "non_finite";

struct Image {
  int width = 0, height = 0;
  int64_t stamp_ns = 0;
  std::vector<uint8_t> rgb;
  std::vector<float> depth;
};

struct Camera {
  CameraConfig config;  // intrinsics and pose, replaced by camera_info / tf_static when they arrive
  std::string optical_frame;
  std::string color_topic, depth_topic;  // DDS topics, for refusals
  Image color, depth;
  bool has_color = false, has_depth = false;
  // Why the newest colour / depth image was refused, and its stamp; OK once a usable one arrives.
  Status color_fault, depth_fault;
  int64_t color_fault_stamp_ns = 0, depth_fault_stamp_ns = 0;
};

builtin_interfaces_msg_dds__Duration_ ToDuration(double s) {
  builtin_interfaces_msg_dds__Duration_ d;
  const int64_t ns = static_cast<int64_t>(std::llround(s * 1e9));
  d.sec = static_cast<int32_t>(ns / 1000000000);
  d.nanosec = static_cast<uint32_t>(ns % 1000000000);
  return d;
}

}  // namespace

struct ReaderContext {
  DdsArmClient::Impl* impl;
  Kind kind;
  int camera;
  std::string topic;
};

struct DdsArmClient::Impl {
  DdsArmClientOptions options;
  std::string joint_states_topic, trajectory_topic, suction_command_topic;
  dds::SampleDrops drops{"bridge"};
  Entity participant;
  std::vector<Entity> topics;
  std::vector<Entity> readers;
  std::vector<std::unique_ptr<ReaderContext>> contexts;
  Entity trajectory_writer, suction_writer;
  // Subscribers matched per command writer, kept by publication-matched listeners so
  // that a send never queries DDS status.
  std::atomic<int32_t> trajectory_subscribers{0}, suction_subscribers{0};
  std::vector<char*> joint_name_ptrs;
  char frame_id[16] = "base_link";

  mutable std::mutex mu;  // guards everything below
  std::condition_variable cv;
  ArmSnapshot snapshot;
  bool commanded_suction = false;  // the last SendSuction value (std_msgs/Bool reports holding only)
  std::vector<Camera> cameras;
  std::atomic<uint64_t> version{0};  // mirrors snapshot.version for lock-free polling
  std::atomic<int> wait_spin_us{0};
  std::atomic<bool> wait_spin_yields{false};

  void OnData(dds_entity_t reader, const ReaderContext& ctx);
  void OnJointState(const sensor_msgs_msg_dds__JointState_& m);
  void OnSuctionState(const behact_msgs_msg_dds__SuctionState_& m);
  void OnSuctionHolding(bool holding);
  void OnTf(const tf2_msgs_msg_dds__TFMessage_& m);
  void OnImage(const sensor_msgs_msg_dds__Image_& m, int camera, bool color);
  void OnInfo(const sensor_msgs_msg_dds__CameraInfo_& m, int camera);

  StatusOr<dds_entity_t> AddReader(const dds_topic_descriptor_t* desc, const std::string& name, dds_qos_t* qos,
                                   Kind kind, int camera);
};

namespace {

void OnPublicationMatched(dds_entity_t, const dds_publication_matched_status_t status, void* arg) {
  static_cast<std::atomic<int32_t>*>(arg)->store(static_cast<int32_t>(status.current_count));
}

void OnDataAvailable(dds_entity_t reader, void* arg) {
  auto* ctx = static_cast<ReaderContext*>(arg);
  ctx->impl->OnData(reader, *ctx);
}

}  // namespace

void DdsArmClient::Impl::OnData(dds_entity_t reader, const ReaderContext& ctx) {
  constexpr int kMax = 8;
  void* samples[kMax] = {nullptr};
  dds_sample_info_t infos[kMax];
  const int n = dds_take(reader, samples, infos, kMax, kMax);
  if (n <= 0) return;
  for (int i = 0; i < n; ++i) {
    if (!infos[i].valid_data) continue;
    switch (ctx.kind) {
      case Kind::kJointState:
        OnJointState(*static_cast<sensor_msgs_msg_dds__JointState_*>(samples[i]));
        break;
      case Kind::kSuctionState:
        OnSuctionState(*static_cast<behact_msgs_msg_dds__SuctionState_*>(samples[i]));
        break;
      case Kind::kSuctionBool:
        OnSuctionHolding(static_cast<std_msgs_msg_dds__Bool_*>(samples[i])->data);
        break;
      case Kind::kTf:
        OnTf(*static_cast<tf2_msgs_msg_dds__TFMessage_*>(samples[i]));
        break;
      case Kind::kColor:
      case Kind::kDepth:
        OnImage(*static_cast<sensor_msgs_msg_dds__Image_*>(samples[i]), ctx.camera, ctx.kind == Kind::kColor);
        break;
      case Kind::kInfo:
        OnInfo(*static_cast<sensor_msgs_msg_dds__CameraInfo_*>(samples[i]), ctx.camera);
        break;
    }
  }
  dds_return_loan(reader, samples, n);
}

void DdsArmClient::Impl::OnJointState(const sensor_msgs_msg_dds__JointState_& m) {
  JointVector q = JointVector::Zero(), qd = JointVector::Zero();
  const auto& names = options.joint_names;
  int found = 0;
  if (m.name._length == 0) {  // unnamed: the model's order
    if (m.position._length < static_cast<uint32_t>(kArmDof)) {
      drops.Count(joint_states_topic, kMissingJoints,
                  "has no joint names and " + std::to_string(m.position._length) + " positions (6 expected)");
      return;
    }
    for (int j = 0; j < kArmDof; ++j) {
      q[j] = m.position._buffer[j];
      if (m.velocity._length > static_cast<uint32_t>(j)) qd[j] = m.velocity._buffer[j];
    }
    found = kArmDof;
  } else {
    for (uint32_t k = 0; k < m.name._length && k < m.position._length; ++k) {
      if (!m.name._buffer[k]) continue;
      for (int j = 0; j < kArmDof && j < static_cast<int>(names.size()); ++j) {
        if (names[j] == m.name._buffer[k]) {
          q[j] = m.position._buffer[k];
          qd[j] = k < m.velocity._length ? m.velocity._buffer[k] : 0.0;
          ++found;
          break;
        }
      }
    }
  }
  if (found != kArmDof) {
    std::string missing;
    for (int j = 0; j < kArmDof && j < static_cast<int>(names.size()); ++j) {
      bool seen = false;
      for (uint32_t k = 0; k < m.name._length && k < m.position._length; ++k) {
        seen |= m.name._buffer[k] && names[j] == m.name._buffer[k];
      }
      if (!seen) missing += (missing.empty() ? "" : ", ") + names[j];
    }
    drops.Count(joint_states_topic, kMissingJoints, "lacks the positions of " + missing);
    return;
  }
  if (!q.allFinite() || !qd.allFinite()) {
    drops.Count(joint_states_topic, kNonFinite, "has a position or velocity that is NaN or infinite");
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mu);
    snapshot.has_joint_state = true;
    snapshot.position_rad = q;
    snapshot.velocity_rad_s = qd;
    snapshot.joint_stamp_ns = dds::FromRosTime(m.header.stamp);
    snapshot.joint_received = std::chrono::steady_clock::now();
    ++snapshot.joint_count;
    version.store(++snapshot.version, std::memory_order_release);
  }
  cv.notify_all();
}

void DdsArmClient::Impl::OnSuctionState(const behact_msgs_msg_dds__SuctionState_& m) {
  {
    std::lock_guard<std::mutex> lock(mu);
    snapshot.has_suction_state = true;
    snapshot.suction_on = m.on;
    snapshot.holding = m.holding;
    snapshot.held_object = m.held_object ? m.held_object : "";
    snapshot.suction_received = std::chrono::steady_clock::now();
    ++snapshot.suction_count;
    version.store(++snapshot.version, std::memory_order_release);
  }
  cv.notify_all();
}

void DdsArmClient::Impl::OnSuctionHolding(bool holding) {
  {
    std::lock_guard<std::mutex> lock(mu);
    snapshot.has_suction_state = true;
    snapshot.suction_on = commanded_suction;
    snapshot.holding = holding;
    snapshot.held_object.clear();
    snapshot.suction_received = std::chrono::steady_clock::now();
    ++snapshot.suction_count;
    version.store(++snapshot.version, std::memory_order_release);
  }
  cv.notify_all();
}

void DdsArmClient::Impl::OnTf(const tf2_msgs_msg_dds__TFMessage_& m) {
  std::lock_guard<std::mutex> lock(mu);
  for (uint32_t k = 0; k < m.transforms._length; ++k) {
    const auto& t = m.transforms._buffer[k];
    if (!t.child_frame_id) continue;
    for (Camera& cam : cameras) {
      if (cam.optical_frame != t.child_frame_id) continue;
      const auto& tr = t.transform.translation;
      const auto& r = t.transform.rotation;
      Eigen::Quaterniond q(r.w, r.x, r.y, r.z);
      if (!(q.norm() > 0.5) || !std::isfinite(tr.x + tr.y + tr.z)) continue;
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = q.normalized().toRotationMatrix();
      T.translation() = Eigen::Vector3d(tr.x, tr.y, tr.z);
      cam.config.T_base_camera = T;
    }
  }
}

void DdsArmClient::Impl::OnImage(const sensor_msgs_msg_dds__Image_& m, int camera, bool color) {
  dds::ImageView view;
  view.width = m.width;
  view.height = m.height;
  view.encoding = m.encoding ? m.encoding : "";
  view.is_bigendian = m.is_bigendian != 0;
  view.step = m.step;
  view.data = m.data._buffer;
  view.size = m.data._length;
  Image img;
  img.width = static_cast<int>(m.width);
  img.height = static_cast<int>(m.height);
  img.stamp_ns = dds::FromRosTime(m.header.stamp);
  dds::ImageRefusal refusal;
  const bool ok =
      color ? dds::DecodeColorImage(view, &img.rgb, &refusal) : dds::DecodeDepthImage(view, &img.depth, &refusal);
  Camera& cam = cameras[camera];  // the vector is fixed after Create; its entries are guarded by mu
  const std::string& topic = color ? cam.color_topic : cam.depth_topic;
  if (!ok) {
    drops.Count(topic, refusal.reason, refusal.detail);
    std::lock_guard<std::mutex> lock(mu);
    (color ? cam.color_fault : cam.depth_fault) =
        FailedPreconditionError("camera " + cam.config.name + ": " + topic + " " + refusal.detail);
    (color ? cam.color_fault_stamp_ns : cam.depth_fault_stamp_ns) = img.stamp_ns;
    return;
  }
  std::lock_guard<std::mutex> lock(mu);
  if (color) {
    cam.color = std::move(img);
    cam.has_color = true;
    cam.color_fault = Status::Ok();
  } else {
    cam.depth = std::move(img);
    cam.has_depth = true;
    cam.depth_fault = Status::Ok();
  }
}

void DdsArmClient::Impl::OnInfo(const sensor_msgs_msg_dds__CameraInfo_& m, int camera) {
  if (m.width == 0 || m.height == 0 || !(m.k[0] > 0.0) || !(m.k[4] > 0.0)) return;
  std::lock_guard<std::mutex> lock(mu);
  CameraIntrinsics& in = cameras[camera].config.intrinsics;
  in.width = static_cast<int>(m.width);
  in.height = static_cast<int>(m.height);
  in.fx = m.k[0];
  in.cx = m.k[2];
  in.fy = m.k[4];
  in.cy = m.k[5];
}

StatusOr<dds_entity_t> DdsArmClient::Impl::AddReader(const dds_topic_descriptor_t* desc, const std::string& name,
                                                     dds_qos_t* qos, Kind kind, int camera) {
  Entity topic(dds_create_topic(participant.get(), desc, name.c_str(), nullptr, nullptr));
  if (!topic) {
    dds_delete_qos(qos);
    return UnavailableError("dds_create_topic " + name + " failed");
  }
  contexts.push_back(std::make_unique<ReaderContext>(ReaderContext{this, kind, camera, name}));
  dds_listener_t* listener = dds_create_listener(contexts.back().get());
  dds_lset_data_available(listener, OnDataAvailable);
  const dds_entity_t r = dds_create_reader(participant.get(), topic.get(), qos, listener);
  dds_delete_listener(listener);
  dds_delete_qos(qos);
  if (r < 0) return dds::FromDdsReturn(r, "dds_create_reader " + name);
  readers.emplace_back(r);
  topics.push_back(std::move(topic));
  return r;
}

StatusOr<std::unique_ptr<DdsArmClient>> DdsArmClient::Create(const DdsArmClientOptions& options) {
  if (options.joint_names.size() != static_cast<size_t>(kArmDof)) {
    return InvalidArgumentError("the arm client needs exactly 6 joint names");
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->wait_spin_us = options.wait_spin_us;
  impl->wait_spin_yields = options.wait_spin_yields;
  const dds::RosInterface& ros = impl->options.ros;
  for (const CameraConfig& c : options.cameras) {
    Camera cam;
    cam.config = c;
    cam.optical_frame = c.name + "_optical_frame";
    const dds::CameraTopics* listed = ros.Camera(c.name);
    const dds::CameraTopics topics = listed ? *listed : dds::DefaultRosInterface({c.name}).cameras[0];
    cam.color_topic = ros.DdsTopic(topics.color);
    cam.depth_topic = ros.DdsTopic(topics.depth);
    impl->cameras.push_back(std::move(cam));
  }
  // joint_name_ptrs point into impl->options.joint_names, which lives as long as impl.
  for (std::string& n : impl->options.joint_names) impl->joint_name_ptrs.push_back(n.data());
  impl->joint_states_topic = ros.DdsTopic(ros.joint_states);
  impl->trajectory_topic = ros.DdsTopic(ros.joint_trajectory);
  impl->suction_command_topic = ros.DdsTopic(ros.suction_command);
  const bool std_bool = ros.suction == dds::SuctionInterface::kStdBool;

  BEHACT_ASSIGN_OR_RETURN(impl->participant, dds::CreateParticipant(options.domain_id));
  using namespace dds_topics;
  const int depth = kStateHistoryDepth;
  BEHACT_RETURN_IF_ERROR(impl->AddReader(&sensor_msgs_msg_dds__JointState__desc, impl->joint_states_topic,
                                         dds::CreateStateQos(depth), Kind::kJointState, -1)
                             .status());
  BEHACT_RETURN_IF_ERROR(
      impl->AddReader(std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionState__desc,
                      ros.DdsTopic(ros.suction_state), dds::CreateStateQos(depth),
                      std_bool ? Kind::kSuctionBool : Kind::kSuctionState, -1)
          .status());
  {
    // tf_static: a latched reliable/transient-local reader (ROS 2's habit) and a
    // best-effort one that matches any writer.
    const std::string tf = ros.DdsTopic(ros.tf_static);
    dds_qos_t* latched = dds::CreateCommandQos(100);
    dds_qset_durability(latched, DDS_DURABILITY_TRANSIENT_LOCAL);
    BEHACT_RETURN_IF_ERROR(impl->AddReader(&tf2_msgs_msg_dds__TFMessage__desc, tf, latched, Kind::kTf, -1).status());
    dds_qos_t* plain = dds::CreateStateQos(100);
    BEHACT_RETURN_IF_ERROR(impl->AddReader(&tf2_msgs_msg_dds__TFMessage__desc, tf, plain, Kind::kTf, -1).status());
  }
  for (size_t c = 0; c < impl->cameras.size(); ++c) {
    const Camera& cam = impl->cameras[c];
    const dds::CameraTopics* listed = ros.Camera(cam.config.name);
    const dds::CameraTopics topics = listed ? *listed : dds::DefaultRosInterface({cam.config.name}).cameras[0];
    const int ci = static_cast<int>(c);
    BEHACT_RETURN_IF_ERROR(impl->AddReader(&sensor_msgs_msg_dds__Image__desc, cam.color_topic,
                                           dds::CreateStateQos(depth), Kind::kColor, ci)
                               .status());
    BEHACT_RETURN_IF_ERROR(impl->AddReader(&sensor_msgs_msg_dds__Image__desc, cam.depth_topic,
                                           dds::CreateStateQos(depth), Kind::kDepth, ci)
                               .status());
    BEHACT_RETURN_IF_ERROR(impl->AddReader(&sensor_msgs_msg_dds__CameraInfo__desc, ros.DdsTopic(topics.camera_info),
                                           dds::CreateStateQos(depth), Kind::kInfo, ci)
                               .status());
  }
  const auto make_writer = [&](const dds_topic_descriptor_t* desc, const std::string& name, Entity* out,
                               std::atomic<int32_t>* matched) -> Status {
    Entity topic(dds_create_topic(impl->participant.get(), desc, name.c_str(), nullptr, nullptr));
    if (!topic) return UnavailableError("dds_create_topic " + name + " failed");
    dds_qos_t* qos = dds::CreateCommandQos(kCommandHistoryDepth);
    dds_listener_t* listener = dds_create_listener(matched);
    dds_lset_publication_matched(listener, OnPublicationMatched);
    const dds_entity_t w = dds_create_writer(impl->participant.get(), topic.get(), qos, listener);
    dds_delete_listener(listener);
    dds_delete_qos(qos);
    if (w < 0) return dds::FromDdsReturn(w, "dds_create_writer " + name);
    *out = Entity(w);
    impl->topics.push_back(std::move(topic));
    return Status::Ok();
  };
  BEHACT_RETURN_IF_ERROR(make_writer(&trajectory_msgs_msg_dds__JointTrajectory__desc, impl->trajectory_topic,
                                     &impl->trajectory_writer, &impl->trajectory_subscribers));
  BEHACT_RETURN_IF_ERROR(
      make_writer(std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionCommand__desc,
                  impl->suction_command_topic, &impl->suction_writer, &impl->suction_subscribers));
  return std::unique_ptr<DdsArmClient>(new DdsArmClient(std::move(impl)));
}

DdsArmClient::DdsArmClient(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

DdsArmClient::~DdsArmClient() {
  // Deleting the participant first stops the listeners before the state they use goes away.
  impl_->readers.clear();
  impl_->trajectory_writer.Reset();
  impl_->suction_writer.Reset();
  impl_->topics.clear();
  impl_->participant.Reset();
}

namespace {

// Waits (bounded) for a subscriber on a command writer: discovery may still be completing
// right after the arm appeared.
bool AwaitSubscriber(const std::atomic<int32_t>& matched, std::chrono::milliseconds timeout) {
  if (matched.load() > 0) return true;
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (matched.load() <= 0) {
    if (std::chrono::steady_clock::now() >= until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

}  // namespace

bool DdsArmClient::WaitForCommandSubscribers(std::chrono::milliseconds timeout) const {
  const auto until = std::chrono::steady_clock::now() + timeout;
  return AwaitSubscriber(impl_->trajectory_subscribers, timeout) &&
         AwaitSubscriber(impl_->suction_subscribers, std::chrono::duration_cast<std::chrono::milliseconds>(
                                                         until - std::chrono::steady_clock::now()));
}

Status DdsArmClient::SendTrajectory(const JointTrajectory& trajectory) {
  const dds_entity_t w = impl_->trajectory_writer.get();
  // A stop is sent even when nobody listens (there is nothing to wait for).
  if (!trajectory.points.empty() && !AwaitSubscriber(impl_->trajectory_subscribers, std::chrono::milliseconds(500))) {
    return UnavailableError("no trajectory controller subscribes to " + impl_->trajectory_topic);
  }
  const size_t n = trajectory.points.size();
  std::vector<trajectory_msgs_msg_dds__JointTrajectoryPoint_> points(n);
  std::vector<double> values(n * 3 * kArmDof);
  for (size_t i = 0; i < n; ++i) {
    const TrajectoryPoint& p = trajectory.points[i];
    double* pos = &values[(i * 3 + 0) * kArmDof];
    double* vel = &values[(i * 3 + 1) * kArmDof];
    double* acc = &values[(i * 3 + 2) * kArmDof];
    Eigen::Map<JointVector>{pos} = p.position;
    Eigen::Map<JointVector>{vel} = p.velocity;
    Eigen::Map<JointVector>{acc} = p.acceleration;
    auto& out = points[i];
    out = {};
    out.positions = {kArmDof, kArmDof, pos, false};
    out.velocities = {kArmDof, kArmDof, vel, false};
    out.accelerations = {kArmDof, kArmDof, acc, false};
    out.time_from_start = ToDuration(p.time_from_start_s);
  }
  trajectory_msgs_msg_dds__JointTrajectory_ msg{};
  msg.header.stamp = dds::ToRosTime(dds::NowNs());
  msg.header.frame_id = impl_->frame_id;
  msg.joint_names._buffer = impl_->joint_name_ptrs.data();
  msg.joint_names._length = msg.joint_names._maximum = kArmDof;
  msg.points._buffer = points.data();
  msg.points._length = msg.points._maximum = static_cast<uint32_t>(n);
  return dds::FromDdsReturn(dds_write(w, &msg), "publishing the joint trajectory");
}

Status DdsArmClient::SendStop() { return SendTrajectory(JointTrajectory{}); }

Status DdsArmClient::SendSuction(bool on) {
  const dds_entity_t w = impl_->suction_writer.get();
  if (!AwaitSubscriber(impl_->suction_subscribers, std::chrono::milliseconds(500))) {
    return UnavailableError("no suction driver subscribes to " + impl_->suction_command_topic);
  }
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->commanded_suction = on;
  }
  if (impl_->options.ros.suction == dds::SuctionInterface::kStdBool) {
    std_msgs_msg_dds__Bool_ msg{};
    msg.data = on;
    return dds::FromDdsReturn(dds_write(w, &msg), "publishing the suction command");
  }
  behact_msgs_msg_dds__SuctionCommand_ msg{};
  msg.header.stamp = dds::ToRosTime(dds::NowNs());
  msg.header.frame_id = impl_->frame_id;
  msg.on = on;
  return dds::FromDdsReturn(dds_write(w, &msg), "publishing the suction command");
}

ArmSnapshot DdsArmClient::Snapshot() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->snapshot;
}

uint64_t DdsArmClient::WaitForUpdate(uint64_t seen_version, std::chrono::steady_clock::time_point until) {
  const int spin_us = impl_->wait_spin_us.load(std::memory_order_relaxed);
  if (spin_us > 0) {
    const bool yields = impl_->wait_spin_yields.load(std::memory_order_relaxed);
    const auto spin_until = std::min(until, std::chrono::steady_clock::now() + std::chrono::microseconds(spin_us));
    do {
      const uint64_t v = impl_->version.load(std::memory_order_acquire);
      if (v > seen_version) return v;
      if (yields) std::this_thread::yield();
    } while (std::chrono::steady_clock::now() < spin_until);
  }
  std::unique_lock<std::mutex> lock(impl_->mu);
  impl_->cv.wait_until(lock, until, [&] { return impl_->snapshot.version > seen_version; });
  return impl_->snapshot.version;
}

void DdsArmClient::set_wait_spin_us(int us, bool yields) {
  impl_->wait_spin_yields.store(yields, std::memory_order_relaxed);
  impl_->wait_spin_us.store(us, std::memory_order_relaxed);
}

void DdsArmClient::WakeWaiters() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->version.store(++impl_->snapshot.version, std::memory_order_release);
  }
  impl_->cv.notify_all();
}

std::vector<RgbdFrame> DdsArmClient::LatestFrames(int64_t min_stamp_ns) const {
  std::vector<RgbdFrame> frames;
  std::lock_guard<std::mutex> lock(impl_->mu);
  for (const Camera& cam : impl_->cameras) {
    if (!cam.has_color || !cam.has_depth) continue;
    if (cam.color.width != cam.depth.width || cam.color.height != cam.depth.height) continue;
    if (std::llabs(cam.color.stamp_ns - cam.depth.stamp_ns) > impl_->options.pairing_tolerance_ns) continue;
    const int64_t stamp = std::max(cam.color.stamp_ns, cam.depth.stamp_ns);
    if (stamp <= min_stamp_ns) continue;
    RgbdFrame f;
    f.camera_name = cam.config.name;
    f.intrinsics = cam.config.intrinsics;
    if (f.intrinsics.width != cam.color.width || f.intrinsics.height != cam.color.height) {
      // Fallback intrinsics for another resolution: scale them to the image.
      const double sx = static_cast<double>(cam.color.width) / std::max(1, f.intrinsics.width);
      const double sy = static_cast<double>(cam.color.height) / std::max(1, f.intrinsics.height);
      f.intrinsics.fx *= sx;
      f.intrinsics.cx *= sx;
      f.intrinsics.fy *= sy;
      f.intrinsics.cy *= sy;
      f.intrinsics.width = cam.color.width;
      f.intrinsics.height = cam.color.height;
    }
    f.T_base_camera = cam.config.T_base_camera;
    f.rgb = cam.color.rgb;
    f.depth_m = cam.depth.depth;
    f.stamp_ns = stamp;
    frames.push_back(std::move(f));
  }
  return frames;
}

const dds::RosInterface& DdsArmClient::ros() const { return impl_->options.ros; }

Status DdsArmClient::CameraFault(const std::string& camera, int64_t newer_than_ns) const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  for (const Camera& cam : impl_->cameras) {
    if (cam.config.name != camera) continue;
    if (!cam.color_fault.ok() && cam.color_fault_stamp_ns > newer_than_ns) return cam.color_fault;
    if (!cam.depth_fault.ok() && cam.depth_fault_stamp_ns > newer_than_ns) return cam.depth_fault;
  }
  return Status::Ok();
}

std::vector<dds::SampleDropCount> DdsArmClient::SampleDrops() const {
  std::vector<dds::SampleDropCount> drops = impl_->drops.Counts();
  for (dds::SampleDropCount& d : dds::MalformedSamples().Counts()) drops.push_back(std::move(d));
  return drops;
}

std::vector<std::string> DdsArmClient::camera_names() const {
  std::vector<std::string> names;
  for (const CameraConfig& c : impl_->options.cameras) names.push_back(c.name);
  return names;
}

}  // namespace behact::bridge
