#include "robot_bridge/recorder.h"

#include <dds/ddsi/ddsi_cdrstream.h>
#include <dds/ddsi/ddsi_serdata.h>

#include <urdf_parser/urdf_parser.h>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "behact_msgs.h"
#include "sensor_msgs.h"
#include "services/common/log.h"
#include "services/dds/participant.h"
#include "services/mcap/mcap_writer.h"
#include "services/mcap/ros2_definitions.h"
#include "std_msgs.h"
#include "tf2_msgs.h"
#include "topics.h"
#include "trajectory_msgs.h"

namespace behact::bridge {

namespace fs = std::filesystem;

namespace {

// XCDR1 encapsulation, little-endian plain CDR (RTPS "CDR_LE"), options 0.
constexpr uint8_t kCdrLeHeader[4] = {0x00, 0x01, 0x00, 0x00};
constexpr uint32_t kXcdr1 = 1;
constexpr char kDefaultAnnotationTopic[] = "/behact/job";

// Whether `p` is `dir` or lies below it (both absolute and normalised).
bool IsUnder(const fs::path& p, const fs::path& dir) {
  const fs::path rel = p.lexically_relative(dir);
  return !rel.empty() && *rel.begin() != ".." && rel != ".";
}

struct FixedTransform {
  std::string parent, child;
  double xyz[3];
  double xyzw[4];
};

StatusOr<std::vector<FixedTransform>> FixedJoints(const std::string& urdf) {
  std::vector<FixedTransform> out;
  if (urdf.empty()) return out;
  urdf::ModelInterfaceSharedPtr model = urdf::parseURDF(urdf);
  if (!model) return InvalidArgumentError("recorder: the robot description is not a valid URDF");
  for (const auto& [name, joint] : model->joints_) {
    if (!joint || joint->type != urdf::Joint::FIXED) continue;
    const urdf::Pose& o = joint->parent_to_joint_origin_transform;
    FixedTransform t{joint->parent_link_name,
                     joint->child_link_name,
                     {o.position.x, o.position.y, o.position.z},
                     {o.rotation.x, o.rotation.y, o.rotation.z, o.rotation.w}};
    out.push_back(std::move(t));
  }
  return out;
}

geometry_msgs_msg_dds__TransformStamped_ ToTransform(const builtin_interfaces_msg_dds__Time_& stamp,
                                                     const std::string& parent, const std::string& child,
                                                     const Eigen::Isometry3d& T) {
  geometry_msgs_msg_dds__TransformStamped_ t{};
  t.header.stamp = stamp;
  t.header.frame_id = const_cast<char*>(parent.c_str());
  t.child_frame_id = const_cast<char*>(child.c_str());
  const Eigen::Quaterniond q(T.linear());
  t.transform.translation = {T.translation().x(), T.translation().y(), T.translation().z()};
  t.transform.rotation = {q.x(), q.y(), q.z(), q.w()};
  return t;
}

}  // namespace

StatusOr<std::string> ResolveRecordingPath(const std::string& record_dir, const std::string& path) {
  if (record_dir.empty()) {
    return FailedPreconditionError("recording is off: behact-bridge runs without --record-dir");
  }
  if (path.empty()) return InvalidArgumentError("a recording needs a path (NAME.mcap inside " + record_dir + ")");
  const fs::path p(path);
  for (const fs::path& part : p) {
    if (part == ".." || part == ".") {
      return InvalidArgumentError("recording path '" + path + "' must not contain '.' or '..' components");
    }
  }
  if (p.extension() != ".mcap" || p.filename() == ".mcap") {
    return InvalidArgumentError("recording path '" + path + "' must name a .mcap file");
  }
  std::error_code ec;
  const fs::path dir = fs::absolute(record_dir, ec).lexically_normal();
  if (ec) return InvalidArgumentError("record dir '" + record_dir + "': " + ec.message());
  fs::path full;
  if (p.is_absolute()) {
    full = p.lexically_normal();
    const fs::path canonical_dir = fs::weakly_canonical(dir, ec);
    if (!IsUnder(full, dir) && (ec || !IsUnder(full, canonical_dir))) {
      return InvalidArgumentError("recording path '" + path + "' is outside the record dir " + dir.string());
    }
  } else {
    full = (dir / p).lexically_normal();
  }
  // Symbolic links inside the folder must not lead out of it either.
  const fs::path real_dir = fs::weakly_canonical(dir, ec);
  const fs::path real = fs::weakly_canonical(full, ec);
  if (!ec && !IsUnder(real, real_dir)) {
    return InvalidArgumentError("recording path '" + path + "' leads outside the record dir " + dir.string());
  }
  return full.string();
}

std::vector<uint8_t> SerializeCdr(const dds_topic_descriptor_t* desc, const void* sample) {
  dds_ostreamLE_t os;
  dds_ostreamLE_init(&os, 0, kXcdr1);
  dds_stream_writeLE(&os, static_cast<const char*>(sample), desc->m_ops);
  std::vector<uint8_t> out(kCdrLeHeader, kCdrLeHeader + 4);
  out.insert(out.end(), os.x.m_buffer, os.x.m_buffer + os.x.m_index);
  dds_ostreamLE_fini(&os);
  return out;
}

namespace {

// One recorded DDS topic: its reader feeds `channel`.
struct Source {
  Recorder::Impl* impl = nullptr;
  uint16_t channel = 0;
  bool joint_states = false;  // also drives /tf
};

struct TopicSpec {
  std::string ros_name;  // as the RosInterface names it (resolved with DdsTopic)
  const dds_topic_descriptor_t* desc;
  std::string type;  // ROS 2 type name
  enum class Qos { kState, kCommand, kLatched } qos;
  bool joint_states = false;
};

void OnDataAvailable(dds_entity_t reader, void* arg);

}  // namespace

struct Recorder::Impl {
  RecorderOptions options;
  std::vector<FixedTransform> fixed;

