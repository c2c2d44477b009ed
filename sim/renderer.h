#pragma once
/// An RGB-D camera by ray casting: the table, the scene's primitives (boxes, cylinders,
/// open containers) and the arm's link cylinders (so the arm occludes), a colour per
/// object with Lambert shading, depth in metres along the optical axis, optional Gaussian
/// depth noise. One ray per pixel through the pixel centre.
///
/// Thread safety: Render is const; use one Renderer per thread or share it freely.

#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "services/common/cell_config.h"
#include "services/common/types.h"
#include "services/kinematics/arm_model.h"
#include "sim/world.h"

namespace behact::sim {

/// A ray-castable primitive in the world frame.
struct Primitive {
  enum class Kind { kBox, kCylinder, kTube };
  Kind kind = Kind::kBox;
  Eigen::Isometry3d T_world_shape = Eigen::Isometry3d::Identity();
  /// Box: half sizes. Cylinder: (r, -, half height). Tube: (r_out, r_in, half height).
  Eigen::Vector3d size = Eigen::Vector3d::Zero();
  Eigen::Vector3f color = Eigen::Vector3f::Ones();
};

/// The primitives of the objects (containers as walls and floors), of the arm at `link_poses`
/// (model.LinkPoses) and the table top.
std::vector<Primitive> ScenePrimitives(const World& world, const ArmModel* model,
                                       const std::vector<Eigen::Isometry3d>& link_poses);

class Renderer {
 public:
  explicit Renderer(CameraConfig camera) : camera_(std::move(camera)) {}
  const CameraConfig& camera() const { return camera_; }

  /// Renders `primitives` into `frame` (rgb and depth_m sized width*height). Depth noise
  /// (camera.depth_noise_std_m, 0 = off) is drawn from `noise_seed`.
  void Render(const std::vector<Primitive>& primitives, uint64_t noise_seed, RgbdFrame* frame) const;

 private:
  CameraConfig camera_;
};

}  // namespace behact::sim
