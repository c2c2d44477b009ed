#pragma once
/// DDS topic names and QoS habits of the arm, as ROS 2 maps them (`rt/` prefix).
/// Commands are reliable keep-last; high-rate states and images best-effort keep-last 5.

namespace behact::dds_topics {

inline constexpr char kJointStates[] = "rt/joint_states";
inline constexpr char kJointTrajectory[] = "rt/joint_trajectory_controller/joint_trajectory";
inline constexpr char kSuctionCommand[] = "rt/suction/command";
inline constexpr char kSuctionState[] = "rt/suction/state";
inline constexpr char kTfStatic[] = "rt/tf_static";
/// Per camera: rt/camera/<name>/color/image_raw, .../depth/image_raw, .../color/camera_info.
inline constexpr char kCameraPrefix[] = "rt/camera/";
inline constexpr char kColorImageSuffix[] = "/color/image_raw";
inline constexpr char kDepthImageSuffix[] = "/depth/image_raw";
inline constexpr char kCameraInfoSuffix[] = "/color/camera_info";

inline constexpr int kStateHistoryDepth = 5;
inline constexpr int kCommandHistoryDepth = 10;

}  // namespace behact::dds_topics