  std::mutex control_mu;  // serialises Start and Stop
  dds::Entity participant;

  std::mutex mu;  // guards the session below (listeners write under it)
  std::unique_ptr<mcap::McapWriter> writer;
  std::vector<dds::Entity> readers, topics;
  std::vector<std::unique_ptr<Source>> sources;
  std::map<std::string, std::pair<uint16_t, std::string>> channels;  // topic -> (id, type)
  uint16_t tf_channel = 0;
  bool has_tf = false;
  uint64_t dropped = 0;

  std::string RosTopic(const std::string& name) const { return options.ros.DdsTopic(name).substr(2); }

  StatusOr<uint16_t> AddChannelLocked(const std::string& topic, const std::string& type) {
    if (auto it = channels.find(topic); it != channels.end()) {
      if (it->second.second != type) {
        return InvalidArgumentError("recording: topic " + topic + " is already recorded as " + it->second.second);
      }
      return it->second.first;
    }
    BEHACT_ASSIGN_OR_RETURN(std::string schema, mcap::Ros2MsgSchema(type));
    BEHACT_ASSIGN_OR_RETURN(uint16_t schema_id, writer->AddSchema(mcap::Ros2TypeName(type), "ros2msg", schema));
    BEHACT_ASSIGN_OR_RETURN(uint16_t id, writer->AddChannel(schema_id, topic, "cdr"));
    channels[topic] = {id, type};
    return id;
  }

  void WriteLocked(uint16_t channel, uint64_t log_ns, uint64_t publish_ns, const std::vector<uint8_t>& bytes) {
    if (!writer) return;
    if (Status s = writer->Write(channel, log_ns, publish_ns, bytes); !s.ok()) {
      if (dropped++ == 0) log::Error("recorder.write_failed", {{"path", writer->path()}, {"error", s.message()}});
    }
  }

  // /tf for one joint state: each moving link in its parent link's frame.
  void RecordTf(const ddsi_serdata* sd, uint64_t log_ns, uint64_t publish_ns) {
    if (!options.model) return;
    sensor_msgs_msg_dds__JointState_ m{};
    if (!ddsi_serdata_to_sample(sd, &m, nullptr, nullptr)) {
      dds_sample_free(&m, &sensor_msgs_msg_dds__JointState__desc, DDS_FREE_CONTENTS);
      return;
    }
    const ArmModel& model = *options.model;
    const std::vector<std::string> names = model.joint_names();
    JointVector q = JointVector::Zero();
    int found = 0;
    if (m.name._length == 0 && m.position._length >= static_cast<uint32_t>(kArmDof)) {
      for (int j = 0; j < kArmDof; ++j) q[j] = m.position._buffer[j];
      found = kArmDof;
    }
    for (uint32_t k = 0; k < m.name._length && k < m.position._length; ++k) {
      for (int j = 0; j < kArmDof && m.name._buffer[k]; ++j) {
        if (names[j] == m.name._buffer[k]) {
          q[j] = m.position._buffer[k];
          ++found;
        }
      }
    }
    const builtin_interfaces_msg_dds__Time_ stamp = m.header.stamp;
    dds_sample_free(&m, &sensor_msgs_msg_dds__JointState__desc, DDS_FREE_CONTENTS);
    if (found != kArmDof || !q.allFinite()) return;  // not this arm's full state: no /tf
    std::vector<Eigen::Isometry3d> poses;
    model.LinkPoses(q, &poses);
    const auto& links = model.links();
    std::vector<geometry_msgs_msg_dds__TransformStamped_> ts;
    for (size_t i = 1; i < links.size() && i < poses.size(); ++i) {
      ts.push_back(ToTransform(stamp, links[i - 1].name, links[i].name, poses[i - 1].inverse() * poses[i]));
    }
    tf2_msgs_msg_dds__TFMessage_ msg{};
    msg.transforms = {static_cast<uint32_t>(ts.size()), static_cast<uint32_t>(ts.size()), ts.data(), false};
    const std::vector<uint8_t> bytes = SerializeCdr(&tf2_msgs_msg_dds__TFMessage__desc, &msg);
    std::lock_guard<std::mutex> lock(mu);
    if (has_tf) WriteLocked(tf_channel, log_ns, publish_ns, bytes);
  }

