#include "robot_bridge/testing/fake_arm.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <thread>

#include "behact_msgs.h"
#include "sensor_msgs.h"
#include "services/dds/image_encoding.h"
#include "services/dds/participant.h"
#include "std_msgs.h"
#include "tf2_msgs.h"
#include "topics.h"
#include "trajectory_msgs.h"

namespace behact::bridge::testing {

using Clock = std::chrono::steady_clock;
using dds::Entity;

struct FakeArm::Impl {
  FakeArmOptions options;
  Entity participant;
  std::vector<Entity> topics;
  Entity trajectory_reader, suction_reader;
  Entity joint_writer, suction_writer, tf_writer;
  struct CameraWriters {
    Entity color, depth, info;
  };
  std::vector<CameraWriters> camera_writers;
  std::vector<std::string> names;
  std::vector<char*> name_ptrs;

  mutable std::mutex mu;  // guards the state below
  std::condition_variable cv;
  bool quit = false;
  bool publishing = true;
  JointVector hold = JointVector::Zero();  // position when no trajectory is active
  JointTrajectory active;                  // empty: holding
  Clock::time_point active_start;
  JointVector active_from = JointVector::Zero();
  JointTrajectory last;
  int trajectories = 0, stops = 0, suction_commands = 0;
  bool suction_on = false;

  std::mutex write_mu;  // serialises writers between the tick thread and listeners
  std::thread ticker;

