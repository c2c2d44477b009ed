#pragma once
/// QoS history depths of the arm's DDS endpoints, as ROS 2 drivers use them: commands
/// (trajectories, suction) reliable keep-last 10; high-rate states and images best-effort
/// keep-last 5. Topic names come from the cell file (services/dds/ros_interface.h).

namespace behact::dds_topics {

inline constexpr int kStateHistoryDepth = 5;
inline constexpr int kCommandHistoryDepth = 10;

}  // namespace behact::dds_topics