  void OnData(dds_entity_t reader, const Source& source) {
    constexpr uint32_t kMax = 16;
    for (;;) {
      ddsi_serdata* samples[kMax] = {nullptr};
      dds_sample_info_t infos[kMax];
      const dds_return_t n = dds_takecdr(reader, samples, kMax, infos, 0);
      if (n <= 0) return;
      const uint64_t log_ns = static_cast<uint64_t>(dds::NowNs());
      for (int i = 0; i < n; ++i) {
        if (infos[i].valid_data) {
          const uint32_t size = ddsi_serdata_size(samples[i]);
          std::vector<uint8_t> bytes(size);
          ddsi_serdata_to_ser(samples[i], 0, size, bytes.data());
          const uint64_t publish_ns =
              infos[i].source_timestamp > 0 ? static_cast<uint64_t>(infos[i].source_timestamp) : log_ns;
          {
            std::lock_guard<std::mutex> lock(mu);
            WriteLocked(source.channel, log_ns, publish_ns, bytes);
          }
          if (source.joint_states) RecordTf(samples[i], log_ns, publish_ns);
        }
        ddsi_serdata_unref(samples[i]);
      }
      if (static_cast<uint32_t>(n) < kMax) return;
    }
  }

  std::vector<TopicSpec> Topics() const {
    const dds::RosInterface& ros = options.ros;
    using Q = TopicSpec::Qos;
    const bool std_bool = ros.suction == dds::SuctionInterface::kStdBool;
    std::vector<TopicSpec> t = {
        {ros.joint_states, &sensor_msgs_msg_dds__JointState__desc, "sensor_msgs/msg/JointState", Q::kState, true},
        {ros.suction_state, std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionState__desc,
         std_bool ? "std_msgs/msg/Bool" : "behact_msgs/msg/SuctionState", Q::kState},
        {ros.suction_command, std_bool ? &std_msgs_msg_dds__Bool__desc : &behact_msgs_msg_dds__SuctionCommand__desc,
         std_bool ? "std_msgs/msg/Bool" : "behact_msgs/msg/SuctionCommand", Q::kCommand},
        {ros.joint_trajectory, &trajectory_msgs_msg_dds__JointTrajectory__desc, "trajectory_msgs/msg/JointTrajectory",
         Q::kCommand},
        {ros.tf_static, &tf2_msgs_msg_dds__TFMessage__desc, "tf2_msgs/msg/TFMessage", Q::kLatched},
    };
    for (const dds::CameraTopics& c : ros.cameras) {
      t.push_back({c.color, &sensor_msgs_msg_dds__Image__desc, "sensor_msgs/msg/Image", Q::kState});
      t.push_back({c.depth, &sensor_msgs_msg_dds__Image__desc, "sensor_msgs/msg/Image", Q::kState});
      t.push_back({c.camera_info, &sensor_msgs_msg_dds__CameraInfo__desc, "sensor_msgs/msg/CameraInfo", Q::kState});
    }
    return t;
  }