  void Evaluate(Clock::time_point now, JointVector* q, JointVector* qd) const;
  void PublishJoints(const JointVector& q, const JointVector& qd);
  void PublishSuction(bool on);
  void PublishFrames(int tick);
  void PublishTf();
  void Run();
  Entity Writer(const dds_topic_descriptor_t* desc, const std::string& name, bool latched);
};

namespace {

double Seconds(const builtin_interfaces_msg_dds__Duration_& d) { return d.sec + d.nanosec * 1e-9; }

void OnTrajectory(dds_entity_t reader, void* arg) {
  auto* impl = static_cast<FakeArm::Impl*>(arg);
  void* samples[4] = {nullptr};
  dds_sample_info_t infos[4];
  const int n = dds_take(reader, samples, infos, 4, 4);
  for (int i = 0; i < n; ++i) {
    if (!infos[i].valid_data) continue;
    const auto* m = static_cast<const trajectory_msgs_msg_dds__JointTrajectory_*>(samples[i]);
    JointTrajectory t;
    for (uint32_t k = 0; k < m->points._length; ++k) {
      const auto& p = m->points._buffer[k];
      if (p.positions._length != static_cast<uint32_t>(kArmDof)) continue;
      TrajectoryPoint tp;
      tp.position = Eigen::Map<const JointVector>(p.positions._buffer);
      if (p.velocities._length == static_cast<uint32_t>(kArmDof)) {
        tp.velocity = Eigen::Map<const JointVector>(p.velocities._buffer);
      }
      if (p.accelerations._length == static_cast<uint32_t>(kArmDof)) {
        tp.acceleration = Eigen::Map<const JointVector>(p.accelerations._buffer);
      }
      tp.time_from_start_s = Seconds(p.time_from_start);
      t.points.push_back(tp);
    }
    JointVector q, qd;
    bool echo_publish = false;
    JointVector echo_q;
    {
      std::lock_guard<std::mutex> lock(impl->mu);
      const auto now = Clock::now();
      impl->Evaluate(now, &q, &qd);
      if (t.points.empty()) {
        ++impl->stops;
        impl->hold = q;
        impl->active.points.clear();
      } else {
        ++impl->trajectories;
        impl->last = t;
        impl->active = std::move(t);
        impl->active_start = now;
        impl->active_from = q;
        if (impl->options.echo) {
          echo_publish = true;
          echo_q = impl->active.points.front().position;
        }
      }
    }
    if (echo_publish) impl->PublishJoints(echo_q, JointVector::Zero());
  }
  if (n > 0) dds_return_loan(reader, samples, n);
}

void OnSuctionCommand(dds_entity_t reader, void* arg) {
  auto* impl = static_cast<FakeArm::Impl*>(arg);
  void* samples[4] = {nullptr};
  dds_sample_info_t infos[4];
  const int n = dds_take(reader, samples, infos, 4, 4);
  for (int i = 0; i < n; ++i) {
    if (!infos[i].valid_data) continue;
    const bool on = impl->options.ros.suction == dds::SuctionInterface::kStdBool
                        ? static_cast<const std_msgs_msg_dds__Bool_*>(samples[i])->data
                        : static_cast<const behact_msgs_msg_dds__SuctionCommand_*>(samples[i])->on;
    bool reply;
    {
      std::lock_guard<std::mutex> lock(impl->mu);
      impl->suction_on = on;
      ++impl->suction_commands;
      reply = impl->publishing;
    }
    if (reply) impl->PublishSuction(on);  // a driver reports a change at once
  }
  if (n > 0) dds_return_loan(reader, samples, n);
}

}  // namespace

void FakeArm::Impl::Evaluate(Clock::time_point now, JointVector* q, JointVector* qd) const {
  qd->setZero();
  if (active.points.empty()) {
    *q = hold;
    return;
  }
  const double t = std::chrono::duration<double>(now - active_start).count();
  const auto& pts = active.points;
  if (t >= pts.back().time_from_start_s) {
    *q = pts.back().position;
    return;
  }
  JointVector prev_q = active_from;
  double prev_t = 0.0;
  for (const TrajectoryPoint& p : pts) {
    if (t < p.time_from_start_s) {
      const double span = std::max(1e-9, p.time_from_start_s - prev_t);
      const double a = (t - prev_t) / span;
      *q = prev_q + a * (p.position - prev_q);
      *qd = (p.position - prev_q) / span;
      return;
    }
    prev_q = p.position;
    prev_t = p.time_from_start_s;
  }
  *q = pts.back().position;
}

Entity FakeArm::Impl::Writer(const dds_topic_descriptor_t* desc, const std::string& name, bool latched) {
  Entity topic(dds_create_topic(participant.get(), desc, name.c_str(), nullptr, nullptr));
  dds_qos_t* qos = latched ? dds::CreateCommandQos(10) : dds::CreateStateQos(dds_topics::kStateHistoryDepth);
  if (latched) dds_qset_durability(qos, DDS_DURABILITY_TRANSIENT_LOCAL);
  Entity w(dds_create_writer(participant.get(), topic.get(), qos, nullptr));
  dds_delete_qos(qos);
  topics.push_back(std::move(topic));
  return w;
}

void FakeArm::Impl::PublishJoints(const JointVector& q, const JointVector& qd) {
  double pos[kArmDof], vel[kArmDof];
  Eigen::Map<JointVector>{pos} = q;
  Eigen::Map<JointVector>{vel} = qd;
  char frame[] = "";
  sensor_msgs_msg_dds__JointState_ m{};
  m.header.stamp = dds::ToRosTime(dds::NowNs());
  m.header.frame_id = frame;
  m.name = {kArmDof, kArmDof, name_ptrs.data(), false};
  m.position = {kArmDof, kArmDof, pos, false};
  m.velocity = {kArmDof, kArmDof, vel, false};
  std::lock_guard<std::mutex> lock(write_mu);
  dds_write(joint_writer.get(), &m);
}

void FakeArm::Impl::PublishSuction(bool on) {
  if (options.ros.suction == dds::SuctionInterface::kStdBool) {
    std_msgs_msg_dds__Bool_ m{};
    m.data = on && options.grips;
    std::lock_guard<std::mutex> lock(write_mu);
    dds_write(suction_writer.get(), &m);
    return;
  }
  char frame[] = "";
  char held[] = "block";
  char none[] = "";
  behact_msgs_msg_dds__SuctionState_ m{};
  m.header.stamp = dds::ToRosTime(dds::NowNs());
  m.header.frame_id = frame;
  m.on = on;
  m.holding = on && options.grips;
  m.held_object = m.holding ? held : none;
  std::lock_guard<std::mutex> lock(write_mu);
  dds_write(suction_writer.get(), &m);
}

namespace {

// Encodes `rgb` / `depth` as the camera's encodings; a name that is not a colour (depth)
// encoding labels the rgb8 (32FC1) bytes. Row padding and truncation as configured.
dds::EncodedImage EncodeForCamera(const FakeArmCamera& cam, const std::vector<uint8_t>& rgb,
                                  const std::vector<float>& depth, bool color) {
  StatusOr<dds::EncodedImage> e =
      color ? dds::EncodeColorImage(rgb, cam.width, cam.height, cam.color_encoding)
            : dds::EncodeDepthImage(depth, cam.width, cam.height, cam.depth_encoding, cam.depth_big_endian);
  if (!e.ok())
    e = color ? dds::EncodeColorImage(rgb, cam.width, cam.height, "rgb8")
              : dds::EncodeDepthImage(depth, cam.width, cam.height, "32FC1");
  dds::EncodedImage img = std::move(*e);
  if (cam.row_padding > 0) {
    const uint32_t row = img.step, step = row + static_cast<uint32_t>(cam.row_padding);
    std::vector<uint8_t> padded(size_t(step) * cam.height, 0xee);
    for (int v = 0; v < cam.height; ++v) std::memcpy(&padded[size_t(v) * step], &img.data[size_t(v) * row], row);
    img.step = step;
    img.data = std::move(padded);
  }
  if (color && cam.color_truncate_bytes > 0) {
    img.data.resize(img.data.size() - std::min(img.data.size(), size_t(cam.color_truncate_bytes)));
  }
  return img;
}

}  // namespace

void FakeArm::Picture(const FakeArmCamera& cam, int tick, std::vector<uint8_t>* rgb, std::vector<float>* depth_m) {
  rgb->resize(size_t(cam.width) * cam.height * 3);
  for (size_t i = 0; i < rgb->size(); ++i) (*rgb)[i] = static_cast<uint8_t>((i * 7 + tick) & 0xff);
  depth_m->resize(size_t(cam.width) * cam.height);
  for (size_t i = 0; i < depth_m->size(); ++i) (*depth_m)[i] = 0.75f + 0.001f * static_cast<float>(i % 37);
  if (depth_m->size() > 1) (*depth_m)[1] = 0.0f;
}

void FakeArm::Impl::PublishFrames(int tick) {
  const int64_t stamp = dds::NowNs();
  std::vector<FakeArmCamera> cams;
  {
    std::lock_guard<std::mutex> lock(mu);
    cams = options.cameras;
  }
  for (size_t c = 0; c < cams.size(); ++c) {
    const FakeArmCamera& cam = cams[c];
    std::vector<uint8_t> rgb;
    std::vector<float> depth;
    FakeArm::Picture(cam, cam.animate ? tick : 0, &rgb, &depth);
    dds::EncodedImage ce = EncodeForCamera(cam, rgb, depth, true);
    dds::EncodedImage de = EncodeForCamera(cam, rgb, depth, false);
    char frame[64];
    std::snprintf(frame, sizeof(frame), "%s_optical_frame", cam.name.c_str());
    std::string color_enc = cam.color_encoding, depth_enc = cam.depth_encoding;
    sensor_msgs_msg_dds__Image_ color{};
    color.header.stamp = dds::ToRosTime(stamp);
    color.header.frame_id = frame;
    color.width = cam.width;
    color.height = cam.height;
    color.encoding = color_enc.data();
    color.step = ce.step;
    color.data = {static_cast<uint32_t>(ce.data.size()), static_cast<uint32_t>(ce.data.size()), ce.data.data(), false};
    sensor_msgs_msg_dds__Image_ d{};
    d.header = color.header;
    d.width = cam.width;
    d.height = cam.height;
    d.encoding = depth_enc.data();
    d.is_bigendian = de.is_bigendian ? 1 : 0;
    d.step = de.step;
    d.data = {static_cast<uint32_t>(de.data.size()), static_cast<uint32_t>(de.data.size()), de.data.data(), false};
    char plumb[] = "plumb_bob";
    sensor_msgs_msg_dds__CameraInfo_ info{};
    info.header = color.header;
    info.width = cam.width;
    info.height = cam.height;
    info.distortion_model = plumb;
    info.k[0] = cam.fx;
    info.k[2] = cam.cx;
    info.k[4] = cam.fy;
    info.k[5] = cam.cy;
    info.k[8] = 1.0;
    std::lock_guard<std::mutex> lock(write_mu);
    dds_write(camera_writers[c].color.get(), &color);
    dds_write(camera_writers[c].depth.get(), &d);
    dds_write(camera_writers[c].info.get(), &info);
  }
}

void FakeArm::Impl::PublishTf() {
  if (options.cameras.empty()) return;
  std::vector<geometry_msgs_msg_dds__TransformStamped_> tfs(options.cameras.size());
  std::vector<std::string> children;
  for (const FakeArmCamera& cam : options.cameras) children.push_back(cam.name + "_optical_frame");
  char parent[] = "base_link";
  for (size_t c = 0; c < options.cameras.size(); ++c) {
    const Eigen::Isometry3d& T = options.cameras[c].T_base_camera;
    const Eigen::Quaterniond q(T.linear());
    auto& t = tfs[c];
    t = {};
    t.header.stamp = dds::ToRosTime(dds::NowNs());
    t.header.frame_id = parent;
    t.child_frame_id = children[c].data();
    t.transform.translation = {T.translation().x(), T.translation().y(), T.translation().z()};
    t.transform.rotation = {q.x(), q.y(), q.z(), q.w()};
  }
  tf2_msgs_msg_dds__TFMessage_ m{};
  m.transforms = {static_cast<uint32_t>(tfs.size()), static_cast<uint32_t>(tfs.size()), tfs.data(), false};
  std::lock_guard<std::mutex> lock(write_mu);
  dds_write(tf_writer.get(), &m);
}

void FakeArm::Impl::Run() {
  if (options.state_rate_hz <= 0.0) return;
  const auto period =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / options.state_rate_hz));
  auto next = Clock::now();
  for (int tick = 0;; ++tick) {
    JointVector q, qd;
    bool publish, on;
    {
      std::unique_lock<std::mutex> lock(mu);
      next += period;
      if (cv.wait_until(lock, next, [this] { return quit; })) return;
      Evaluate(Clock::now(), &q, &qd);
      publish = publishing;
      on = suction_on;
    }
    if (!publish) continue;
    PublishJoints(q, qd);
    PublishSuction(on);
    if (options.frame_every_ticks > 0 && tick % options.frame_every_ticks == 0) PublishFrames(tick);
    if (tick % 50 == 0) PublishTf();
  }
}

