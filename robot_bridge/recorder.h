#pragma once
/// Records the arm's ROS 2 traffic into an MCAP file (services/mcap) that Foxglove opens: its own
/// Cyclone participant on the bridge's domain takes the CDR bytes exactly as they came over the
/// wire (dds_takecdr) from joint_states, suction state, tf_static, each camera's colour, depth and
/// camera_info, and the trajectory and suction commands the bridge sends; it adds /tf (every
/// moving link's pose from each joint state, by the arm model's forward kinematics), the URDF's
/// fixed joints on /tf_static, /robot_description (std_msgs/String with the URDF) once, and at
/// the end the caller's annotations (std_msgs/String, e.g. the job's JSON on /behact/job). The
/// samples built here are serialised by Cyclone too (dds_stream_writeLE with the type's ops).
/// Channels carry ROS names ("/joint_states"), schemas are ros2msg, messages cdr.
///
/// Files are written only inside `record_dir` (ResolveRecordingPath). Thread safety: every
/// method may be called from any thread; samples arrive on Cyclone's listener threads.

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <dds/dds.h>

#include "services/common/status.h"
#include "services/dds/ros_interface.h"
#include "services/kinematics/arm_model.h"

namespace behact::bridge {

struct RecorderOptions {
  uint32_t domain_id = 0;
  /// The topics recorded (the bridge's own RosInterface).
  dds::RosInterface ros;
  /// Forward kinematics for /tf; must outlive the recorder. Null: no /tf.
  const ArmModel* model = nullptr;
  /// The URDF text for /robot_description and the fixed joints on /tf_static ("" for neither).
  std::string robot_description;
  /// Folder that every recording lies in; "" turns recording off.
  std::string record_dir;
  /// Size at which a chunk of the MCAP file is written out, bytes.
  size_t chunk_size_bytes = 4 << 20;
};

/// An annotation written when a recording stops: `json` as std_msgs/String on `topic`.
struct RecordingAnnotation {
  std::string topic;  ///< an absolute ROS name; "" means "/behact/job"
  std::string json;   ///< must parse as JSON
};

struct RecordedChannel {
  std::string topic;  ///< ROS name, "/joint_states"
  std::string type;   ///< "sensor_msgs/msg/JointState"
  uint64_t messages = 0;
};

struct RecordingSummary {
  std::string path;  ///< absolute
  uint64_t messages = 0;
  uint64_t bytes = 0;  ///< file size
  std::vector<RecordedChannel> channels;
  /// Samples that could not be recorded (a serialisation failure, a write error).
  uint64_t dropped = 0;
};

/// The file `path` names inside `record_dir`: a relative path is taken under it, an absolute one
/// must lie in it; either must end in ".mcap" and have no "." or ".." component. INVALID_ARGUMENT
/// otherwise (naming the path and the folder); FAILED_PRECONDITION when `record_dir` is "".
StatusOr<std::string> ResolveRecordingPath(const std::string& record_dir, const std::string& path);

/// The CDR bytes (with the 4-byte XCDR1 little-endian encapsulation header, 00 01 00 00) of
/// `sample`, a value of the IDL type `desc` describes, serialised by Cyclone.
std::vector<uint8_t> SerializeCdr(const dds_topic_descriptor_t* desc, const void* sample);

class Recorder {
 public:
  /// Checks the options (the URDF parses, the topics are valid). Joins DDS only while recording.
  static StatusOr<std::unique_ptr<Recorder>> Create(RecorderOptions options);
  ~Recorder();  ///< stops a running recording (no annotations)

  /// Starts recording into `path` (ResolveRecordingPath); returns the absolute path.
  /// FAILED_PRECONDITION when recording is off or already running; INVALID_ARGUMENT for a bad
  /// path; ALREADY_EXISTS when the file exists; FAILED_PRECONDITION when the file cannot be
  /// created; UNAVAILABLE when a DDS reader cannot.
  StatusOr<std::string> Start(const std::string& path);
  /// Writes the annotations, closes the file and returns what it holds. FAILED_PRECONDITION when
  /// not recording; INVALID_ARGUMENT for a bad annotation (the recording goes on); DATA_LOSS (the
  /// recording is stopped) when the file could not be written completely.
  StatusOr<RecordingSummary> Stop(const std::vector<RecordingAnnotation>& annotations);
  bool recording() const;
  const std::string& record_dir() const { return options_.record_dir; }

  struct Impl;

 private:
  explicit Recorder(RecorderOptions options);
  const RecorderOptions options_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behact::bridge