  Status AddReader(const TopicSpec& spec, uint16_t channel) {
    const std::string name = options.ros.DdsTopic(spec.ros_name);
    dds::Entity topic(dds_create_topic(participant.get(), spec.desc, name.c_str(), nullptr, nullptr));
    if (!topic) return UnavailableError("recorder: dds_create_topic " + name + " failed");
    dds_qos_t* qos = nullptr;
    switch (spec.qos) {
      case TopicSpec::Qos::kState:
        // Deeper than the bridge's own readers: every sample is kept, none is only the latest.
        qos = dds::CreateStateQos(32);
        break;
      case TopicSpec::Qos::kCommand:
        qos = dds::CreateCommandQos(dds_topics::kCommandHistoryDepth);
        break;
      case TopicSpec::Qos::kLatched:
        qos = dds::CreateCommandQos(100);
        dds_qset_durability(qos, DDS_DURABILITY_TRANSIENT_LOCAL);
        break;
    }
    sources.push_back(std::make_unique<Source>(Source{this, channel, spec.joint_states}));
    dds_listener_t* listener = dds_create_listener(sources.back().get());
    dds_lset_data_available(listener, OnDataAvailable);
    const dds_entity_t r = dds_create_reader(participant.get(), topic.get(), qos, listener);
    dds_delete_listener(listener);
    dds_delete_qos(qos);
    if (r < 0) return dds::FromDdsReturn(r, "recorder: dds_create_reader " + name);
    readers.emplace_back(r);
    topics.push_back(std::move(topic));
    return Status::Ok();
  }

  // The session's first messages: the URDF and its fixed joints.
  void WriteDescriptionLocked() {
    const uint64_t now = static_cast<uint64_t>(dds::NowNs());
    if (options.robot_description.empty()) return;
    if (auto ch = AddChannelLocked(RosTopic("robot_description"), "std_msgs/msg/String"); ch.ok()) {
      std_msgs_msg_dds__String_ s{};
      s.data = const_cast<char*>(options.robot_description.c_str());
      WriteLocked(*ch, now, now, SerializeCdr(&std_msgs_msg_dds__String__desc, &s));
    }
    if (fixed.empty()) return;
    auto ch = AddChannelLocked(RosTopic(options.ros.tf_static), "tf2_msgs/msg/TFMessage");
    if (!ch.ok()) return;
    const builtin_interfaces_msg_dds__Time_ stamp = dds::ToRosTime(static_cast<int64_t>(now));
    std::vector<geometry_msgs_msg_dds__TransformStamped_> ts;
    for (const FixedTransform& f : fixed) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = Eigen::Vector3d(f.xyz[0], f.xyz[1], f.xyz[2]);
      T.linear() = Eigen::Quaterniond(f.xyzw[3], f.xyzw[0], f.xyzw[1], f.xyzw[2]).normalized().toRotationMatrix();
      ts.push_back(ToTransform(stamp, f.parent, f.child, T));
    }
    tf2_msgs_msg_dds__TFMessage_ msg{};
    msg.transforms = {static_cast<uint32_t>(ts.size()), static_cast<uint32_t>(ts.size()), ts.data(), false};
    WriteLocked(*ch, now, now, SerializeCdr(&tf2_msgs_msg_dds__TFMessage__desc, &msg));
  }
};

namespace {

void OnDataAvailable(dds_entity_t reader, void* arg) {
  auto* source = static_cast<Source*>(arg);
  source->impl->OnData(reader, *source);
}

}  // namespace

Recorder::Recorder(RecorderOptions options) : options_(std::move(options)), impl_(std::make_unique<Impl>()) {}

StatusOr<std::unique_ptr<Recorder>> Recorder::Create(RecorderOptions options) {
  for (const std::string& n : {options.ros.joint_states, options.ros.joint_trajectory, options.ros.suction_state,
                               options.ros.suction_command, options.ros.tf_static}) {
    if (!dds::IsValidRosName(n)) return InvalidArgumentError("recorder: '" + n + "' is not a ROS 2 topic name");
  }
  BEHACT_ASSIGN_OR_RETURN(std::vector<FixedTransform> fixed, FixedJoints(options.robot_description));
  std::unique_ptr<Recorder> r(new Recorder(options));
  r->impl_->options = std::move(options);
  r->impl_->fixed = std::move(fixed);
  return r;
}

Recorder::~Recorder() {
  if (recording()) {
    auto s = Stop({});
    if (!s.ok()) log::Error("recorder.stop_failed", {{"error", s.status().message()}});
  }
}

bool Recorder::recording() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->writer != nullptr;
}