StatusOr<std::unique_ptr<FakeArm>> FakeArm::Create(const FakeArmOptions& options) {
  if (options.joint_names.size() != static_cast<size_t>(kArmDof)) return InvalidArgumentError("need 6 joint names");
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->hold = options.initial_position_rad;
  impl->names = options.joint_names;
  for (std::string& n : impl->names) impl->name_ptrs.push_back(n.data());
  BEHACT_ASSIGN_OR_RETURN(impl->participant, dds::CreateParticipant(options.domain_id));
  const dds::RosInterface& ros = impl->options.ros;
  const bool std_bool = ros.suction == dds::SuctionInterface::kStdBool;
  impl->joint_writer = impl->Writer(&sensor_msgs_msg_dds__JointState__desc, ros.DdsTopic(ros.joint_states), false);
  impl->suction_writer =
      impl->Writer(std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionState__desc,
                   ros.DdsTopic(ros.suction_state), false);
  impl->tf_writer = impl->Writer(&tf2_msgs_msg_dds__TFMessage__desc, ros.DdsTopic(ros.tf_static), true);
  for (const FakeArmCamera& cam : options.cameras) {
    const dds::CameraTopics* listed = ros.Camera(cam.name);
    const dds::CameraTopics t = listed ? *listed : dds::DefaultRosInterface({cam.name}).cameras[0];
    Impl::CameraWriters w;
    w.color = impl->Writer(&sensor_msgs_msg_dds__Image__desc, ros.DdsTopic(t.color), false);
    w.depth = impl->Writer(&sensor_msgs_msg_dds__Image__desc, ros.DdsTopic(t.depth), false);
    w.info = impl->Writer(&sensor_msgs_msg_dds__CameraInfo__desc, ros.DdsTopic(t.camera_info), false);
    impl->camera_writers.push_back(std::move(w));
  }
  const auto reader = [&](const dds_topic_descriptor_t* desc, const std::string& name, dds_on_data_available_fn fn) {
    Entity topic(dds_create_topic(impl->participant.get(), desc, name.c_str(), nullptr, nullptr));
    dds_qos_t* qos = dds::CreateCommandQos(dds_topics::kCommandHistoryDepth);
    dds_listener_t* l = dds_create_listener(impl.get());
    dds_lset_data_available(l, fn);
    Entity r(dds_create_reader(impl->participant.get(), topic.get(), qos, l));
    dds_delete_listener(l);
    dds_delete_qos(qos);
    impl->topics.push_back(std::move(topic));
    return r;
  };
  impl->trajectory_reader =
      reader(&trajectory_msgs_msg_dds__JointTrajectory__desc, ros.DdsTopic(ros.joint_trajectory), OnTrajectory);
  impl->suction_reader = reader(std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionCommand__desc,
                                ros.DdsTopic(ros.suction_command), OnSuctionCommand);
  if (!impl->joint_writer || !impl->suction_writer || !impl->trajectory_reader || !impl->suction_reader) {
    return UnavailableError("fake arm: DDS entities could not be created");
  }
  Impl* raw = impl.get();
  impl->ticker = std::thread([raw] { raw->Run(); });
  return std::unique_ptr<FakeArm>(new FakeArm(std::move(impl)));
}

