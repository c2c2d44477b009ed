#pragma once
/// The robot cell: the arm's model file, the workspace bounds and voxel grid, the
/// rotation resolution, the table and the cameras. Loaded from configs/cell.json and
/// shared by every service so that a voxel index means the same place everywhere.

#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "services/common/rotation.h"
#include "services/common/status.h"
#include "services/common/types.h"
#include "services/common/voxel_grid.h"

namespace behact {

struct CameraConfig {
  std::string name;
  CameraIntrinsics intrinsics;
  /// Optical frame (x right, y down, z forward) in the robot base frame.
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  /// Standard deviation of additive depth noise, metres (0 turns noise off).
  double depth_noise_std_m = 0.0;
  /// Returns beyond this range are dropped (depth 0), metres.
  double max_range_m = 3.0;
};

struct CellConfig {
  std::string source;  ///< the file it was loaded from
  std::string urdf_path;
  std::string base_link = "base_link";
  std::string tool_link = "tool_tip";
  SceneBounds bounds;
  Eigen::Vector3i grid_dims = Eigen::Vector3i::Constant(100);
  double rotation_resolution_deg = 5.0;
  /// Height of the table top in the base frame, metres.
  double table_height_m = 0.0;
  std::vector<CameraConfig> cameras;

  VoxelGrid grid() const { return VoxelGrid(bounds, grid_dims); }
  RotationBinner rotation_binner() const { return RotationBinner(rotation_resolution_deg); }
};

/// Loads and validates a cell file; errors name the file and the key.
StatusOr<CellConfig> LoadCellConfig(const std::string& path);

/// The default cell file, configs/cell.json, resolved against the project root.
std::string DefaultCellConfigPath();

/// Optical-frame camera pose looking from `eye` at `target`, with `up` pointing up in the image.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ());

}  // namespace behact