StatusOr<std::string> Recorder::Start(const std::string& path) {
  Impl& im = *impl_;
  std::lock_guard<std::mutex> control(im.control_mu);
  if (recording()) return FailedPreconditionError("a recording is already running");
  BEHACT_ASSIGN_OR_RETURN(std::string full, ResolveRecordingPath(options_.record_dir, path));
  std::error_code ec;
  if (fs::exists(full, ec)) return Status(StatusCode::kAlreadyExists, "recording " + full + " already exists");
  fs::create_directories(fs::path(full).parent_path(), ec);
  if (ec) return FailedPreconditionError("recording " + full + ": cannot create its folder: " + ec.message());
  if (!im.participant) {
    BEHACT_ASSIGN_OR_RETURN(im.participant, dds::CreateParticipant(options_.domain_id));
  }
  mcap::McapWriterOptions wo;
  wo.chunk_size_bytes = options_.chunk_size_bytes;
  BEHACT_ASSIGN_OR_RETURN(std::unique_ptr<mcap::McapWriter> writer, mcap::McapWriter::Open(full, wo));
  std::vector<std::pair<TopicSpec, uint16_t>> specs;
  {
    std::lock_guard<std::mutex> lock(im.mu);
    im.writer = std::move(writer);
    im.channels.clear();
    im.dropped = 0;
    im.has_tf = false;
    Status s;
    for (const TopicSpec& spec : im.Topics()) {
      auto ch = im.AddChannelLocked(im.RosTopic(spec.ros_name), spec.type);
      if (!ch.ok()) {
        s = ch.status();
        break;
      }
      specs.push_back({spec, *ch});
    }
    if (s.ok() && options_.model) {
      auto tf = im.AddChannelLocked(im.RosTopic("tf"), "tf2_msgs/msg/TFMessage");
      if (tf.ok()) {
        im.tf_channel = *tf;
        im.has_tf = true;
      } else {
        s = tf.status();
      }
    }
    if (s.ok()) im.WriteDescriptionLocked();
    if (!s.ok()) {
      (void)im.writer->Close();
      im.writer.reset();
      fs::remove(full, ec);
      return s;
    }
  }
  for (const auto& [spec, channel] : specs) {
    if (Status s = im.AddReader(spec, channel); !s.ok()) {
      im.readers.clear();
      im.topics.clear();
      im.sources.clear();
      std::lock_guard<std::mutex> lock(im.mu);
      (void)im.writer->Close();
      im.writer.reset();
      fs::remove(full, ec);
      return s;
    }
  }
  log::Info("recorder.started", {{"path", full}, {"channels", static_cast<int>(specs.size())}});
  return full;
}

StatusOr<RecordingSummary> Recorder::Stop(const std::vector<RecordingAnnotation>& annotations) {
  Impl& im = *impl_;
  std::lock_guard<std::mutex> control(im.control_mu);
  if (!recording()) return FailedPreconditionError("no recording is running");
  for (const RecordingAnnotation& a : annotations) {
    const std::string topic = a.topic.empty() ? kDefaultAnnotationTopic : a.topic;
    if (topic[0] != '/' || !dds::IsValidRosName(topic)) {
      return InvalidArgumentError("annotation topic '" + topic + "' is not an absolute ROS 2 topic name");
    }
    if (!nlohmann::json::accept(a.json)) {
      return InvalidArgumentError("the annotation on " + topic + " is not valid JSON");
    }
  }
  // The readers go first, outside `mu`: deleting one waits for its listener, which takes `mu`.
  im.readers.clear();
  im.topics.clear();
  im.sources.clear();
  std::lock_guard<std::mutex> lock(im.mu);
  Status error;
  const uint64_t now = static_cast<uint64_t>(dds::NowNs());
  for (const RecordingAnnotation& a : annotations) {
    auto ch = im.AddChannelLocked(a.topic.empty() ? kDefaultAnnotationTopic : a.topic, "std_msgs/msg/String");
    if (!ch.ok()) {
      error = ch.status();
      continue;
    }
    std_msgs_msg_dds__String_ s{};
    s.data = const_cast<char*>(a.json.c_str());
    im.WriteLocked(*ch, now, now, SerializeCdr(&std_msgs_msg_dds__String__desc, &s));
  }
  RecordingSummary summary;
  summary.path = im.writer->path();
  const mcap::McapStatistics stats = im.writer->statistics();
  Status closed = im.writer->Close();
  im.writer.reset();
  im.has_tf = false;
  summary.messages = stats.message_count;
  summary.dropped = im.dropped;
  std::error_code ec;
  summary.bytes = fs::file_size(summary.path, ec);
  for (const auto& [topic, idt] : im.channels) {
    const auto it = stats.channel_message_counts.find(idt.first);
    summary.channels.push_back({topic, idt.second, it == stats.channel_message_counts.end() ? 0 : it->second});
  }
  log::Info("recorder.stopped", {{"path", summary.path},
                                 {"messages", static_cast<int64_t>(summary.messages)},
                                 {"dropped", static_cast<int64_t>(summary.dropped)},
                                 {"bytes", static_cast<int64_t>(summary.bytes)}});
  if (!closed.ok()) return closed;
  if (!error.ok()) return error;
  if (summary.dropped > 0) {
    return DataLossError("recording " + summary.path + ": " + std::to_string(summary.dropped) +
                         " messages could not be written");
  }
  return summary;
}

}  // namespace behact::bridge