FakeArm::FakeArm(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

FakeArm::~FakeArm() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->quit = true;
  }
  impl_->cv.notify_all();
  impl_->ticker.join();
  impl_->trajectory_reader.Reset();
  impl_->suction_reader.Reset();
  impl_->participant.Reset();
}

void FakeArm::SetPublishing(bool on) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->publishing = on;
}

void FakeArm::SetCameraImages(size_t index, const FakeArmCamera& images) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  if (index >= impl_->options.cameras.size()) return;
  FakeArmCamera& cam = impl_->options.cameras[index];
  cam.color_encoding = images.color_encoding;
  cam.depth_encoding = images.depth_encoding;
  cam.depth_big_endian = images.depth_big_endian;
  cam.row_padding = images.row_padding;
  cam.color_truncate_bytes = images.color_truncate_bytes;
  cam.animate = images.animate;
}

JointVector FakeArm::position() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  JointVector q, qd;
  impl_->Evaluate(Clock::now(), &q, &qd);
  return q;
}

int FakeArm::trajectories_received() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->trajectories;
}

int FakeArm::stops_received() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->stops;
}

int FakeArm::suction_commands_received() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->suction_commands;
}

JointTrajectory FakeArm::last_trajectory() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->last;
}

}  // namespace behact::bridge::testing
