#pragma once
/// The value types that cross BehAct's boundaries: camera frames, observations and
/// actions. Frames follow Drake's naming: T_base_camera maps camera-frame points to the
/// robot base frame. Camera frames are optical: x right, y down, z forward.

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace behact {

/// Pinhole intrinsics in pixels.
struct CameraIntrinsics {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
};

/// One RGB-D frame. `rgb` is row-major 8-bit RGB (width*height*3 bytes); `depth_m`
/// is row-major metres along the optical axis, with 0, NaN or inf meaning "no return".
struct RgbdFrame {
  std::string camera_name;
  CameraIntrinsics intrinsics;
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  std::vector<uint8_t> rgb;
  std::vector<float> depth_m;
  int64_t stamp_ns = 0;
};

/// What the actor sees: the camera frames, the suction state (the paper's
/// proprioception s) and, for logging, the arm's joint positions.
struct Observation {
  std::vector<RgbdFrame> frames;
  bool suction_on = false;
  std::vector<double> joint_positions_rad;
  int64_t stamp_ns = 0;
};

/// A discrete keyframe action: the tool-tip voxel, the three rotation bins and the
/// suction state to set once the tool is there.
struct Action {
  Eigen::Vector3i voxel = Eigen::Vector3i::Zero();
  Eigen::Vector3i rotation_bins = Eigen::Vector3i::Zero();
  bool suction_on = false;
};

/// A metric keyframe: tool-tip pose in the base frame plus the suction state.
struct ToolTarget {
  Eigen::Isometry3d T_base_tool = Eigen::Isometry3d::Identity();
  bool suction_on = false;
};

}  // namespace behact
